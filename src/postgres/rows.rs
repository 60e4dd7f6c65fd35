//! The rows a trigger is given: columns found by name (never spliced into SQL), read as the
//! extension needs them, and compared without copying what need not be copied.
//!
//! A take's joints can be 200 MB. An `UPDATE` that leaves them alone hands the trigger the same
//! stored value twice (the same TOAST pointer in the old and the new row), so comparing the raw
//! datums first answers "unchanged" without reading them; only values that differ in their raw
//! form are read and compared, a megabyte at a time, with a check for interrupts between.

use std::ffi::CStr;

use pgrx::prelude::*;

use super::errors::raise;
use crate::error::{short, ErrorKind, MotionError};

/// A row of the trigger's table.
#[derive(Clone, Copy)]
pub struct Row {
    tuple: pg_sys::HeapTuple,
    desc: pg_sys::TupleDesc,
}

/// A column of the trigger's table: its attribute number (from 1) and type.
#[derive(Clone, Copy, Debug)]
pub struct Column {
    pub attno: i32,
    pub type_oid: pg_sys::Oid,
}

/// The rows of a trigger call: the row it fired for (`tg_trigtuple`: the inserted, deleted or
/// old row) and, for an `UPDATE`, the new one.
pub struct TriggerRows {
    pub row: Row,
    pub new: Option<Row>,
}

impl TriggerRows {
    /// # Safety
    /// `data` must be the `TriggerData` of the running trigger call.
    pub unsafe fn of(data: &pg_sys::TriggerData) -> TriggerRows {
        // SAFETY: the caller's contract: the relation and its descriptor live for the call.
        let desc = unsafe { (*data.tg_relation).rd_att };
        let new = (!data.tg_newtuple.is_null()).then_some(Row {
            tuple: data.tg_newtuple,
            desc,
        });
        TriggerRows {
            row: Row {
                tuple: data.tg_trigtuple,
                desc,
            },
            new,
        }
    }
}

/// The name of a type, as SQL writes it.
pub fn type_name(oid: pg_sys::Oid) -> String {
    // SAFETY: format_type_be returns a palloc'd C string for any type oid.
    unsafe { CStr::from_ptr(pg_sys::format_type_be(oid)) }
        .to_string_lossy()
        .into_owned()
}

/// The base type of a type (a domain's, through every level; any other type itself).
pub fn base_type(oid: pg_sys::Oid) -> pg_sys::Oid {
    // SAFETY: getBaseType reads the syscache; an unknown oid is an ERROR.
    unsafe { pg_sys::getBaseType(oid) }
}

/// The error for a trigger argument that names a column of the wrong type.
pub fn mismatch(trigger: &str, role: &str, name: &str, oid: pg_sys::Oid, wanted: &str) -> ! {
    raise(MotionError::new(
        ErrorKind::DatatypeMismatch,
        format!(
            "{trigger}: the {role} column \"{}\" is {}, not {wanted}",
            short(name),
            type_name(oid)
        ),
    ))
}

impl Row {
    /// The column named `name` (exactly, as the catalog spells it); 42703 when there is none.
    pub fn column(&self, trigger: &str, role: &str, name: &str) -> Column {
        // SAFETY: the descriptor holds `natts` attributes, read in place.
        let found = unsafe {
            let desc = &*self.desc;
            let attrs = desc.attrs.as_slice(desc.natts as usize);
            attrs.iter().enumerate().find_map(|(i, att)| {
                let att_name = CStr::from_ptr(att.attname.data.as_ptr());
                (!att.attisdropped && att_name.to_bytes() == name.as_bytes()).then_some(Column {
                    attno: i as i32 + 1,
                    type_oid: att.atttypid,
                })
            })
        };
        found.unwrap_or_else(|| {
            raise(MotionError::new(
                ErrorKind::UndefinedColumn,
                format!(
                    "{trigger}: the {role} column \"{}\" does not exist",
                    short(name)
                ),
            ))
        })
    }

    /// The column's datum as stored in the row (possibly a TOAST pointer), or None for NULL.
    pub fn raw(&self, column: Column) -> Option<pg_sys::Datum> {
        let mut is_null = false;
        // SAFETY: the tuple and descriptor are the trigger's, valid for the call; heap_getattr
        // returns the datum in place without copying or detoasting it.
        let datum =
            unsafe { pg_sys::heap_getattr(self.tuple, column.attno, self.desc, &mut is_null) };
        (!is_null).then_some(datum)
    }

    /// The column's value as a frame rate: `real`, `double precision`, `integer` or `smallint`
    /// (or a domain over one), None for NULL; a `double precision` beyond `real` is 22003.
    pub fn fps(&self, trigger: &str, name: &str, column: Column) -> Option<f32> {
        let base = base_type(column.type_oid);
        if ![
            pg_sys::FLOAT4OID,
            pg_sys::FLOAT8OID,
            pg_sys::INT4OID,
            pg_sys::INT2OID,
        ]
        .contains(&base)
        {
            mismatch(
                trigger,
                "fps",
                name,
                column.type_oid,
                "real, double precision or integer",
            );
        }
        let datum = self.raw(column)?;
        // SAFETY: each branch reads the datum as the by-value type the column holds.
        Some(match base {
            pg_sys::FLOAT4OID => unsafe { f32::from_datum(datum, false) }.expect("not NULL"),
            pg_sys::FLOAT8OID => super::arrays::to_real(
                unsafe { f64::from_datum(datum, false) }.expect("not NULL"),
                || format!("the fps column \"{}\"", short(name)),
            )
            .unwrap_or_else(|e| raise(e)),
            pg_sys::INT4OID => unsafe { i32::from_datum(datum, false) }.expect("not NULL") as f32,
            _ => unsafe { i16::from_datum(datum, false) }.expect("not NULL") as f32,
        })
    }

    /// The column's value as a take id: `bigint`, `integer` or `smallint` (or a domain over one),
    /// None for NULL.
    pub fn id(&self, trigger: &str, name: &str, column: Column) -> Option<i64> {
        let base = base_type(column.type_oid);
        if ![pg_sys::INT8OID, pg_sys::INT4OID, pg_sys::INT2OID].contains(&base) {
            mismatch(
                trigger,
                "take id",
                name,
                column.type_oid,
                "bigint, integer or smallint",
            );
        }
        let datum = self.raw(column)?;
        // SAFETY: each branch reads the datum as the by-value type the column holds.
        Some(match base {
            pg_sys::INT8OID => unsafe { i64::from_datum(datum, false) }.expect("not NULL"),
            pg_sys::INT4OID => unsafe { i32::from_datum(datum, false) }.expect("not NULL") as i64,
            _ => unsafe { i16::from_datum(datum, false) }.expect("not NULL") as i64,
        })
    }
}

/// Whether a varlena column holds the same value in two rows. The same stored form (one TOAST
/// pointer, or equal inline bytes) is the same value and costs nothing to see; otherwise both are
/// read and compared byte for byte, checking for interrupts every megabyte.
pub fn same_varlena(a: &Row, b: &Row, column: Column) -> bool {
    let (a, b) = match (a.raw(column), b.raw(column)) {
        (None, None) => return true,
        (Some(a), Some(b)) => (a, b),
        _ => return false,
    };
    // SAFETY: both datums are varlenas of the column's type, in rows valid for the call;
    // varsize_any reads a header of any kind (inline, short, compressed, external) without
    // following it, and the bytes compared lie within it.
    unsafe {
        let (pa, pb) = (
            a.cast_mut_ptr::<pg_sys::varlena>(),
            b.cast_mut_ptr::<pg_sys::varlena>(),
        );
        let (sa, sb) = (
            pgrx::varlena::varsize_any(pa),
            pgrx::varlena::varsize_any(pb),
        );
        if sa == sb
            && std::slice::from_raw_parts(pa as *const u8, sa)
                == std::slice::from_raw_parts(pb as *const u8, sb)
        {
            return true;
        }
        let (da, db) = (
            pg_sys::pg_detoast_datum_packed(pa),
            pg_sys::pg_detoast_datum_packed(pb),
        );
        let (ba, bb) = (
            pgrx::varlena::varlena_to_byte_slice(da),
            pgrx::varlena::varlena_to_byte_slice(db),
        );
        if ba.len() != bb.len() {
            return false;
        }
        const CHUNK: usize = 1 << 20;
        ba.chunks(CHUNK).zip(bb.chunks(CHUNK)).all(|(x, y)| {
            crate::interrupt::check();
            x == y
        })
    }
}

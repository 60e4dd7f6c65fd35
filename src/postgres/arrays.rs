//! Building multi-dimensional `real[]` values (pgrx's `Vec<f32>` makes only 1-D arrays), and
//! the conversion of `double precision` to `real` that the functions taking client numbers use.

use pgrx::prelude::*;
use pgrx::{impl_sql_translatable, IntoDatum};

/// A `real[]` of the given dimensions, lower bounds 1.
pub struct RealArray {
    pub values: Vec<f32>,
    pub dims: Vec<i32>,
}

impl RealArray {
    /// `frames x 17 x 3`, the joint arrays' shape.
    pub fn joints(values: Vec<f32>) -> Self {
        let frames = (values.len() / crate::method::coding::skeleton::VALUES_PER_FRAME) as i32;
        RealArray {
            values,
            dims: vec![
                frames,
                crate::method::coding::skeleton::JOINT_COUNT as i32,
                3,
            ],
        }
    }
}

impl IntoDatum for RealArray {
    /// The array built in place: header, dimensions, lower bounds, then the values copied in one
    /// go (`construct_md_array` stores them one datum at a time, through a second copy of them).
    fn into_datum(self) -> Option<pg_sys::Datum> {
        let ndim = self.dims.len();
        // The header must not claim more values than are copied in (a panic is an ERROR).
        assert!(
            self.dims.iter().map(|&d| d as usize).product::<usize>() <= self.values.len(),
            "array dimensions beyond its values"
        );
        // ARR_OVERHEAD_NONULLS: the header and the two int arrays, then MAXALIGN.
        let header = std::mem::size_of::<pg_sys::ArrayType>() + 2 * 4 * ndim;
        let data_at = header.next_multiple_of(8);
        let bytes = data_at + 4 * self.values.len();
        // MaxAllocSize (memutils.h), the most palloc gives; callers stay far below it.
        const MAX_ALLOC: usize = 0x3fff_ffff;
        if bytes > MAX_ALLOC {
            crate::postgres::errors::raise(crate::error::MotionError::new(
                crate::error::ErrorKind::TooLarge,
                format!(
                    "an array of {} values is over the 1 GB a Postgres value may have",
                    self.values.len()
                ),
            ));
        }
        // SAFETY: `bytes` is under MAX_ALLOC and covers the header, dims, lower bounds and
        // values written below; the header and padding are zeroed (dataoffset 0: no NULL
        // bitmap) and the values copied over the rest. float4 is 4 bytes, int-aligned, stored
        // by value.
        unsafe {
            let array = pg_sys::palloc(bytes) as *mut pg_sys::ArrayType;
            std::ptr::write_bytes(array as *mut u8, 0, data_at);
            pgrx::set_varsize_4b(array as *mut pg_sys::varlena, bytes as i32);
            (*array).ndim = ndim as i32;
            (*array).elemtype = pg_sys::FLOAT4OID;
            let dims = (array as *mut u8).add(std::mem::size_of::<pg_sys::ArrayType>()) as *mut i32;
            for (k, &d) in self.dims.iter().enumerate() {
                *dims.add(k) = d;
                *dims.add(ndim + k) = 1;
            }
            std::ptr::copy_nonoverlapping(
                self.values.as_ptr(),
                (array as *mut u8).add(data_at) as *mut f32,
                self.values.len(),
            );
            Some(pg_sys::Datum::from(array))
        }
    }

    fn type_oid() -> pg_sys::Oid {
        pg_sys::FLOAT4ARRAYOID
    }
}

impl_sql_translatable!(RealArray, "real[]");

// SAFETY: the datum returned is the one `into_datum` built for this call.
unsafe impl pgrx::callconv::BoxRet for RealArray {
    unsafe fn box_into<'fcx>(
        self,
        fcinfo: &mut pgrx::callconv::FcInfo<'fcx>,
    ) -> pgrx::datum::Datum<'fcx> {
        match self.into_datum() {
            Some(datum) => unsafe { fcinfo.return_raw_datum(datum) },
            None => fcinfo.return_null(),
        }
    }
}

/// A `double precision` as `real`, as Postgres' own cast converts it: NaN and infinities pass
/// through (the method refuses them with 22000), a finite value beyond `real`'s range or one that
/// underflows to zero is 22003, naming `what`.
pub fn to_real(value: f64, what: impl FnOnce() -> String) -> crate::error::Result<f32> {
    let real = value as f32;
    if (real.is_infinite() && value.is_finite()) || (real == 0.0 && value != 0.0) {
        return Err(crate::error::MotionError::new(
            crate::error::ErrorKind::OutOfRange,
            format!("{} is {value}, out of the range of real", what()),
        ));
    }
    Ok(real)
}

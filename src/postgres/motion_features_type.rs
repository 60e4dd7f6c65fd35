//! The `motion_features` type: text and binary input and output, equality.
//! The value is a plain varlena holding `method::features`' on-disk format.

use std::ffi::{CStr, CString};

use pgrx::prelude::*;
use pgrx::Internal;

use super::errors::OrRaise;
use crate::error::{ErrorKind, MotionError};
use crate::method::features::MotionFeatures;
use crate::method::features_text::{from_text, to_text};

/// Decodes a stored value (the layout is checked, the derived fields are trusted).
pub fn stored(bytes: &[u8]) -> MotionFeatures {
    MotionFeatures::decode(bytes, ErrorKind::Corrupted).or_raise()
}

#[pg_extern(sql = false)]
fn motion_features_in(input: &CStr, _typoid: pg_sys::Oid, _typmod: i32) -> Vec<u8> {
    let text = input
        .to_str()
        .map_err(|_| MotionError::text("motion_features text is not valid UTF-8"))
        .or_raise();
    from_text(text).or_raise().encode()
}

#[pg_extern(sql = false)]
fn motion_features_out(value: &[u8]) -> CString {
    let text = to_text(&stored(value));
    CString::new(text).expect("JSON text has no NUL byte")
}

#[pg_extern(sql = false)]
fn motion_features_recv(mut buffer: Internal, _typoid: pg_sys::Oid, _typmod: i32) -> Vec<u8> {
    // SAFETY: Postgres passes a StringInfo to a type's receive function.
    let info = unsafe { buffer.get_mut::<pg_sys::StringInfoData>() }
        .expect("receive function called without a buffer");
    let start = info.cursor.max(0) as usize;
    let end = info.len.max(0) as usize;
    let bytes = if end > start {
        // SAFETY: data holds len bytes; cursor <= len.
        unsafe { std::slice::from_raw_parts(info.data.add(start) as *const u8, end - start) }
    } else {
        &[]
    };
    let value = MotionFeatures::decode_checked(bytes, ErrorKind::InvalidBinary).or_raise();
    info.cursor = info.len;
    value.encode()
}

#[pg_extern(sql = false)]
fn motion_features_send(value: &[u8]) -> Vec<u8> {
    // The on-disk format is already little-endian and versioned: send it as it is, once checked.
    stored(value);
    value.to_vec()
}

#[pg_extern(sql = false)]
fn motion_features_eq(a: &[u8], b: &[u8]) -> bool {
    a == b
}

#[pg_extern(sql = false)]
fn motion_features_ne(a: &[u8], b: &[u8]) -> bool {
    a != b
}

thread_local! {
    /// (pg_motion's extension OID, the OID of its motion_features type), read once per
    /// installation of the extension.
    static TYPE_OID: std::cell::Cell<(pg_sys::Oid, pg_sys::Oid)> =
        const { std::cell::Cell::new((pg_sys::InvalidOid, pg_sys::InvalidOid)) };
}

/// The OID of this installation's `motion_features` type: found through the extension's own
/// schema, never by a name on the search path, so a user's type of the same name is not it.
pub fn motion_features_oid() -> pg_sys::Oid {
    // SAFETY: a catalog lookup by a NUL-terminated name; with missing_ok false a missing
    // extension is an ERROR, not a return.
    let extension = unsafe { pg_sys::get_extension_oid(c"pg_motion".as_ptr(), false) };
    let (cached_for, oid) = TYPE_OID.with(|c| c.get());
    if cached_for == extension && oid != pg_sys::InvalidOid {
        return oid;
    }
    let oid = Spi::get_one_with_args::<pg_sys::Oid>(
        "SELECT t.oid FROM pg_catalog.pg_type t JOIN pg_catalog.pg_extension e \
         ON t.typnamespace OPERATOR(pg_catalog.=) e.extnamespace \
         WHERE e.oid OPERATOR(pg_catalog.=) $1 AND t.typname OPERATOR(pg_catalog.=) 'motion_features'",
        &[extension.into()],
    )
    .ok()
    .flatten()
    .unwrap_or_else(|| {
        super::errors::raise(MotionError::new(
            ErrorKind::UndefinedObject,
            "pg_motion's type motion_features is missing",
        ))
    });
    TYPE_OID.with(|c| c.set((extension, oid)));
    oid
}

/// Whether a column or value of type `oid` holds `motion_features` values: the type itself or
/// a domain over it.
pub fn is_motion_features(oid: pg_sys::Oid) -> bool {
    // SAFETY: getBaseType looks the type up in the syscache; an unknown oid is an ERROR.
    unsafe { pg_sys::getBaseType(oid) == motion_features_oid() }
}

//! The `motion_features` type: text and binary input and output, equality.
//! The value is a plain varlena holding `method::features`' on-disk format.

use std::ffi::{CStr, CString};

use pgrx::prelude::*;
use pgrx::Internal;

use super::errors::OrRaise;
use crate::error::{ErrorKind, MotionError};
use crate::method::value::features::MotionFeatures;
use crate::method::value::text::{from_text, to_text};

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
    /// Types found by `extension_type`: (function OID, type name, type OID).
    static SIBLING_TYPES: std::cell::RefCell<Vec<(pg_sys::Oid, &'static CStr, pg_sys::Oid)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// The OID of this installation's type `name`, found as a sibling of the extension function
/// `function` (same schema, same extension), never by a name on the search path, so a user's type
/// of the same name is not it. Kept per function OID: a recreated extension has new functions.
pub fn extension_type(function: pg_sys::Oid, name: &'static CStr) -> pg_sys::Oid {
    let cached = SIBLING_TYPES.with(|c| {
        c.borrow()
            .iter()
            .find(|(f, n, _)| *f == function && *n == name)
            .map(|(_, _, oid)| *oid)
    });
    if let Some(oid) = cached {
        return oid;
    }
    // SAFETY: a catalog lookup by OID and a NUL-terminated name; it returns InvalidOid when the
    // function is not a member of an extension or the extension has no such type.
    let oid = unsafe { pg_sys::get_function_sibling_type(function, name.as_ptr()) };
    if oid == pg_sys::InvalidOid {
        super::errors::raise(MotionError::new(
            ErrorKind::UndefinedObject,
            format!("pg_motion's type {} is missing", name.to_string_lossy()),
        ));
    }
    SIBLING_TYPES.with(|c| {
        let mut c = c.borrow_mut();
        c.truncate(15);
        c.insert(0, (function, name, oid));
    });
    oid
}

/// Whether a column or value of type `oid` holds `motion_features` values: the type itself or
/// a domain over it (`function`: the extension function asking, whose schema holds the type).
pub fn is_motion_features(oid: pg_sys::Oid, function: pg_sys::Oid) -> bool {
    // SAFETY: getBaseType looks the type up in the syscache; an unknown oid is an ERROR.
    unsafe { pg_sys::getBaseType(oid) == extension_type(function, c"motion_features") }
}

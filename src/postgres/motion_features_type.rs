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

#[pg_extern(immutable, strict, parallel_safe, sql = false)]
fn motion_features_in(input: &CStr, _typoid: pg_sys::Oid, _typmod: i32) -> Vec<u8> {
    let text = input
        .to_str()
        .map_err(|_| MotionError::text("motion_features text is not valid UTF-8"))
        .or_raise();
    from_text(text).or_raise().encode()
}

#[pg_extern(immutable, strict, parallel_safe, sql = false)]
fn motion_features_out(value: &[u8]) -> CString {
    let text = to_text(&stored(value));
    CString::new(text).expect("JSON text has no NUL byte")
}

#[pg_extern(immutable, strict, parallel_safe, sql = false)]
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

#[pg_extern(immutable, strict, parallel_safe, sql = false)]
fn motion_features_send(value: &[u8]) -> Vec<u8> {
    // The on-disk format is already little-endian and versioned: send it as it is, once checked.
    stored(value);
    value.to_vec()
}

#[pg_extern(immutable, strict, parallel_safe, sql = false)]
fn motion_features_eq(a: &[u8], b: &[u8]) -> bool {
    a == b
}

#[pg_extern(immutable, strict, parallel_safe, sql = false)]
fn motion_features_ne(a: &[u8], b: &[u8]) -> bool {
    a != b
}

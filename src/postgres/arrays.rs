//! Building multi-dimensional `real[]` values (pgrx's `Vec<f32>` makes only 1-D arrays).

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
        let frames = (values.len() / crate::method::skeleton::VALUES_PER_FRAME) as i32;
        RealArray {
            values,
            dims: vec![frames, crate::method::skeleton::JOINT_COUNT as i32, 3],
        }
    }
}

impl IntoDatum for RealArray {
    fn into_datum(self) -> Option<pg_sys::Datum> {
        let mut datums: Vec<pg_sys::Datum> = self
            .values
            .iter()
            .map(|v| pg_sys::Datum::from(v.to_bits() as usize))
            .collect();
        let mut dims = self.dims.clone();
        let mut lower_bounds = vec![1i32; dims.len()];
        // SAFETY: float4 is 4 bytes, passed by value, int-aligned; the arrays outlive the call,
        // which copies them into a new palloc'd array.
        let array = unsafe {
            pg_sys::construct_md_array(
                datums.as_mut_ptr(),
                std::ptr::null_mut(),
                dims.len() as i32,
                dims.as_mut_ptr(),
                lower_bounds.as_mut_ptr(),
                pg_sys::FLOAT4OID,
                4,
                true,
                pg_sys::TYPALIGN_INT as std::ffi::c_char,
            )
        };
        Some(pg_sys::Datum::from(array))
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

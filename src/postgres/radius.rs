//! Radius queries: the function behind `features <~| (q, r)::motion_radius`, which is
//! `features <~> q < r`, and the reading of a `motion_radius` value (also by the index).

use pgrx::prelude::*;
use pgrx::FromDatum;

use super::errors::{raise, OrRaise};
use super::similarity::{count_evaluation, pair_model, view};
use crate::error::{ErrorKind, MotionError};

/// The query and radius of a `motion_radius` value.
///
/// # Safety
/// `datum` must be a non-null `motion_radius` composite datum.
pub unsafe fn radius_query(datum: pg_sys::Datum) -> (Vec<u8>, f64) {
    unsafe {
        let header = pg_sys::pg_detoast_datum(datum.cast_mut_ptr()) as pg_sys::HeapTupleHeader;
        let (mut null_query, mut null_radius) = (false, false);
        let query = pg_sys::GetAttributeByNum(header, 1, &mut null_query);
        let radius = pg_sys::GetAttributeByNum(header, 2, &mut null_radius);
        match (
            <&[u8]>::from_datum(query, null_query),
            f64::from_datum(radius, null_radius),
        ) {
            (Some(f), Some(r)) => (f.to_vec(), r),
            _ => raise(MotionError::new(
                ErrorKind::NullValue,
                "a motion_radius needs both its query and its radius",
            )),
        }
    }
}

#[pg_extern(sql = false)]
fn motion_within_radius(
    features: &[u8],
    query: pgrx::Internal,
    fcinfo: pg_sys::FunctionCallInfo,
) -> bool {
    // SAFETY: the function is STRICT and declared on motion_radius, so the composite arrives as a
    // non-null motion_radius datum (read here rather than by pgrx's composite support).
    let (q, radius) = unsafe { radius_query(query.unwrap().expect("a motion_radius")) };
    let (a, b) = (view(features), view(&q));
    let model = pair_model(fcinfo, &a, &b);
    count_evaluation();
    crate::method::distance::cascade::score(&model.model, &a, &b).or_raise() < radius
}

//! `motion_features_trigger(joints_column, fps_column, features_column)`: fills a
//! `motion_features` column from a joint array and a frame rate on INSERT, and on UPDATE when
//! either changed. Columns are found by name in the row, never spliced into SQL.

use std::ffi::CStr;
use std::num::NonZeroUsize;

use pgrx::heap_tuple::PgHeapTuple;
use pgrx::prelude::*;
use pgrx::{AllocatedByPostgres, IntoDatum};

use super::errors::{raise, OrRaise};
use super::feature_functions::joint_values;
use super::motion_features_type::is_motion_features;
use crate::error::short;
use crate::error::{ErrorKind, MotionError};
use crate::method::features::{FeatureParams, MotionFeatures, Recorded};

fn column(
    tuple: &PgHeapTuple<'_, AllocatedByPostgres>,
    name: &str,
    role: &str,
) -> (NonZeroUsize, pg_sys::Oid) {
    match tuple.get_attribute_by_name(name) {
        Some((attno, att)) if !att.attisdropped => (attno, att.atttypid),
        _ => raise(MotionError::new(
            ErrorKind::UndefinedColumn,
            format!(
                "motion_features_trigger: the {role} column \"{}\" does not exist",
                short(name)
            ),
        )),
    }
}

fn type_name(oid: pg_sys::Oid) -> String {
    // SAFETY: format_type_be returns a palloc'd C string for any type oid.
    unsafe { CStr::from_ptr(pg_sys::format_type_be(oid)) }
        .to_string_lossy()
        .into_owned()
}

fn mismatch(role: &str, name: &str, oid: pg_sys::Oid, wanted: &str) -> ! {
    raise(MotionError::new(
        ErrorKind::DatatypeMismatch,
        format!(
            "motion_features_trigger: the {role} column \"{}\" is {}, not {wanted}",
            short(name),
            type_name(oid)
        ),
    ))
}

fn fps_of(
    tuple: &PgHeapTuple<'_, AllocatedByPostgres>,
    attno: NonZeroUsize,
    oid: pg_sys::Oid,
    name: &str,
) -> Option<f32> {
    // SAFETY: getBaseType reads the syscache for a type the row has.
    let got = match unsafe { pg_sys::getBaseType(oid) } {
        pg_sys::FLOAT4OID => tuple.get_by_index::<f32>(attno),
        pg_sys::FLOAT8OID => tuple
            .get_by_index::<f64>(attno)
            .map(|v| v.map(|x| x as f32)),
        pg_sys::INT4OID => tuple
            .get_by_index::<i32>(attno)
            .map(|v| v.map(|x| x as f32)),
        pg_sys::INT2OID => tuple
            .get_by_index::<i16>(attno)
            .map(|v| v.map(|x| x as f32)),
        _ => mismatch("fps", name, oid, "real, double precision or integer"),
    };
    got.unwrap_or_else(|e| raise(MotionError::invalid(e.to_string())))
}

fn joints_of(
    tuple: &PgHeapTuple<'_, AllocatedByPostgres>,
    attno: NonZeroUsize,
) -> Option<Vec<f32>> {
    tuple
        .get_by_index::<Array<'_, f32>>(attno)
        .unwrap_or_else(|e| raise(MotionError::invalid(e.to_string())))
        .map(|a| joint_values(a, Recorded::Clip).0)
}

#[pg_trigger(sql = false)]
fn motion_features_trigger<'a>(
    trigger: &'a pgrx::PgTrigger<'a>,
) -> Result<Option<PgHeapTuple<'a, impl pgrx::WhoAllocated>>, MotionError> {
    let usage = "Use it as: CREATE TRIGGER ... BEFORE INSERT OR UPDATE ON t FOR EACH ROW EXECUTE FUNCTION motion_features_trigger('joints', 'fps', 'features')";
    let args = trigger
        .extra_args()
        .map_err(|e| MotionError::invalid(e.to_string()))
        .or_raise();
    if args.len() != 3 {
        raise(
            MotionError::invalid(format!(
                "motion_features_trigger takes 3 arguments (joints column, fps column, features column), not {}",
                args.len()
            ))
            .with_hint(usage),
        );
    }
    let is_before_row = matches!(trigger.when(), Ok(pgrx::PgTriggerWhen::Before))
        && matches!(trigger.level(), pgrx::PgTriggerLevel::Row);
    let Some(new) = trigger.new().filter(|_| is_before_row) else {
        raise(
            MotionError::invalid(
                "motion_features_trigger must fire BEFORE INSERT OR UPDATE, FOR EACH ROW",
            )
            .with_hint(usage),
        );
    };
    let (joints_name, fps_name, features_name) = (&args[0], &args[1], &args[2]);
    let (joints_at, joints_type) = column(&new, joints_name, "joints");
    let (fps_at, fps_type) = column(&new, fps_name, "fps");
    let (features_at, features_type) = column(&new, features_name, "features");
    // Types by identity (a domain counts as its base type), never by name.
    // SAFETY: getBaseType reads the syscache for a type the row has.
    if unsafe { pg_sys::getBaseType(joints_type) } != pg_sys::FLOAT4ARRAYOID {
        mismatch("joints", joints_name, joints_type, "real[]");
    }
    if !is_motion_features(features_type) {
        mismatch("features", features_name, features_type, "motion_features");
    }

    let joints = joints_of(&new, joints_at);
    let fps = fps_of(&new, fps_at, fps_type, fps_name);
    if let Some(old) = trigger.old() {
        // An UPDATE that leaves the joints and the frame rate alone keeps its features.
        let unchanged =
            joints_of(&old, joints_at) == joints && fps_of(&old, fps_at, fps_type, fps_name) == fps;
        if unchanged {
            return Ok(Some(new.into_owned()));
        }
    }
    let datum = match (joints, fps) {
        (Some(values), Some(fps)) => {
            let features = MotionFeatures::compute(&values, fps, FeatureParams::default())
                .map_err(|e| MotionError {
                    message: format!("{} (column \"{joints_name}\")", e.message),
                    ..e
                })
                .or_raise();
            features.encode().into_datum()
        }
        // NULL joints or fps: no features (as motion_features gives).
        _ => None,
    };
    // SAFETY: getBaseType as above; domain_check reads the datum `encode` just made (or none)
    // and raises the domain's own error when a constraint fails.
    unsafe {
        if pg_sys::getBaseType(features_type) != features_type {
            pg_sys::domain_check(
                datum.unwrap_or(pg_sys::Datum::from(0usize)),
                datum.is_none(),
                features_type,
                std::ptr::null_mut(),
                std::ptr::null_mut(),
            );
        }
    }
    let mut row = new.into_owned();
    // SAFETY: the column was checked to be of type motion_features (or a domain over it, whose
    // constraints domain_check applied above), whose values are exactly the varlena bytes
    // `encode` writes.
    unsafe { row.set_by_index_unchecked(features_at, datum) };
    Ok(Some(row))
}

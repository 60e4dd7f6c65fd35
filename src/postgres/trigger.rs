//! `motion_features_trigger(joints_column, fps_column, features_column)`: fills a
//! `motion_features` column from a joint array and a frame rate on INSERT, and on UPDATE when
//! either changed. Columns are found by name in the row, never spliced into SQL.

use std::num::NonZeroUsize;

use pgrx::prelude::*;
use pgrx::{FromDatum, IntoDatum};

use super::errors::{raise, OrRaise};
use super::feature_functions::real_joints;
use super::motion_features_type::is_motion_features;
use super::rows::{base_type, mismatch, same_varlena, Column, Row, TriggerRows};
use crate::error::MotionError;
use crate::limits::Recorded;
use crate::method::value::features::MotionFeatures;
use crate::method::value::params::FeatureParams;

const TRIGGER: &str = "motion_features_trigger";

/// The joints of a row as the method reads them (None for NULL).
fn joints_of(row: &Row, column: Column) -> Option<Vec<f32>> {
    let datum = row.raw(column)?;
    // SAFETY: the column was checked to hold real[] (or a domain over it) values.
    let array = unsafe { Array::<f32>::from_datum(datum, false) }.expect("not NULL");
    Some(real_joints(array, Recorded::Clip).0)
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
    // SAFETY: the TriggerData of this call.
    let rows = unsafe { TriggerRows::of(trigger.trigger_data()) };
    // The row that will be stored: the inserted one, or the new one of an UPDATE.
    let (stored, old) = match &rows.new {
        Some(new) => (*new, Some(rows.row)),
        None => (rows.row, None),
    };
    let joints_column = stored.column(TRIGGER, "joints", joints_name);
    let fps_column = stored.column(TRIGGER, "fps", fps_name);
    let features_column = stored.column(TRIGGER, "features", features_name);
    let features_type = features_column.type_oid;
    // Types by identity (a domain counts as its base type), never by name.
    if base_type(joints_column.type_oid) != pg_sys::FLOAT4ARRAYOID {
        mismatch(
            TRIGGER,
            "joints",
            joints_name,
            joints_column.type_oid,
            "real[]",
        );
    }
    if !is_motion_features(features_type, trigger.trigger().tgfoid) {
        mismatch(
            TRIGGER,
            "features",
            features_name,
            features_type,
            "motion_features",
        );
    }
    let fps = stored.fps(TRIGGER, fps_name, fps_column);
    if let Some(old) = old {
        // An UPDATE that leaves the joints and the frame rate alone keeps its features (and
        // reads neither: the same stored joints compare by their raw form).
        if old.fps(TRIGGER, fps_name, fps_column) == fps
            && same_varlena(&old, &stored, joints_column)
        {
            return Ok(Some(new.into_owned()));
        }
    }
    let joints = joints_of(&stored, joints_column);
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
    let features_at =
        NonZeroUsize::new(features_column.attno as usize).expect("columns count from 1");
    // SAFETY: the column was checked to be of type motion_features (or a domain over it, whose
    // constraints domain_check applied above), whose values are exactly the varlena bytes
    // `encode` writes.
    unsafe { row.set_by_index_unchecked(features_at, datum) };
    Ok(Some(row))
}

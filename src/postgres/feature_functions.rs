//! SQL functions over joint arrays and `motion_features` values.

use pgrx::array::RawArray;
use pgrx::iter::TableIterator;
use pgrx::prelude::*;

use super::errors::{raise, OrRaise};
use super::motion_features_type::stored;
use crate::error::{ErrorKind, MotionError};
use crate::method::features::{
    check_frame_count, frames_of_shape, FeatureParams, MotionFeatures, Recorded,
};
use crate::method::runs::runs;
use crate::method::skeleton::{coded_joint, JOINT_NAMES, VALUES_PER_FRAME};

/// The flat values of a joint array after its shape and elements are checked:
/// `[frames][17][3]` or `[frames][51]`, no NULLs, at most `kind`'s frames. Also returns the
/// array's rank (3 or 2).
pub fn joint_values(joints: Array<'_, f32>, kind: Recorded) -> (Vec<f32>, usize) {
    // Too many values for any shape is refused before they are copied.
    if joints.len() > kind.max_frames() * VALUES_PER_FRAME {
        check_frame_count(joints.len() / VALUES_PER_FRAME, kind).or_raise();
    }
    if joints.contains_nulls() {
        let first = joints.iter().position(|v| v.is_none()).unwrap_or(0);
        raise(MotionError::new(
            ErrorKind::NullValue,
            format!(
                "joint array contains NULL: element {} (frame {}, joint {})",
                first + 1,
                first / VALUES_PER_FRAME + 1,
                JOINT_NAMES[(first % VALUES_PER_FRAME) / 3]
            ),
        ));
    }
    let values = joints
        .as_slice()
        .expect("NULLs were refused above")
        .to_vec();
    // SAFETY: `joints` came from Postgres as a valid array.
    let raw = unsafe { RawArray::from_array(joints) }.expect("a non-null array");
    frames_of_shape(raw.dims(), kind).or_raise();
    (values, raw.dims().len())
}

/// `motion_features(joints, fps, ...)`: NULL joints or fps give NULL; a NULL parameter (the SQL
/// default) takes `FeatureParams::default()`'s value.
#[pg_extern(sql = false)]
fn motion_features_from_joints(
    joints: Option<Array<'_, f32>>,
    fps: Option<f32>,
    lambda_scale: Option<f32>,
    noise_epsilon: Option<f32>,
    speed_threshold_scale: Option<f32>,
) -> Option<Vec<u8>> {
    let (values, _) = joint_values(joints?, Recorded::Clip);
    let d = FeatureParams::default();
    let params = FeatureParams {
        lambda_scale: lambda_scale.unwrap_or(d.lambda_scale),
        speed_threshold_scale: speed_threshold_scale.unwrap_or(d.speed_threshold_scale),
        noise_epsilon: noise_epsilon.unwrap_or(d.noise_epsilon),
    };
    Some(
        MotionFeatures::compute(&values, fps?, params)
            .or_raise()
            .encode(),
    )
}

#[pg_extern(sql = false)]
fn motion_joint_names() -> Vec<&'static str> {
    JOINT_NAMES.to_vec()
}

#[pg_extern(sql = false)]
fn motion_frame_count(features: &[u8]) -> i32 {
    stored(features).frames as i32
}

#[pg_extern(sql = false)]
fn motion_fps(features: &[u8]) -> f32 {
    stored(features).fps
}

#[pg_extern(sql = false)]
fn motion_body_scale(features: &[u8]) -> f32 {
    stored(features).body_scale
}

#[pg_extern(sql = false)]
fn motion_codes(features: &[u8], joint: &str) -> Vec<i32> {
    let slot = coded_joint(joint).or_raise();
    stored(features)
        .joint_codes(slot)
        .iter()
        .map(|&c| c as i32)
        .collect()
}

#[pg_extern(sql = false)]
fn motion_runs(
    features: &[u8],
    joint: &str,
) -> TableIterator<'static, (name!(space, i32), name!(frames, i32), name!(is_noise, bool))> {
    let slot = coded_joint(joint).or_raise();
    let value = stored(features);
    let rows: Vec<(i32, i32, bool)> = runs(value.joint_codes(slot), value.noise_min_frames)
        .into_iter()
        .map(|r| (r.space as i32, r.frames as i32, r.is_noise))
        .collect();
    TableIterator::new(rows)
}

#[pg_extern(sql = false)]
fn motion_speed(features: &[u8], joint: &str) -> f64 {
    let slot = coded_joint(joint).or_raise();
    stored(features).speed[slot] as f64
}

#[pg_extern(sql = false)]
fn motion_overall_speed(features: &[u8]) -> f64 {
    stored(features).overall_speed()
}

#[pg_extern(sql = false)]
fn motion_noise_fraction(features: &[u8], joint: &str) -> f64 {
    let slot = coded_joint(joint).or_raise();
    stored(features).noise[slot] as f64
}

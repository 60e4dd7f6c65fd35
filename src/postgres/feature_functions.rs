//! SQL functions over joint arrays and `motion_features` values.

use pgrx::array::RawArray;
use pgrx::array::Scalar;
use pgrx::datum::UnboxDatum;
use pgrx::iter::TableIterator;
use pgrx::prelude::*;

use super::arrays::to_real;
use super::errors::{raise, OrRaise};
use super::motion_features_type::stored;
use crate::error::{ErrorKind, MotionError};
use crate::limits::{check_frame_count, frames_of_shape, Recorded};
use crate::method::coding::runs::runs;
use crate::method::coding::skeleton::{coded_joint, JOINT_NAMES, PARENTS, VALUES_PER_FRAME};
use crate::method::value::features::MotionFeatures;
use crate::method::value::params::FeatureParams;

/// The flat values of a joint array after its shape and elements are checked:
/// `[frames][17][3]` or `[frames][51]`, no NULLs, at most `kind`'s frames. Also returns the
/// array's rank (3 or 2). `to_real` turns each element into the `real` the method reads (None:
/// out of `real`'s range, 22003); the copy checks for interrupts as it goes, so that a take of a
/// million frames (51 million values) can be cancelled while it is read.
pub fn joint_values<T>(
    joints: Array<'_, T>,
    kind: Recorded,
    to_real: impl Fn(T) -> Option<f32>,
) -> (Vec<f32>, usize)
where
    T: Scalar + UnboxDatum + Copy + std::fmt::Display,
{
    // Too many values for any shape is refused before they are copied.
    if joints.len() > kind.max_frames() * VALUES_PER_FRAME {
        check_frame_count(joints.len() / VALUES_PER_FRAME, kind).or_raise();
    }
    let place = |i: usize| {
        format!(
            "element {} (frame {}, joint {})",
            i + 1,
            i / VALUES_PER_FRAME + 1,
            JOINT_NAMES[(i % VALUES_PER_FRAME) / 3]
        )
    };
    if joints.contains_nulls() {
        let first = joints.iter().position(|v| v.is_none()).unwrap_or(0);
        raise(MotionError::new(
            ErrorKind::NullValue,
            format!("joint array contains NULL: {}", place(first)),
        ));
    }
    let elements = joints.as_slice().expect("NULLs were refused above");
    let mut values = Vec::with_capacity(elements.len());
    for (k, chunk) in elements.chunks(crate::interrupt::STRIDE * 64).enumerate() {
        crate::interrupt::check();
        for (j, &v) in chunk.iter().enumerate() {
            match to_real(v) {
                Some(real) => values.push(real),
                None => {
                    let i = k * crate::interrupt::STRIDE * 64 + j;
                    raise(MotionError::new(
                        ErrorKind::OutOfRange,
                        format!("joint array {} is {v}, out of the range of real", place(i)),
                    ))
                }
            }
        }
    }
    // SAFETY: `joints` came from Postgres as a valid array.
    let raw = unsafe { RawArray::from_array(joints) }.expect("a non-null array");
    frames_of_shape(raw.dims(), kind).or_raise();
    (values, raw.dims().len())
}

/// `joint_values` of a `real[]`.
pub fn real_joints(joints: Array<'_, f32>, kind: Recorded) -> (Vec<f32>, usize) {
    joint_values(joints, kind, Some)
}

/// `joint_values` of a `double precision[]`, each value converted as Postgres' cast to `real`
/// converts it.
pub fn double_joints(joints: Array<'_, f64>, kind: Recorded) -> (Vec<f32>, usize) {
    joint_values(joints, kind, |v| to_real(v, String::new).ok())
}

/// A `double precision` argument as `real` (NULL stays NULL), or 22003 naming it.
pub fn real_arg(value: Option<f64>, name: &str) -> Option<f32> {
    value.map(|v| to_real(v, || name.to_string()).or_raise())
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
    let (values, _) = real_joints(joints?, Recorded::Clip);
    features_of(
        values,
        fps?,
        lambda_scale,
        noise_epsilon,
        speed_threshold_scale,
    )
}

/// `motion_features(joints, fps, ...)` for `double precision` arguments, as client libraries send
/// them: converted to `real` as Postgres' cast converts them (out of range: 22003).
#[pg_extern(sql = false)]
fn motion_features_from_double_joints(
    joints: Option<Array<'_, f64>>,
    fps: Option<f64>,
    lambda_scale: Option<f64>,
    noise_epsilon: Option<f64>,
    speed_threshold_scale: Option<f64>,
) -> Option<Vec<u8>> {
    let fps = real_arg(fps, "fps");
    let lambda_scale = real_arg(lambda_scale, "lambda_scale");
    let noise_epsilon = real_arg(noise_epsilon, "noise_epsilon");
    let speed_threshold_scale = real_arg(speed_threshold_scale, "speed_threshold_scale");
    let (values, _) = double_joints(joints?, Recorded::Clip);
    features_of(
        values,
        fps?,
        lambda_scale,
        noise_epsilon,
        speed_threshold_scale,
    )
}

fn features_of(
    values: Vec<f32>,
    fps: f32,
    lambda_scale: Option<f32>,
    noise_epsilon: Option<f32>,
    speed_threshold_scale: Option<f32>,
) -> Option<Vec<u8>> {
    let d = FeatureParams::default();
    let params = FeatureParams {
        lambda_scale: lambda_scale.unwrap_or(d.lambda_scale),
        speed_threshold_scale: speed_threshold_scale.unwrap_or(d.speed_threshold_scale),
        noise_epsilon: noise_epsilon.unwrap_or(d.noise_epsilon),
    };
    Some(
        MotionFeatures::compute(&values, fps, params)
            .or_raise()
            .encode(),
    )
}

#[pg_extern(sql = false)]
fn motion_joint_names() -> Vec<&'static str> {
    JOINT_NAMES.to_vec()
}

#[pg_extern(sql = false)]
fn motion_joint_parents() -> Vec<Option<&'static str>> {
    PARENTS.iter().map(|p| p.map(|j| JOINT_NAMES[j])).collect()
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

/// `motion_limits()`: every limit the extension enforces, from the one table of them.
#[pg_extern(sql = false)]
fn motion_limits() -> TableIterator<
    'static,
    (
        name!(name, &'static str),
        name!(value, i64),
        name!(description, &'static str),
    ),
> {
    TableIterator::new(crate::limits::LIMITS)
}

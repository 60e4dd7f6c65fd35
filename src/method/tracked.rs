//! Queries from three tracked points (docs/method.md, "Three tracked points"): a VR headset and two
//! controllers give the head and both wrists and nothing else. Such a query has no body frame of
//! its own (no root, no hips) and no space codes (every relation needs the body), so it is
//! compared by the trajectory of its three points alone, in a frame both sides of a comparison
//! take from those three points: origin at the head's mean position, left along the mean of
//! lwrist - rwrist on the ground plane, in body scales. A whole-body row gives the same frame from
//! its stored trajectory (its head and wrists relative to the root, and the root's path), so a
//! tracked query compares with any stored value, through the same index (whose bound for it is
//! the exact distance at a leaf and the DTW of the points' heights above one, `index::bound`).

use crate::error::{MotionError, Result};
use crate::limits::{check_fps, check_frame_count, Recorded};
use crate::method::coding::runs::noise_min_frames;
use crate::method::coding::skeleton::{
    coded_slot, CODED_JOINT_COUNT, HEAD, JOINT_COUNT, JOINT_NAMES, LWRIST, RWRIST, VALUES_PER_FRAME,
};
use crate::method::parts::Part;
use crate::method::value::features::MotionFeatures;
use crate::method::value::format::TRAJECTORY_SAMPLES;
use crate::method::value::params::FeatureParams;
use crate::method::value::trajectory::{quantise, resample_rows, QUANTUM, ROOT_ROW, SAMPLE_WIDTH};

/// The joints a tracked query carries, in canonical order.
pub const TRACKED: [usize; 3] = [HEAD, LWRIST, RWRIST];

/// The head's height over the floor (its 90th percentile over the clip) in body scales (mean leg
/// lengths), which scales a tracked query as the legs scale a whole body: 1.74 on Bandai-2 and
/// 1.90 on HDM05 (medians over the development clips); 1.82, between them, ranks both sets'
/// tracked queries as well as any value from 1.65 to 1.9 (bench/results/tracked_scale.md).
pub const HEAD_HEIGHT_PER_SCALE: f64 = 1.82;

/// Samples of the three points: head, lwrist, rwrist x (x, up, z), in body scales.
type Sample = [f64; 9];

/// A stored trajectory's bytes, `TRAJECTORY_SAMPLES x 51`: what a comparison builds for a row
/// on the stack, once per pair.
pub type Trajectory = [i8; TRAJECTORY_SAMPLES * SAMPLE_WIDTH];

/// Whether `values` (`frames x 17 x 3`) are a tracked query: the head and both wrists finite in
/// every frame and every other joint NaN in every frame.
pub fn is_tracked(values: &[f32]) -> bool {
    !values.is_empty()
        && values.len().is_multiple_of(VALUES_PER_FRAME)
        && values.chunks_exact(VALUES_PER_FRAME).all(|frame| {
            (0..JOINT_COUNT).all(|j| {
                let xyz = &frame[j * 3..j * 3 + 3];
                if TRACKED.contains(&j) {
                    xyz.iter().all(|v| v.is_finite())
                } else {
                    xyz.iter().all(|v| v.is_nan())
                }
            })
        })
}

/// The features of a tracked query (`values` as [`is_tracked`] accepts them, world positions with
/// Y up and the floor at height 0): no codes (each joint stays in space 0), and the trajectory of
/// its three points in their own frame; its part is [`Part::TRACKED`].
pub fn features(values: &[f32], fps: f32, params: FeatureParams) -> Result<MotionFeatures> {
    let frames = values.len() / VALUES_PER_FRAME;
    check_frame_count(frames, Recorded::Clip)?;
    check_fps(fps)?;
    params.validate()?;
    let mut heights: Vec<f64> = values
        .chunks_exact(VALUES_PER_FRAME)
        .map(|f| f[HEAD * 3 + 1] as f64)
        .collect();
    heights.sort_by(f64::total_cmp);
    let height = heights[(heights.len() - 1) * 9 / 10];
    let scale = height / HEAD_HEIGHT_PER_SCALE;
    if !(scale.is_finite() && scale > 0.0 && (scale as f32).is_finite()) {
        return Err(MotionError::invalid(format!(
            "the head of a query from three tracked points must be above the floor to scale it, \
             its height is {height}"
        ))
        .with_hint(
            "Give positions with Y up and the floor at height 0, as VR runtimes report them.",
        ));
    }
    let mut rows = Vec::with_capacity(frames * 9);
    for (t, frame) in values.chunks_exact(VALUES_PER_FRAME).enumerate() {
        crate::interrupt::check_every(t);
        for j in TRACKED {
            rows.extend(
                frame[j * 3..j * 3 + 3]
                    .iter()
                    .map(|&v| (v as f64 / scale) as f32),
            );
        }
    }
    let resampled = resample_rows(&rows, 9, TRAJECTORY_SAMPLES);
    let samples: [Sample; TRAJECTORY_SAMPLES] =
        std::array::from_fn(|i| std::array::from_fn(|k| resampled[i * 9 + k] as f64));
    let mut value = MotionFeatures {
        frames: frames as u32,
        fps,
        body_scale: scale as f32,
        params,
        noise_min_frames: noise_min_frames(frames, fps as f64, params.noise_epsilon as f64),
        speed: [0.0; CODED_JOINT_COUNT],
        noise: [0.0; CODED_JOINT_COUNT],
        codes: vec![0; CODED_JOINT_COUNT * frames],
        code_samples: Vec::new(),
        trajectory: in_own_frame(&samples).to_vec(),
        part: Some(Part::TRACKED),
    };
    (value.speed, value.noise, value.code_samples) = value.derived();
    Ok(value)
}

/// A stored trajectory (`TRAJECTORY_SAMPLES x 51`) as a tracked query's: the head and wrists of a
/// whole-body value in their own frame; a tracked value's own is already that (this gives it back).
pub fn tracked_trajectory(stored: &[i8]) -> Trajectory {
    let samples: [Sample; TRAJECTORY_SAMPLES] = std::array::from_fn(|i| {
        let s = &stored[i * SAMPLE_WIDTH..(i + 1) * SAMPLE_WIDTH];
        let root = &s[ROOT_ROW * 3..ROOT_ROW * 3 + 3];
        std::array::from_fn(|k| {
            let (joint, axis) = (TRACKED[k / 3], k % 3);
            // Relative to the root, plus the root's path: where the joint is in the clip's frame.
            (s[coded_slot(joint) * 3 + axis] as f64 + root[axis] as f64) * QUANTUM as f64
        })
    });
    in_own_frame(&samples)
}

/// The three points' samples in their own frame, quantised into a trajectory (`samples x 51`,
/// zero outside the head's and wrists' rows): relative to the head's mean position, left along
/// the mean of lwrist - rwrist on the ground plane (a frame any turn or shift of the samples on
/// the ground gives again), front = left x up as the body frame's.
fn in_own_frame(samples: &[Sample; TRAJECTORY_SAMPLES]) -> Trajectory {
    let n = samples.len() as f64;
    let mut head = [0.0f64; 3];
    let mut across = [0.0f64; 2];
    for s in samples {
        for (k, h) in head.iter_mut().enumerate() {
            *h += s[k] / n;
        }
        across[0] += s[3] - s[6];
        across[1] += s[5] - s[8];
    }
    let len = across[0].hypot(across[1]);
    // Wrists that cancel out on average (never seen on a body) keep the sampled axes.
    let left = if len > 1e-9 {
        [across[0] / len, across[1] / len]
    } else {
        [1.0, 0.0]
    };
    let front = [-left[1], left[0]];
    let mut out = [0i8; TRAJECTORY_SAMPLES * SAMPLE_WIDTH];
    for (sample, row) in samples.iter().zip(out.chunks_exact_mut(SAMPLE_WIDTH)) {
        for (k, joint) in TRACKED.iter().enumerate() {
            let v = [
                sample[k * 3] - head[0],
                sample[k * 3 + 1] - head[1],
                sample[k * 3 + 2] - head[2],
            ];
            let at = coded_slot(*joint) * 3;
            row[at] = quantise((v[0] * left[0] + v[2] * left[1]) as f32);
            row[at + 1] = quantise(v[1] as f32);
            row[at + 2] = quantise((v[0] * front[0] + v[2] * front[1]) as f32);
        }
    }
    out
}

/// The hint of the error for a joint array holding a value that is not finite: what a tracked
/// query holds.
pub fn not_finite_hint() -> String {
    format!(
        "A query from three tracked points gives {}, {} and {} in every frame and NaN for every other joint.",
        JOINT_NAMES[HEAD], JOINT_NAMES[LWRIST], JOINT_NAMES[RWRIST]
    )
}

/// Where one of two values is a tracked query and the other is not: the other's head and wrists
/// in their own frame, and whether that other is `a`. `None` where both compare as they are.
pub fn tracked_row(
    a: &crate::method::value::view::FeaturesView,
    b: &crate::method::value::view::FeaturesView,
) -> Option<(Trajectory, bool)> {
    let tracked =
        |v: &crate::method::value::view::FeaturesView| v.part.is_some_and(Part::is_tracked);
    match (tracked(a), tracked(b)) {
        (false, true) => Some((tracked_trajectory(a.trajectory()), true)),
        (true, false) => Some((tracked_trajectory(b.trajectory()), false)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::distance::trajectory::{trajectory_distance_weighted, CoordinateWeights};
    use crate::method::test_poses::*;

    /// A clip's head and wrists, every other joint NaN.
    fn tracked_of(clip: &[f32]) -> Vec<f32> {
        let mut out = clip.to_vec();
        for frame in out.chunks_exact_mut(VALUES_PER_FRAME) {
            for j in (0..JOINT_COUNT).filter(|j| !TRACKED.contains(j)) {
                frame[j * 3..j * 3 + 3].fill(f32::NAN);
            }
        }
        out
    }

    fn distance(a: &[i8], b: &[i8]) -> f64 {
        let weights = CoordinateWeights::within(&Part::TRACKED.coordinates());
        trajectory_distance_weighted(a, b, QUANTUM, &weights)
    }

    #[test]
    fn only_the_head_and_wrists_with_nan_elsewhere_make_a_tracked_query() {
        let clip = walk_clip(40, 30.0, 2);
        assert!(!is_tracked(&clip));
        let tracked = tracked_of(&clip);
        assert!(is_tracked(&tracked));
        let mut one_missing = tracked.clone();
        one_missing[5 * VALUES_PER_FRAME + LWRIST * 3] = f32::NAN;
        assert!(!is_tracked(&one_missing));
        let mut one_more = tracked.clone();
        one_more[5 * VALUES_PER_FRAME + 3] = 0.0;
        assert!(!is_tracked(&one_more));
    }

    #[test]
    fn a_tracked_query_of_a_clip_is_near_the_clip_and_ignores_where_it_stands_and_faces() {
        let clip = walk_clip(60, 30.0, 3);
        let whole = MotionFeatures::compute(&clip, 30.0, FeatureParams::default()).unwrap();
        let query = features(&tracked_of(&clip), 30.0, FeatureParams::default()).unwrap();
        assert_eq!(query.part, Some(Part::TRACKED));
        assert!(query.codes.iter().all(|&c| c == 0));
        let row = tracked_trajectory(&whole.trajectory);
        // Only the head and wrists' rows are filled.
        let filled = Part::TRACKED.coordinates();
        for s in query.trajectory.chunks_exact(SAMPLE_WIDTH) {
            assert!(s.iter().zip(filled).all(|(&v, inside)| inside || v == 0));
        }
        let near = distance(&row, &query.trajectory);
        // The same walk moved, turned and taller: the same tracked query, to the quantum.
        let moved = scaled(&turned(&translated(&clip, [2.0, 0.0, -1.0]), 1.1), 1.3);
        let again = features(&tracked_of(&moved), 30.0, FeatureParams::default()).unwrap();
        let worst = query
            .trajectory
            .iter()
            .zip(&again.trajectory)
            .map(|(a, b)| (*a as i32 - *b as i32).abs())
            .max()
            .unwrap();
        assert!(worst <= 1, "{worst}");
        // A stored tracked trajectory is already in its own frame.
        let twice = tracked_trajectory(&query.trajectory);
        assert!(distance(&twice, &query.trajectory) < 0.02);
        // Another motion (standing, both hands going up over the head) is farther than the clip.
        let mut raise = Vec::new();
        for t in 0..60 {
            let mut frame = standing_frame();
            let head = frame[HEAD];
            for wrist in [LWRIST, RWRIST] {
                let up = t as f32 / 59.0;
                frame[wrist][1] += up * (head[1] + 0.3 - frame[wrist][1]);
            }
            raise.push(jittered(frame, t));
        }
        let other =
            MotionFeatures::compute(&flatten(&raise), 30.0, FeatureParams::default()).unwrap();
        let far = distance(&tracked_trajectory(&other.trajectory), &query.trajectory);
        assert!(near * 3.0 < far, "{near} {far}");
    }

    #[test]
    fn a_tracked_value_reads_back_from_its_text_and_bytes_and_refuses_a_part() {
        use crate::error::ErrorKind;
        use crate::method::value::text::{from_text, to_text};
        let query = features(
            &tracked_of(&walk_clip(40, 30.0, 4)),
            30.0,
            FeatureParams::default(),
        )
        .unwrap();
        let text = to_text(&query);
        assert!(text.contains(r#""tracked":true"#), "{text}");
        assert_eq!(from_text(&text).unwrap(), query);
        let bytes = query.encode();
        assert_eq!(
            MotionFeatures::decode_checked(&bytes, ErrorKind::InvalidBinary).unwrap(),
            query
        );
        // "tracked" needs the three points as its part.
        let arms = text.replace(
            r#""part":["head","lwrist","rwrist"]"#,
            r#""part":["lwrist","rwrist"]"#,
        );
        assert!(from_text(&arms).is_err());
        let e =
            crate::method::value::format::with_part(&bytes, Part::parse("arms").ok()).unwrap_err();
        assert_eq!(e.kind, ErrorKind::InvalidParameter);
    }

    #[test]
    fn a_tracked_query_needs_its_head_above_the_floor() {
        let mut tracked = tracked_of(&walk_clip(40, 30.0, 2));
        for frame in tracked.chunks_exact_mut(VALUES_PER_FRAME) {
            frame[HEAD * 3 + 1] = -1.0;
        }
        let e = features(&tracked, 30.0, FeatureParams::default()).unwrap_err();
        assert!(e.message.contains("above the floor"), "{e:?}");
    }
}

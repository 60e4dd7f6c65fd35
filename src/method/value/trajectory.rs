//! The compact body-normalised trajectory kept for re-ranking (docs/method.md, "Re-ranking"):
//! every coded joint relative to the root, and the root relative to where it is on average, in the clip's
//! body frame (left, up, front, taken from the mean facing over the clip), divided by the body
//! scale, resampled to a fixed number of samples over normalised time and quantised to one byte a
//! coordinate; in a long clip whose legs step, the legs' rows of each inner sample at the step's
//! phase near its time (`compact_trajectory`).
//!
//! The clip's frame rather than each frame's own: a turn (walk-turn-left against walk-turn-right)
//! and the way the root travels stay visible, while where the actor stands, which way the actor
//! faces and how tall the actor is still do not matter.

use crate::method::coding::body_frame::{norm, sub, BodyFrame, Positions};
use crate::method::coding::skeleton::{CODED_JOINT_COUNT, LANKLE, LHIP, RANKLE, ROOT, RTOE};

/// Coordinates a trajectory sample holds: 16 joints and the root x (left, up, front).
pub const SAMPLE_WIDTH: usize = (CODED_JOINT_COUNT + 1) * 3;
/// Where the root's row sits in a sample (after the 16 coded joints).
pub const ROOT_ROW: usize = CODED_JOINT_COUNT;

/// Quantisation step, in body scales: 1/40 of a leg length (about 2 cm on an adult) keeps the
/// error far below what separates motions, and +-127 steps cover +-3.2 leg lengths, more than any
/// joint reaches from the root.
pub const QUANTUM: f32 = 1.0 / 40.0;

/// The least time between two trajectory samples, in seconds, from which a clip's inner samples
/// are taken at the step's phase (`compact_trajectory`): 14 frames at 30 fps, a 16-sample
/// trajectory of 7 s or more, where two samples a gait cycle fall anywhere in its steps. Chosen on
/// the development data (bench/results/tuning.md, "Samples at the step's phase").
pub const PHASE_SPACING_SECONDS: f64 = 14.0 / 30.0;
/// How far apart, front to back, the ankles must come within a sample's window, at most against
/// least, for the legs to be stepping there, in body scales: half a leg length's stride is a step,
/// shifting one's weight is not. Chosen on the development data (bench/results/tuning.md,
/// "Samples at the step's phase").
pub const PHASE_STRIDE_SPREAD: f64 = 0.4;
/// The legs' coordinates at the start of a sample (hips, knees, ankles and toes: coded slots
/// `LHIP - 1` to `RTOE - 1`), the rows taken at the step's phase.
const LEGS_COORDINATES: usize = RTOE * 3;
const _: () = assert!(LHIP == 1 && ROOT == 0);

/// Running sums of the frames' facing and root position: the clip frame of any span of a
/// recording follows from two of them.
pub struct FrameSums {
    /// `left[t]` and `origin[t]`: sums over frames `0..t`.
    left: Vec<[f64; 3]>,
    origin: Vec<[f64; 3]>,
}

impl FrameSums {
    pub fn new(axes: &[BodyFrame]) -> Self {
        let mut left = Vec::with_capacity(axes.len() + 1);
        let mut origin = Vec::with_capacity(axes.len() + 1);
        let (mut l, mut o) = ([0.0f64; 3], [0.0f64; 3]);
        left.push(l);
        origin.push(o);
        for f in axes {
            for k in 0..3 {
                l[k] += f.left[k];
                o[k] += f.origin[k];
            }
            left.push(l);
            origin.push(o);
        }
        FrameSums { left, origin }
    }

    /// The body frame of frames `start..end` (`axes` are the recording's): the mean facing over
    /// them, origin at the root's mean position.
    pub fn clip_frame(&self, axes: &[BodyFrame], start: usize, end: usize) -> BodyFrame {
        let n = (end - start).max(1) as f64;
        let mut left = [0.0; 3];
        let mut origin = [0.0; 3];
        for k in 0..3 {
            left[k] = self.left[end][k] - self.left[start][k];
            origin[k] = (self.origin[end][k] - self.origin[start][k]) / n;
        }
        let len = norm(left);
        // A clip that turns a full circle has no mean facing: keep its first frame's.
        let left = if len > 1e-6 * n {
            [left[0] / len, 0.0, left[2] / len]
        } else {
            axes[start].left
        };
        BodyFrame {
            origin,
            left,
            front: [-left[2], 0.0, left[0]],
        }
    }
}

/// One frame's body-normalised row: the 16 coded joints relative to the root, then the root
/// relative to the clip's origin, in the clip's frame, in body scales. The clip's left and front
/// axes are horizontal (their Y is 0), so their products with Y are left out: adding a zero
/// changes no sum, so every number is what the three-term dot product gives, and this row is what
/// most of a long take's segmenting time is spent on.
#[inline(always)]
fn normalised_row(
    positions: &Positions,
    t: usize,
    clip: &BodyFrame,
    scale: f64,
) -> [f32; SAMPLE_WIDTH] {
    debug_assert!(clip.left[1] == 0.0 && clip.front[1] == 0.0);
    let per_scale = 1.0 / scale;
    let ([l0, _, l2], [f0, _, f2]) = (clip.left, clip.front);
    let frame = positions.frame(t);
    let root = [
        frame[ROOT * 3] as f64,
        frame[ROOT * 3 + 1] as f64,
        frame[ROOT * 3 + 2] as f64,
    ];
    // The rows' vectors coordinate by coordinate (the root is joint 0, the coded joints follow,
    // then the root against the clip's origin), so that the arithmetic runs two rows at once.
    const { assert!(ROOT == 0) };
    const ROWS: usize = SAMPLE_WIDTH / 3;
    let (mut x, mut y, mut z) = ([0.0f64; ROWS], [0.0f64; ROWS], [0.0f64; ROWS]);
    for (k, p) in frame[3..].chunks_exact(3).enumerate() {
        x[k] = p[0] as f64 - root[0];
        y[k] = p[1] as f64 - root[1];
        z[k] = p[2] as f64 - root[2];
    }
    [x[ROOT_ROW], y[ROOT_ROW], z[ROOT_ROW]] = sub(root, clip.origin);
    let mut row = [0.0f32; SAMPLE_WIDTH];
    for (k, out) in row.chunks_exact_mut(3).enumerate() {
        out[0] = ((x[k] * l0 + z[k] * l2) * per_scale) as f32;
        out[1] = (y[k] * per_scale) as f32;
        out[2] = ((x[k] * f0 + z[k] * f2) * per_scale) as f32;
    }
    row
}

/// Body-normalised positions of every frame: `frames x 51`, frame-major, unquantised. `axes` are
/// the frames' body frames (`body_frames`).
pub fn normalised_positions(positions: &Positions, axes: &[BodyFrame], scale: f64) -> Vec<f32> {
    let clip = FrameSums::new(axes).clip_frame(axes, 0, axes.len());
    let mut out = Vec::with_capacity(axes.len() * SAMPLE_WIDTH);
    for t in 0..axes.len() {
        crate::interrupt::check_every(t);
        out.extend_from_slice(&normalised_row(positions, t, &clip, scale));
    }
    out
}

/// Where sample `k` of `samples` over `n` rows falls: between rows `i` and `j`, `frac` of the way
/// (the first and last rows are kept).
fn sample_at(k: usize, samples: usize, n: usize) -> (usize, usize, f32) {
    let t = if samples > 1 {
        k as f64 * (n - 1) as f64 / (samples - 1) as f64
    } else {
        0.0
    };
    let i = (t.floor() as usize).min(n - 1);
    let j = (i + 1).min(n - 1);
    (i, j, (t - i as f64) as f32)
}

/// Resamples `frames x width` rows to `samples` rows over normalised time (linear interpolation;
/// the first and last rows are kept).
pub fn resample_rows(rows: &[f32], width: usize, samples: usize) -> Vec<f32> {
    let n = rows.len() / width;
    let mut out = Vec::with_capacity(samples * width);
    for k in 0..samples {
        let (i, j, frac) = sample_at(k, samples, n);
        for c in 0..width {
            let a = rows[i * width + c];
            let b = rows[j * width + c];
            out.push(a + (b - a) * frac);
        }
    }
    out
}

/// The quantised trajectory of `positions` in the body frame `clip` (`FrameSums::clip_frame`):
/// `samples x 51` bytes (as i8), frame-major. Only the rows the samples fall between are
/// normalised, so a span of a long take costs about the same as a short clip.
///
/// Where the samples lie `PHASE_SPACING_SECONDS` apart or more (at `fps`), regular samples fall
/// anywhere in a gait's steps, so two walks alike would sample their strides at unlike moments:
/// each inner sample's legs rows are then taken at the frame of the longest stride within half a
/// spacing of its time, where the legs step there (`stride_frame`); the upper body and the root
/// stay at the sample's own time (what the arms do and how the body travels keep their pace).
/// Otherwise, and for the first and last samples, the trajectory is the quantised
/// `resample_rows(normalised_positions(..))`.
#[inline(always)]
pub fn compact_trajectory(
    positions: &Positions,
    clip: &BodyFrame,
    scale: f64,
    fps: f32,
    samples: usize,
) -> Vec<i8> {
    let clip = *clip;
    let n = positions.frames();
    let spacing = if samples > 1 {
        (n - 1) as f64 / (samples - 1) as f64
    } else {
        0.0
    };
    let at_phase = spacing >= PHASE_SPACING_SECONDS * fps as f64;
    // The two rows the last sample fell between, kept for the next: short spans share them.
    let mut rows = [(usize::MAX, [0.0f32; SAMPLE_WIDTH]); 2];
    let mut out = Vec::with_capacity(samples * SAMPLE_WIDTH);
    for k in 0..samples {
        let (i, j, frac) = sample_at(k, samples, n);
        if rows[0].0 != i {
            if rows[1].0 == i {
                rows.swap(0, 1);
            } else {
                rows[0] = (i, normalised_row(positions, i, &clip, scale));
            }
        }
        let mut sample = [0i8; SAMPLE_WIDTH];
        if frac == 0.0 {
            // On a row: `a + (b - a) * 0` is `a` to the bit (or a zero of the other sign, which
            // quantises alike), so the next row is not needed.
            for (q, &a) in sample.iter_mut().zip(&rows[0].1) {
                *q = quantise(a);
            }
        } else {
            if rows[1].0 != j {
                rows[1] = (j, normalised_row(positions, j, &clip, scale));
            }
            for ((q, &a), &b) in sample.iter_mut().zip(&rows[0].1).zip(&rows[1].1) {
                *q = quantise(a + (b - a) * frac);
            }
        }
        if at_phase && k > 0 && k + 1 < samples {
            let time = i as f64 + frac as f64;
            if let Some(f) = stride_frame(positions, &clip, scale, time, spacing / 2.0) {
                let row = normalised_row(positions, f, &clip, scale);
                for (q, &a) in sample[..LEGS_COORDINATES].iter_mut().zip(&row) {
                    *q = quantise(a);
                }
            }
        }
        out.extend_from_slice(&sample);
    }
    out
}

/// The frame within `half` frames of `time` where the ankles lie farthest apart front to back
/// (either foot ahead; the first such frame), if their front-to-back gap spreads over more than
/// `PHASE_STRIDE_SPREAD` body scales among those frames, that is if the legs step there.
fn stride_frame(
    positions: &Positions,
    clip: &BodyFrame,
    scale: f64,
    time: f64,
    half: f64,
) -> Option<usize> {
    let first = (time - half).ceil().max(0.0) as usize;
    let last = ((time + half).floor() as usize).min(positions.frames() - 1);
    let [f0, _, f2] = clip.front;
    let (mut widest, mut widest_gap) = (first, -1.0f64);
    let (mut least, mut most) = (f64::INFINITY, f64::NEG_INFINITY);
    for t in first..=last {
        let (l, r) = (positions.at(t, LANKLE), positions.at(t, RANKLE));
        // The clip's front axis is horizontal: its Y is 0.
        let gap = ((l[0] - r[0]) * f0 + (l[2] - r[2]) * f2) / scale;
        least = least.min(gap);
        most = most.max(gap);
        if gap.abs() > widest_gap {
            (widest, widest_gap) = (t, gap.abs());
        }
    }
    (most - least > PHASE_STRIDE_SPREAD).then_some(widest)
}

/// `v` in quanta, rounded half away from zero and clamped to a byte: the same as
/// `(v / QUANTUM).round().clamp(-127.0, 127.0) as i8`, without a call to `roundf` and without
/// branches, so that a row of them compiles to vector instructions (quantising was most of a long
/// take's segmenting time). `q - trunc(q)` is exact for `0 <= q < 128`, so comparing it with one
/// half rounds exactly. NaN, which no trajectory holds (positions are checked finite), gives 127.
#[inline(always)]
pub(crate) fn quantise(v: f32) -> i8 {
    let q = (v / QUANTUM).abs();
    let q = if q <= 127.0 { q } else { 127.0 };
    // SAFETY: `q` is in 0..=127 (NaN fails the comparison and became 127), so the truncation is
    // defined and fits.
    let whole = unsafe { q.to_int_unchecked::<i32>() };
    let magnitude = whole + ((q - whole as f32) >= 0.5) as i32;
    (if v < 0.0 { -magnitude } else { magnitude }) as i8
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::coding::body_frame::{body_frames, body_scale};
    use crate::method::coding::skeleton::CHEST;
    use crate::method::test_poses::*;

    fn clip_of(p: &Positions) -> BodyFrame {
        let axes = body_frames(p, body_scale(p));
        FrameSums::new(&axes).clip_frame(&axes, 0, axes.len())
    }

    #[test]
    fn a_standing_pose_puts_the_head_up_and_the_left_wrist_left() {
        let clip = still_clip(standing_frame(), 5);
        let p = Positions::new(&clip);
        let t = compact_trajectory(&p, &clip_of(&p), body_scale(&p), 30.0, 8);
        assert_eq!(t.len(), 8 * SAMPLE_WIDTH);
        let head = 9 * 3; // slot of the head
        let lwrist = 14 * 3;
        // The root stands still at its mean position.
        assert_eq!(&t[ROOT_ROW * 3..ROOT_ROW * 3 + 3], &[0, 0, 0]);
        assert!(t[head + 1] > 20, "head up: {}", t[head + 1]);
        assert!(t[lwrist] > 5, "left wrist to the left: {}", t[lwrist]);
        assert!(
            t[lwrist + 3] < -5,
            "right wrist to the right: {}",
            t[lwrist + 3]
        );
    }

    #[test]
    fn the_trajectory_ignores_where_the_actor_stands_and_faces() {
        let clip = walk_clip(60, 30.0, 3);
        let moved = scaled(&turned(&translated(&clip, [2.0, 0.0, -1.0]), 1.1), 1.3);
        let a = Positions::new(&clip);
        let b = Positions::new(&moved);
        let ta = compact_trajectory(&a, &clip_of(&a), body_scale(&a), 30.0, 32);
        let tb = compact_trajectory(&b, &clip_of(&b), body_scale(&b), 30.0, 32);
        let worst = ta
            .iter()
            .zip(&tb)
            .map(|(x, y)| (*x as i32 - *y as i32).abs())
            .max()
            .unwrap();
        assert!(worst <= 1, "{worst}");
    }

    /// The regular samples of `clip`: the quantised resampling of its normalised rows.
    fn regular(clip: &[f32], samples: usize) -> Vec<i8> {
        let p = Positions::new(clip);
        let (scale, axes) = (body_scale(&p), body_frames(&p, body_scale(&p)));
        let rows = resample_rows(
            &normalised_positions(&p, &axes, scale),
            SAMPLE_WIDTH,
            samples,
        );
        rows.iter().map(|&v| quantise(v)).collect()
    }

    #[test]
    fn the_trajectory_is_the_quantised_resampling_of_the_normalised_rows() {
        let clip = walk_clip(47, 30.0, 5);
        let p = Positions::new(&clip);
        assert_eq!(
            compact_trajectory(&p, &clip_of(&p), body_scale(&p), 30.0, 16),
            regular(&clip, 16)
        );
    }

    /// The ankles' front-to-back gap of each sample of a trajectory, in quanta.
    fn strides(trajectory: &[i8]) -> Vec<i32> {
        let (l, r) = ((LANKLE - 1) * 3 + 2, (RANKLE - 1) * 3 + 2);
        let gaps = trajectory.chunks_exact(SAMPLE_WIDTH);
        gaps.map(|s| s[l] as i32 - s[r] as i32).collect()
    }

    #[test]
    fn a_long_walk_has_its_legs_sampled_at_its_longest_strides_and_the_rest_at_its_own_pace() {
        // Ten seconds at 30 fps: samples 20 frames apart, more than half a stride.
        let clip = walk_clip(300, 30.0, 2);
        let p = Positions::new(&clip);
        let t = compact_trajectory(&p, &clip_of(&p), body_scale(&p), 30.0, 16);
        let even = regular(&clip, 16);
        let widest = strides(&even).iter().map(|g| g.abs()).max().unwrap();
        let at_phase = strides(&t);
        let at_even = strides(&even);
        for k in 1..15 {
            assert!(
                at_phase[k].abs() * 100 >= widest * 95,
                "sample {k}: {at_phase:?} against {widest}"
            );
        }
        assert!(
            at_even[1..15].iter().any(|g| g.abs() * 2 < widest),
            "regular samples fall anywhere in the steps: {at_even:?}"
        );
        for (k, (a, b)) in t
            .chunks_exact(SAMPLE_WIDTH)
            .zip(even.chunks_exact(SAMPLE_WIDTH))
            .enumerate()
        {
            let upper = (CHEST - 1) * 3;
            assert_eq!(
                a[upper..],
                b[upper..],
                "the upper body and the root, sample {k}"
            );
            if k == 0 || k == 15 {
                assert_eq!(a, b, "the ends are kept");
            }
        }
    }

    #[test]
    fn short_walks_and_long_still_clips_are_sampled_regularly() {
        // The same 240 frames: 8 s at 30 fps are taken at the step's phase, 4 s at 60 fps not.
        let walk = walk_clip(240, 60.0, 4);
        let p = Positions::new(&walk);
        assert_eq!(
            compact_trajectory(&p, &clip_of(&p), body_scale(&p), 60.0, 16),
            regular(&walk, 16)
        );
        assert_ne!(
            compact_trajectory(&p, &clip_of(&p), body_scale(&p), 30.0, 16),
            regular(&walk, 16)
        );
        // Ten seconds standing: the legs do not step.
        let still = still_clip(standing_frame(), 300);
        let p = Positions::new(&still);
        assert_eq!(
            compact_trajectory(&p, &clip_of(&p), body_scale(&p), 30.0, 16),
            regular(&still, 16)
        );
    }

    #[test]
    fn quantising_rounds_half_away_from_zero_as_round_does() {
        let mut values = vec![0.0f32, -0.0, 1e-9, -1e-9, 1e9, -1e9, f32::MAX, f32::MIN];
        for k in -13_000..13_000 {
            let v = k as f32 * QUANTUM / 40.0;
            values.extend([
                v,
                f32::from_bits(v.to_bits() + 1),
                f32::from_bits(v.to_bits().wrapping_sub(1)),
            ]);
            let half = (k as f32 + 0.5) * QUANTUM;
            values.extend([
                half,
                f32::from_bits(half.to_bits() + 1),
                f32::from_bits(half.to_bits().wrapping_sub(1)),
            ]);
        }
        for v in values.into_iter().filter(|v| !v.is_nan()) {
            let expected = (v / QUANTUM).round().clamp(-127.0, 127.0) as i8;
            assert_eq!(quantise(v), expected, "{v}");
        }
    }

    #[test]
    fn resampling_rows_keeps_the_ends() {
        let rows = [0.0, 10.0, 1.0, 11.0, 2.0, 12.0];
        assert_eq!(
            resample_rows(&rows, 2, 5),
            vec![0.0, 10.0, 0.5, 10.5, 1.0, 11.0, 1.5, 11.5, 2.0, 12.0]
        );
    }
}

//! The compact body-normalised trajectory kept for re-ranking (docs/method.md, "Re-ranking"):
//! every coded joint relative to the root, and the root relative to where it is on average, in the clip's
//! body frame (left, up, front, taken from the mean facing over the clip), divided by the body
//! scale, resampled to a fixed number of samples over normalised time and quantised to one byte a
//! coordinate.
//!
//! The clip's frame rather than each frame's own: a turn (walk-turn-left against walk-turn-right)
//! and the way the root travels stay visible, while where the actor stands, which way the actor
//! faces and how tall the actor is still do not matter.

use super::body_frame::{body_frames, dot, norm, sub, BodyFrame, Positions};
use super::skeleton::{CODED_JOINT_COUNT, JOINT_COUNT, ROOT};

/// Coordinates a trajectory sample holds: 16 joints and the root x (left, up, front).
pub const SAMPLE_WIDTH: usize = (CODED_JOINT_COUNT + 1) * 3;
/// Where the root's row sits in a sample (after the 16 coded joints).
pub const ROOT_ROW: usize = CODED_JOINT_COUNT;

/// Quantisation step, in body scales: 1/40 of a leg length (about 2 cm on an adult) keeps the
/// error far below what separates motions, and +-127 steps cover +-3.2 leg lengths, more than any
/// joint reaches from the root.
pub const QUANTUM: f32 = 1.0 / 40.0;

/// The clip's body frame: the mean facing over the clip, origin at the root's mean position.
fn clip_frame(frames: &[BodyFrame]) -> BodyFrame {
    let n = frames.len().max(1) as f64;
    let mut left = [0.0; 3];
    let mut origin = [0.0; 3];
    for f in frames {
        for k in 0..3 {
            left[k] += f.left[k];
            origin[k] += f.origin[k] / n;
        }
    }
    let len = norm(left);
    // A clip that turns a full circle has no mean facing: keep its first frame's.
    let left = if len > 1e-6 * n {
        [left[0] / len, 0.0, left[2] / len]
    } else {
        frames[0].left
    };
    BodyFrame {
        origin,
        left,
        front: [-left[2], 0.0, left[0]],
    }
}

/// Body-normalised positions of every frame: `frames x 51` (16 joints relative to the root, then
/// the root relative to its mean position), frame-major, unquantised.
pub fn normalised_positions(positions: &Positions, scale: f64) -> Vec<f32> {
    let frames = body_frames(positions, scale);
    let clip = clip_frame(&frames);
    let mut out = Vec::with_capacity(frames.len() * SAMPLE_WIDTH);
    let local = |v: [f64; 3]| {
        [
            dot(v, clip.left) / scale,
            v[1] / scale,
            dot(v, clip.front) / scale,
        ]
    };
    for t in 0..frames.len() {
        crate::interrupt::check_every(t);
        let root = positions.at(t, ROOT);
        for joint in 1..JOINT_COUNT {
            out.extend(
                local(sub(positions.at(t, joint), root))
                    .iter()
                    .map(|&v| v as f32),
            );
        }
        out.extend(local(sub(root, clip.origin)).iter().map(|&v| v as f32));
    }
    out
}

/// Resamples `frames x width` rows to `samples` rows over normalised time (linear interpolation;
/// the first and last rows are kept).
pub fn resample_rows(rows: &[f32], width: usize, samples: usize) -> Vec<f32> {
    let n = rows.len() / width;
    let mut out = Vec::with_capacity(samples * width);
    for k in 0..samples {
        let t = if samples > 1 {
            k as f64 * (n - 1) as f64 / (samples - 1) as f64
        } else {
            0.0
        };
        let i = (t.floor() as usize).min(n - 1);
        let j = (i + 1).min(n - 1);
        let frac = (t - i as f64) as f32;
        for c in 0..width {
            let a = rows[i * width + c];
            let b = rows[j * width + c];
            out.push(a + (b - a) * frac);
        }
    }
    out
}

/// The quantised trajectory: `samples x 51` bytes (as i8), frame-major.
pub fn compact_trajectory(positions: &Positions, scale: f64, samples: usize) -> Vec<i8> {
    let rows = normalised_positions(positions, scale);
    resample_rows(&rows, SAMPLE_WIDTH, samples)
        .iter()
        .map(|&v| (v / QUANTUM).round().clamp(-127.0, 127.0) as i8)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::body_frame::body_scale;
    use crate::method::test_poses::*;

    #[test]
    fn a_standing_pose_puts_the_head_up_and_the_left_wrist_left() {
        let clip = still_clip(standing_frame(), 5);
        let p = Positions::new(&clip);
        let t = compact_trajectory(&p, body_scale(&p), 8);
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
        let ta = compact_trajectory(&a, body_scale(&a), 32);
        let tb = compact_trajectory(&b, body_scale(&b), 32);
        let worst = ta
            .iter()
            .zip(&tb)
            .map(|(x, y)| (*x as i32 - *y as i32).abs())
            .max()
            .unwrap();
        assert!(worst <= 1, "{worst}");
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

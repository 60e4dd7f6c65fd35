//! Documented variations of a clip, for growing a benchmark library from real clips while keeping
//! their labels: a smooth time warp, a little positional noise, and optionally a left/right mirror.

use crate::method::coding::body_frame::{body_scale, Positions};
use crate::method::coding::skeleton::{mirror_joint, JOINT_COUNT, VALUES_PER_FRAME};
use crate::rng::Rng;

/// How strongly a variation warps time: output time `t` reads input time
/// `t + WARP * a * sin(pi t)` (normalised time), `a` uniform in [-1, 1]; 0.1 moves the middle of a
/// clip by up to a tenth of its length.
pub const WARP: f64 = 0.1;
/// Positional noise, uniform in +-this share of the body scale on every coordinate: 1% (under
/// 1 cm on an adult), well below what separates motions.
pub const NOISE: f64 = 0.01;

/// A variation of `values` (`frames x 51`): same frame count and rate, time warped, with noise,
/// mirrored left/right when `mirror` (x negated and every left joint's track swapped with its
/// right twin's). The same seed gives the same variation.
pub fn variation(values: &[f32], seed: u64, mirror: bool) -> Vec<f32> {
    let n = values.len() / VALUES_PER_FRAME;
    let mut rng = Rng::new(seed);
    let a = rng.unit() * 2.0 - 1.0;
    let scale = body_scale(&Positions::new(values));
    let mut out = Vec::with_capacity(values.len());
    for k in 0..n {
        crate::interrupt::check_every(k);
        let t = if n > 1 {
            k as f64 / (n - 1) as f64
        } else {
            0.0
        };
        let src =
            ((t + WARP * a * (std::f64::consts::PI * t).sin()).clamp(0.0, 1.0)) * (n - 1) as f64;
        let i = (src.floor() as usize).min(n - 1);
        let j = (i + 1).min(n - 1);
        let frac = src - i as f64;
        for joint in 0..JOINT_COUNT {
            let from = if mirror { mirror_joint(joint) } else { joint };
            for c in 0..3 {
                let x = values[i * VALUES_PER_FRAME + from * 3 + c] as f64;
                let y = values[j * VALUES_PER_FRAME + from * 3 + c] as f64;
                let mut v = x + (y - x) * frac + NOISE * scale * (rng.unit() * 2.0 - 1.0);
                if mirror && c == 0 {
                    v = -v;
                }
                out.push(v as f32);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::test_poses::walk_clip;
    use crate::method::value::features::MotionFeatures;

    #[test]
    fn a_variation_keeps_shape_and_stays_close() {
        let clip = walk_clip(60, 30.0, 2);
        let v = variation(&clip, 9, false);
        assert_eq!(v.len(), clip.len());
        assert_eq!(v, variation(&clip, 9, false));
        assert_ne!(v, variation(&clip, 10, false));
        let (f, g) = (
            MotionFeatures::compute(&clip, 30.0, Default::default()).unwrap(),
            MotionFeatures::compute(&v, 30.0, Default::default()).unwrap(),
        );
        assert!((f.body_scale - g.body_scale).abs() < 0.02 * f.body_scale);
    }

    #[test]
    fn a_mirrored_variation_swaps_sides() {
        let clip = walk_clip(30, 30.0, 4);
        let m = variation(&clip, 1, true);
        // The mirror's left wrist is the original right wrist with x negated (within noise).
        let lw = 15 * 3;
        let rw = 16 * 3;
        assert!((m[lw] + clip[rw]).abs() < 0.05);
    }
}

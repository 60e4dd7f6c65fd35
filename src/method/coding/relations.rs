//! The spatial rules of docs/method.md, "Spatial transformation features" (the paper's Fr, L,
//! H, Fa and the speed relation V), combined into one space code a joint and frame:
//! `16*Fr + 8*L + 4*H + 2*Fa + V`.

use crate::method::coding::body_frame::{dot, midpoint, norm, sub, BodyFrame, Positions, Vec3};
use crate::method::coding::skeleton::{
    coded_slot, Reference, CODED_JOINT_COUNT, JOINT_COUNT, JOINT_RULES, LANKLE, RANKLE,
};

/// Bit of `Fr`: in front of the root.
pub const BIT_FRONT: u8 = 16;
/// Bit of `L`: left of the root.
pub const BIT_LEFT: u8 = 8;
/// Bit of `H`: above the height reference.
pub const BIT_HIGH: u8 = 4;
/// Bit of `Fa`: farther from the distance reference than lambda body scales.
pub const BIT_FAR: u8 = 2;
/// Bit of `V`: faster than the joint's speed threshold.
pub const BIT_FAST: u8 = 1;
/// Number of bits of a space code, and the number of spaces.
pub const CODE_BITS: u32 = 5;
pub const SPACE_COUNT: u8 = 32;

/// The tunable scales of the rules (the SQL function's optional parameters).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RuleScales {
    /// Multiplies every joint's lambda of the `Fa` rule.
    pub lambda_scale: f64,
    /// Multiplies every joint's speed threshold of the `V` rule.
    pub speed_threshold_scale: f64,
}

impl Default for RuleScales {
    fn default() -> Self {
        RuleScales {
            lambda_scale: 1.0,
            speed_threshold_scale: 1.0,
        }
    }
}

fn reference_point(positions: &Positions, frame: usize, reference: Reference) -> Vec3 {
    match reference {
        Reference::Joint(j) => positions.at(frame, j),
        Reference::MidAnkles => midpoint(positions.at(frame, LANKLE), positions.at(frame, RANKLE)),
    }
}

/// Speed of every joint in every frame, in body scales per second: the central difference
/// `|x(t+2) - x(t-2)|` over four frames' time, with the window clipped at the clip's ends.
/// Layout: frame-major, `frames x 17`.
pub fn joint_speeds(positions: &Positions, fps: f64, scale: f64) -> Vec<f64> {
    let n = positions.frames();
    let mut speeds = vec![0.0; n * JOINT_COUNT];
    if n < 2 {
        return speeds;
    }
    for t in 0..n {
        crate::interrupt::check_every(t);
        let before = t.saturating_sub(2);
        let after = (t + 2).min(n - 1);
        let seconds = (after - before) as f64 / fps;
        for j in 0..JOINT_COUNT {
            let d = norm(sub(positions.at(after, j), positions.at(before, j)));
            speeds[t * JOINT_COUNT + j] = d / seconds / scale;
        }
    }
    speeds
}

/// Space codes of the 16 coded joints in every frame, joint-major: `codes[slot * frames + t]`.
/// `axes` are the frames' body frames (`body_frames`), `scale` the body scale (> 0).
pub fn space_codes(
    positions: &Positions,
    axes: &[BodyFrame],
    fps: f64,
    scale: f64,
    scales: RuleScales,
) -> Vec<u8> {
    let n = positions.frames();
    debug_assert_eq!(axes.len(), n);
    let speeds = joint_speeds(positions, fps, scale);
    let mut codes = vec![0u8; CODED_JOINT_COUNT * n];
    for (t, axis) in axes.iter().enumerate() {
        crate::interrupt::check_every(t);
        for joint in 1..JOINT_COUNT {
            let rules = &JOINT_RULES[joint];
            let x = positions.at(t, joint);
            let p = sub(x, axis.origin);
            let mut code = 0u8;
            if dot(p, axis.front) > 0.0 {
                code |= BIT_FRONT;
            }
            if dot(p, axis.left) > 0.0 {
                code |= BIT_LEFT;
            }
            let h_ref = reference_point(positions, t, rules.height_reference);
            if x[1] - h_ref[1] > 0.0 {
                code |= BIT_HIGH;
            }
            if let Some(far) = rules.far {
                let d_ref = reference_point(positions, t, far.reference);
                if norm(sub(x, d_ref)) > far.lambda as f64 * scales.lambda_scale * scale {
                    code |= BIT_FAR;
                }
            }
            let mu = rules.speed_threshold as f64 * scales.speed_threshold_scale;
            if speeds[t * JOINT_COUNT + joint] > mu {
                code |= BIT_FAST;
            }
            codes[coded_slot(joint) * n + t] = code;
        }
    }
    codes
}

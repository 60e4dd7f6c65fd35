//! The body-local frame of every frame (docs/method.md, "Skeleton and body frame"): origin at the root, up = world up
//! (Y), left = horizontal part of (lhip - rhip), front = left x up, and the clip's body scale.

use crate::method::coding::skeleton::{
    JOINT_COUNT, LANKLE, LHIP, LKNEE, LSHOULDER, RANKLE, RHIP, RKNEE, ROOT, RSHOULDER,
    VALUES_PER_FRAME,
};

pub type Vec3 = [f64; 3];

/// World positions of a clip: `frames x 17 x 3`, flat, Y up.
#[derive(Clone, Copy)]
pub struct Positions<'a> {
    values: &'a [f32],
}

impl<'a> Positions<'a> {
    /// `values.len()` must be a multiple of 51 (checked by the caller, see `features`).
    pub fn new(values: &'a [f32]) -> Self {
        debug_assert_eq!(values.len() % VALUES_PER_FRAME, 0);
        Positions { values }
    }

    pub fn frames(&self) -> usize {
        self.values.len() / VALUES_PER_FRAME
    }

    /// Frame `t`'s 51 values, joint by joint.
    #[inline]
    pub fn frame(&self, t: usize) -> &'a [f32] {
        &self.values[t * VALUES_PER_FRAME..(t + 1) * VALUES_PER_FRAME]
    }

    #[inline]
    pub fn at(&self, frame: usize, joint: usize) -> Vec3 {
        debug_assert!(joint < JOINT_COUNT);
        let i = frame * VALUES_PER_FRAME + joint * 3;
        [
            self.values[i] as f64,
            self.values[i + 1] as f64,
            self.values[i + 2] as f64,
        ]
    }
}

#[inline]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

#[inline]
pub fn midpoint(a: Vec3, b: Vec3) -> Vec3 {
    [
        (a[0] + b[0]) * 0.5,
        (a[1] + b[1]) * 0.5,
        (a[2] + b[2]) * 0.5,
    ]
}

/// World up: Y.
pub const UP: Vec3 = [0.0, 1.0, 0.0];

/// The axes of one frame. `left` and `front` are horizontal unit vectors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyFrame {
    pub origin: Vec3,
    pub left: Vec3,
    pub front: Vec3,
}

impl BodyFrame {
    /// Coordinates of a world point in this frame: (left, up, front), not yet scaled.
    #[inline]
    pub fn local(&self, point: Vec3) -> Vec3 {
        let p = sub(point, self.origin);
        [dot(p, self.left), p[1], dot(p, self.front)]
    }
}

/// The horizontal direction of `a - b`, normalised, or `None` when it is (nearly) vertical.
fn horizontal_direction(a: Vec3, b: Vec3, scale: f64) -> Option<Vec3> {
    let d = sub(a, b);
    let h = [d[0], 0.0, d[2]];
    let n = norm(h);
    // Relative to the body scale, so the test does not depend on the units of the capture.
    if n > 1e-6 * scale.max(f64::MIN_POSITIVE) {
        Some([h[0] / n, 0.0, h[2] / n])
    } else {
        None
    }
}

/// The body-local frame of every frame of a clip. Where neither the hips nor the shoulders give a
/// horizontal direction, the previous frame's axes are kept (and +X for a clip that starts so).
pub fn body_frames(positions: &Positions, scale: f64) -> Vec<BodyFrame> {
    let mut frames = Vec::with_capacity(positions.frames());
    let mut last_left: Vec3 = [1.0, 0.0, 0.0];
    for t in 0..positions.frames() {
        crate::interrupt::check_every(t);
        let left = horizontal_direction(positions.at(t, LHIP), positions.at(t, RHIP), scale)
            .or_else(|| {
                horizontal_direction(
                    positions.at(t, LSHOULDER),
                    positions.at(t, RSHOULDER),
                    scale,
                )
            })
            .unwrap_or(last_left);
        last_left = left;
        // front = left x up (right-handed, Y up): with left = +X, front = +Z.
        let front = [
            left[1] * UP[2] - left[2] * UP[1],
            left[2] * UP[0] - left[0] * UP[2],
            left[0] * UP[1] - left[1] * UP[0],
        ];
        frames.push(BodyFrame {
            origin: positions.at(t, ROOT),
            left,
            front,
        });
    }
    frames
}

/// The clip's body scale: mean leg length (hip-knee + knee-ankle), both sides, over all frames.
pub fn body_scale(positions: &Positions) -> f64 {
    let n = positions.frames();
    if n == 0 {
        return 0.0;
    }
    let mut total = 0.0;
    for t in 0..n {
        crate::interrupt::check_every(t);
        let leg = |hip, knee, ankle| {
            norm(sub(positions.at(t, hip), positions.at(t, knee)))
                + norm(sub(positions.at(t, knee), positions.at(t, ankle)))
        };
        total += 0.5 * (leg(LHIP, LKNEE, LANKLE) + leg(RHIP, RKNEE, RANKLE));
    }
    total / n as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::test_poses::standing_pose;

    #[test]
    fn facing_plus_z_puts_left_on_plus_x() {
        let pose = standing_pose();
        let p = Positions::new(&pose);
        let frames = body_frames(&p, body_scale(&p));
        let f = frames[0];
        assert!((f.left[0] - 1.0).abs() < 1e-9);
        assert!((f.front[2] - 1.0).abs() < 1e-9);
    }

    #[test]
    fn body_scale_is_the_leg_length() {
        let pose = standing_pose();
        let p = Positions::new(&pose);
        // The fixture's thigh and shin are 0.45 and 0.42 long.
        assert!((body_scale(&p) - 0.87).abs() < 1e-5, "{}", body_scale(&p));
    }
}

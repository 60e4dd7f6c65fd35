//! Hand-built poses and a small procedural walk, for the unit tests of the method.

use crate::method::coding::skeleton::*;

/// A person standing upright at the origin, facing +Z (left = +X), in metres.
pub fn standing_frame() -> [[f32; 3]; JOINT_COUNT] {
    let mut p = [[0.0f32; 3]; JOINT_COUNT];
    p[ROOT] = [0.0, 0.95, 0.0];
    p[LHIP] = [0.1, 0.95, 0.0];
    p[RHIP] = [-0.1, 0.95, 0.0];
    p[LKNEE] = [0.1, 0.50, 0.0];
    p[RKNEE] = [-0.1, 0.50, 0.0];
    p[LANKLE] = [0.1, 0.08, 0.0];
    p[RANKLE] = [-0.1, 0.08, 0.0];
    p[LTOE] = [0.1, 0.02, 0.12];
    p[RTOE] = [-0.1, 0.02, 0.12];
    p[CHEST] = [0.0, 1.30, 0.01];
    p[HEAD] = [0.0, 1.62, 0.03];
    p[LSHOULDER] = [0.18, 1.42, 0.0];
    p[RSHOULDER] = [-0.18, 1.42, 0.0];
    p[LELBOW] = [0.21, 1.14, -0.02];
    p[RELBOW] = [-0.21, 1.14, -0.02];
    p[LWRIST] = [0.23, 0.88, 0.02];
    p[RWRIST] = [-0.23, 0.88, 0.02];
    p
}

pub fn flatten(frames: &[[[f32; 3]; JOINT_COUNT]]) -> Vec<f32> {
    frames
        .iter()
        .flat_map(|f| f.iter().flat_map(|p| p.iter().copied()))
        .collect()
}

/// One standing frame, flat.
pub fn standing_pose() -> Vec<f32> {
    flatten(&[standing_frame()])
}

/// A clip of `n` copies of a frame.
pub fn still_clip(frame: [[f32; 3]; JOINT_COUNT], n: usize) -> Vec<f32> {
    flatten(&vec![frame; n])
}

/// A deterministic pseudo-random number in [-1, 1) (a 64-bit LCG).
pub struct Jitter(u64);

impl Jitter {
    pub fn new(seed: u64) -> Self {
        Jitter(
            seed.wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407),
        )
    }
    pub fn draw(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// A walk forward along +Z: legs and arms swing in opposition, the knees bend in swing, one
/// centimetre of jitter on every joint so that no relation sits exactly on its threshold.
pub fn walk_clip(frames: usize, fps: f32, seed: u64) -> Vec<f32> {
    let mut jitter = Jitter::new(seed);
    let mut out = Vec::with_capacity(frames);
    let stride_hz = 0.9f32;
    let speed = 1.2f32; // metres per second
    for t in 0..frames {
        let time = t as f32 / fps;
        let phase = 2.0 * std::f32::consts::PI * stride_hz * time;
        let mut p = standing_frame();
        let forward = speed * time;
        for joint in p.iter_mut() {
            joint[2] += forward;
        }
        let (thigh, shin) = (0.45f32, 0.42f32);
        for (side, hip, knee, ankle, toe) in [
            (0, LHIP, LKNEE, LANKLE, LTOE),
            (1, RHIP, RKNEE, RANKLE, RTOE),
        ] {
            let swing = 0.45 * (phase + side as f32 * std::f32::consts::PI).sin();
            let bend = 0.6 * (phase + side as f32 * std::f32::consts::PI).cos().max(0.0);
            let h = p[hip];
            let k = [h[0], h[1] - thigh * swing.cos(), h[2] + thigh * swing.sin()];
            let a_angle = swing - bend;
            let a = [
                k[0],
                k[1] - shin * a_angle.cos(),
                k[2] + shin * a_angle.sin(),
            ];
            p[knee] = k;
            p[ankle] = a;
            p[toe] = [a[0], a[1] - 0.06, a[2] + 0.12];
        }
        for (side, shoulder, elbow, wrist) in [
            (0, LSHOULDER, LELBOW, LWRIST),
            (1, RSHOULDER, RELBOW, RWRIST),
        ] {
            // Arms swing against the leg of their side.
            let swing = -0.35 * (phase + side as f32 * std::f32::consts::PI).sin();
            let s = p[shoulder];
            let e = [
                s[0] + 0.02,
                s[1] - 0.28 * swing.cos(),
                s[2] + 0.28 * swing.sin(),
            ];
            let w = [
                e[0] + 0.02,
                e[1] - 0.26 * (swing + 0.3).cos(),
                e[2] + 0.26 * (swing + 0.3).sin(),
            ];
            p[elbow] = e;
            p[wrist] = w;
        }
        for joint in p.iter_mut() {
            for c in joint.iter_mut() {
                *c += 0.01 * jitter.draw();
            }
        }
        out.push(p);
    }
    flatten(&out)
}

/// A frame with up to `0.01` of deterministic jitter on every coordinate.
pub fn jittered(mut frame: [[f32; 3]; JOINT_COUNT], seed: u64) -> [[f32; 3]; JOINT_COUNT] {
    let mut jitter = Jitter::new(seed);
    for joint in frame.iter_mut() {
        for c in joint.iter_mut() {
            *c += 0.01 * jitter.draw();
        }
    }
    frame
}

/// Applies `f` to every point of a flat clip.
pub fn map_points(values: &[f32], f: impl Fn([f32; 3]) -> [f32; 3]) -> Vec<f32> {
    values
        .chunks(3)
        .flat_map(|c| f([c[0], c[1], c[2]]))
        .collect()
}

pub fn translated(values: &[f32], by: [f32; 3]) -> Vec<f32> {
    map_points(values, |p| [p[0] + by[0], p[1] + by[1], p[2] + by[2]])
}

/// Turned about the vertical axis by `radians`.
pub fn turned(values: &[f32], radians: f32) -> Vec<f32> {
    let (s, c) = radians.sin_cos();
    map_points(values, |p| {
        [c * p[0] + s * p[2], p[1], -s * p[0] + c * p[2]]
    })
}

pub fn scaled(values: &[f32], k: f32) -> Vec<f32> {
    map_points(values, |p| [p[0] * k, p[1] * k, p[2] * k])
}

/// Mirrored left/right: x negated and every left joint's track swapped with its right twin's.
pub fn mirrored(values: &[f32]) -> Vec<f32> {
    let flipped = map_points(values, |p| [-p[0], p[1], p[2]]);
    let mut out = flipped.clone();
    for (f, frame) in flipped.chunks(VALUES_PER_FRAME).enumerate() {
        for j in 0..JOINT_COUNT {
            let m = mirror_joint(j);
            out[f * VALUES_PER_FRAME + 3 * m..f * VALUES_PER_FRAME + 3 * m + 3]
                .copy_from_slice(&frame[3 * j..3 * j + 3]);
        }
    }
    out
}

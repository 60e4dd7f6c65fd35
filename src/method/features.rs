//! The `motion_features` value: what METHOD.md sections 1-5 compute from a clip, and its
//! versioned on-disk format (little-endian, behind Postgres' varlena header):
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u16 | format version (1) |
//! | 2 | u16 | coded joints (16) |
//! | 4 | u32 | frames |
//! | 8 | f32 | fps |
//! | 12 | f32 | body scale, in the input's units |
//! | 16 | f32 | lambda scale used |
//! | 20 | f32 | speed threshold scale used |
//! | 24 | f32 | noise epsilon used |
//! | 28 | u32 | noise bound in frames (runs shorter than this are noise) |
//! | 32 | u32 | reserved, zero |
//! | 36 | f32 x 16 | space transformation speed per joint (transitions per second) |
//! | 100 | f32 x 16 | noise fraction per joint |
//! | 164 | u8 x 16 x frames | space codes, joint-major |

use super::body_frame::{body_scale, Positions};
use super::relations::{space_codes, RuleScales, SPACE_COUNT};
use super::runs::{cleaned_codes, noise_fraction, noise_min_frames, transformation_speed};
use super::skeleton::{CODED_JOINT_COUNT, VALUES_PER_FRAME};
use crate::error::{ErrorKind, MotionError, Result};

pub const FORMAT_VERSION: u16 = 1;
/// Fewest frames a clip may have: the speed relation and runs need two.
pub const MIN_FRAMES: usize = 2;
/// Most frames a clip may have: 100,000 frames is 55 minutes at 30 fps or 14 at 120 fps, and keeps
/// one value under 2 MB. Longer takes should be cut into clips before retrieval anyway.
pub const MAX_FRAMES: usize = 100_000;
/// Highest frame rate accepted: mocap systems record at up to a few hundred Hz.
pub const MAX_FPS: f32 = 10_000.0;
pub const HEADER_BYTES: usize = 36;
const SPEED_OFFSET: usize = HEADER_BYTES;
const NOISE_OFFSET: usize = SPEED_OFFSET + 4 * CODED_JOINT_COUNT;
pub const CODES_OFFSET: usize = NOISE_OFFSET + 4 * CODED_JOINT_COUNT;

/// The optional parameters of `motion_features(...)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeatureParams {
    pub lambda_scale: f32,
    pub speed_threshold_scale: f32,
    pub noise_epsilon: f32,
}

impl Default for FeatureParams {
    fn default() -> Self {
        FeatureParams {
            lambda_scale: 1.0,
            speed_threshold_scale: 1.0,
            // METHOD.md section 5's default; the prototype found noise removal about neutral.
            noise_epsilon: 0.03,
        }
    }
}

impl FeatureParams {
    pub fn validate(&self) -> Result<()> {
        if !(self.lambda_scale.is_finite() && self.lambda_scale > 0.0) {
            return Err(MotionError::invalid(format!(
                "lambda_scale must be a finite number above 0, not {}",
                self.lambda_scale
            )));
        }
        if !(self.speed_threshold_scale.is_finite() && self.speed_threshold_scale > 0.0) {
            return Err(MotionError::invalid(format!(
                "speed_threshold_scale must be a finite number above 0, not {}",
                self.speed_threshold_scale
            )));
        }
        if !(self.noise_epsilon.is_finite() && (0.0..1.0).contains(&self.noise_epsilon)) {
            return Err(MotionError::invalid(format!(
                "noise_epsilon must be at least 0 and below 1, not {}",
                self.noise_epsilon
            )));
        }
        Ok(())
    }
}

/// Checks the dimensions of a joint array: `[frames][17][3]` or `[frames][51]`.
/// Returns the number of frames.
pub fn frames_of_shape(dims: &[i32]) -> Result<usize> {
    let shape = || {
        dims.iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join("x")
    };
    let frames = match dims {
        [] => {
            return Err(MotionError::invalid(
                "joint array is empty: expected [frames][17][3] or [frames][51]",
            ))
        }
        [f, 17, 3] | [f, 51] => *f as usize,
        _ => {
            return Err(MotionError::invalid(format!(
                "joint array has shape {}: expected [frames][17][3] or [frames][51]",
                shape()
            ))
            .with_hint(
                "Give world positions of the 17 canonical joints, see motion_joint_names().",
            ))
        }
    };
    check_frame_count(frames)?;
    Ok(frames)
}

pub fn check_frame_count(frames: usize) -> Result<()> {
    if frames < MIN_FRAMES {
        return Err(MotionError::invalid(format!(
            "a clip needs at least {MIN_FRAMES} frames, this one has {frames}"
        )));
    }
    if frames > MAX_FRAMES {
        return Err(MotionError::new(
            ErrorKind::TooLarge,
            format!("a clip may have at most {MAX_FRAMES} frames, this one has {frames}"),
        )
        .with_hint("Cut long takes into clips."));
    }
    Ok(())
}

pub fn check_fps(fps: f32) -> Result<()> {
    if !fps.is_finite() {
        return Err(MotionError::new(
            ErrorKind::NotFinite,
            format!("fps must be finite, not {fps}"),
        ));
    }
    if !(fps > 0.0 && fps <= MAX_FPS) {
        return Err(MotionError::invalid(format!(
            "fps must be above 0 and at most {MAX_FPS}, not {fps}"
        )));
    }
    Ok(())
}

/// Checks that every value is finite; names the first one that is not.
pub fn check_finite(values: &[f32]) -> Result<()> {
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        let frame = i / VALUES_PER_FRAME;
        let joint = (i % VALUES_PER_FRAME) / 3;
        let axis = ["x", "y", "z"][i % 3];
        return Err(MotionError::new(
            ErrorKind::NotFinite,
            format!(
                "joint positions must be finite: {} of {} in frame {} is {}",
                axis,
                super::skeleton::JOINT_NAMES[joint],
                frame + 1,
                values[i]
            ),
        ));
    }
    Ok(())
}

/// Features of one clip (owned).
#[derive(Clone, Debug, PartialEq)]
pub struct MotionFeatures {
    pub frames: u32,
    pub fps: f32,
    pub body_scale: f32,
    pub params: FeatureParams,
    pub noise_min_frames: u32,
    pub speed: [f32; CODED_JOINT_COUNT],
    pub noise: [f32; CODED_JOINT_COUNT],
    /// Joint-major: `codes[slot * frames + t]`.
    pub codes: Vec<u8>,
}

impl MotionFeatures {
    /// Features of a clip given as flat world positions, `frames x 17 x 3`, Y up.
    pub fn compute(values: &[f32], fps: f32, params: FeatureParams) -> Result<Self> {
        if values.len() % VALUES_PER_FRAME != 0 {
            return Err(MotionError::invalid(format!(
                "joint array has {} values, not a multiple of {VALUES_PER_FRAME} (17 joints x 3)",
                values.len()
            )));
        }
        check_frame_count(values.len() / VALUES_PER_FRAME)?;
        check_fps(fps)?;
        params.validate()?;
        check_finite(values)?;
        let positions = Positions::new(values);
        let frames = positions.frames();
        let scale = body_scale(&positions);
        if !(scale.is_finite() && scale > 0.0) {
            return Err(MotionError::invalid(
                "the legs have no length (hip, knee and ankle coincide): cannot scale the body",
            ));
        }
        let scales = RuleScales {
            lambda_scale: params.lambda_scale as f64,
            speed_threshold_scale: params.speed_threshold_scale as f64,
        };
        let codes = space_codes(&positions, fps as f64, scale, scales);
        let min_frames = noise_min_frames(frames, fps as f64, params.noise_epsilon as f64);
        let mut value = MotionFeatures {
            frames: frames as u32,
            fps,
            body_scale: scale as f32,
            params,
            noise_min_frames: min_frames,
            speed: [0.0; CODED_JOINT_COUNT],
            noise: [0.0; CODED_JOINT_COUNT],
            codes,
        };
        let (speed, noise) = value.time_properties();
        value.speed = speed;
        value.noise = noise;
        Ok(value)
    }

    /// The codes of one coded joint (slot 0..16).
    pub fn joint_codes(&self, slot: usize) -> &[u8] {
        let n = self.frames as usize;
        &self.codes[slot * n..(slot + 1) * n]
    }

    /// Speed and noise fraction of every joint, derived from the codes.
    pub fn time_properties(&self) -> ([f32; CODED_JOINT_COUNT], [f32; CODED_JOINT_COUNT]) {
        let mut speed = [0.0f32; CODED_JOINT_COUNT];
        let mut noise = [0.0f32; CODED_JOINT_COUNT];
        for slot in 0..CODED_JOINT_COUNT {
            let codes = self.joint_codes(slot);
            let cleaned = cleaned_codes(codes, self.noise_min_frames);
            speed[slot] = transformation_speed(&cleaned, self.fps as f64) as f32;
            noise[slot] = noise_fraction(codes, self.noise_min_frames) as f32;
        }
        (speed, noise)
    }

    /// The motion's overall speed: the mean of the joints' space transformation speeds.
    pub fn overall_speed(&self) -> f64 {
        self.speed.iter().map(|&v| v as f64).sum::<f64>() / CODED_JOINT_COUNT as f64
    }

    /// The on-disk bytes (without the varlena header).
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(CODES_OFFSET + self.codes.len());
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(CODED_JOINT_COUNT as u16).to_le_bytes());
        out.extend_from_slice(&self.frames.to_le_bytes());
        for v in [
            self.fps,
            self.body_scale,
            self.params.lambda_scale,
            self.params.speed_threshold_scale,
            self.params.noise_epsilon,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.noise_min_frames.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        for v in self.speed.iter().chain(self.noise.iter()) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.codes);
        out
    }

    /// Decodes and fully validates bytes from an untrusted source (binary input, text input).
    pub fn decode_checked(bytes: &[u8], kind: ErrorKind) -> Result<Self> {
        let value = Self::decode(bytes, kind)?;
        value.validate(kind)?;
        Ok(value)
    }

    /// Decodes bytes; checks the layout but not the derived fields.
    pub fn decode(bytes: &[u8], kind: ErrorKind) -> Result<Self> {
        let bad =
            |why: String| MotionError::new(kind, format!("invalid motion_features value: {why}"));
        if bytes.len() < CODES_OFFSET {
            return Err(bad(format!(
                "{} bytes is shorter than the header",
                bytes.len()
            )));
        }
        let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]);
        let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        let f32_at = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        let version = u16_at(0);
        if version != FORMAT_VERSION {
            return Err(bad(format!(
                "format version {version} is not known to this build (it reads version {FORMAT_VERSION})"
            ))
            .with_hint("The value was written by another version of pg_motion."));
        }
        if u16_at(2) as usize != CODED_JOINT_COUNT {
            return Err(bad(format!(
                "{} coded joints, expected {CODED_JOINT_COUNT}",
                u16_at(2)
            )));
        }
        let frames = u32_at(4);
        if u32_at(32) != 0 {
            return Err(bad("reserved field is not zero".into()));
        }
        let expected = CODES_OFFSET as u64 + CODED_JOINT_COUNT as u64 * frames as u64;
        if bytes.len() as u64 != expected {
            return Err(bad(format!(
                "{} bytes, expected {expected} for {frames} frames",
                bytes.len()
            )));
        }
        let mut speed = [0.0f32; CODED_JOINT_COUNT];
        let mut noise = [0.0f32; CODED_JOINT_COUNT];
        for slot in 0..CODED_JOINT_COUNT {
            speed[slot] = f32_at(SPEED_OFFSET + 4 * slot);
            noise[slot] = f32_at(NOISE_OFFSET + 4 * slot);
        }
        Ok(MotionFeatures {
            frames,
            fps: f32_at(8),
            body_scale: f32_at(12),
            params: FeatureParams {
                lambda_scale: f32_at(16),
                speed_threshold_scale: f32_at(20),
                noise_epsilon: f32_at(24),
            },
            noise_min_frames: u32_at(28),
            speed,
            noise,
            codes: bytes[CODES_OFFSET..].to_vec(),
        })
    }

    /// Checks every field of a value from an untrusted source: ranges, codes, and that the derived
    /// speed and noise agree with the codes.
    pub fn validate(&self, kind: ErrorKind) -> Result<()> {
        let bad =
            |why: String| MotionError::new(kind, format!("invalid motion_features value: {why}"));
        check_frame_count(self.frames as usize).map_err(|e| bad(e.message))?;
        check_fps(self.fps).map_err(|e| bad(e.message))?;
        self.params.validate().map_err(|e| bad(e.message))?;
        if !(self.body_scale.is_finite() && self.body_scale > 0.0) {
            return Err(bad(format!(
                "body scale {} is not a positive number",
                self.body_scale
            )));
        }
        if self.codes.len() != CODED_JOINT_COUNT * self.frames as usize {
            return Err(bad("the codes do not cover every joint and frame".into()));
        }
        if let Some(c) = self.codes.iter().find(|&&c| c >= SPACE_COUNT) {
            return Err(bad(format!("space code {c} is outside 0..31")));
        }
        let bound = noise_min_frames(
            self.frames as usize,
            self.fps as f64,
            self.params.noise_epsilon as f64,
        );
        if bound != self.noise_min_frames {
            return Err(bad(format!(
                "noise bound of {} frames does not follow from epsilon {} ({bound} expected)",
                self.noise_min_frames, self.params.noise_epsilon
            )));
        }
        let (speed, noise) = self.time_properties();
        for slot in 0..CODED_JOINT_COUNT {
            let name = super::skeleton::JOINT_NAMES[slot + 1];
            if speed[slot].to_bits() != self.speed[slot].to_bits() {
                return Err(bad(format!(
                    "speed of {name} is {}, its codes give {}",
                    self.speed[slot], speed[slot]
                )));
            }
            if noise[slot].to_bits() != self.noise[slot].to_bits() {
                return Err(bad(format!(
                    "noise of {name} is {}, its codes give {}",
                    self.noise[slot], noise[slot]
                )));
            }
        }
        Ok(())
    }
}

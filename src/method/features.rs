//! The `motion_features` value: what METHOD.md sections 1-5 compute from a clip, plus the compact
//! trajectory of section 10, and its versioned on-disk format (little-endian, behind Postgres'
//! varlena header). Format 2:
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u16 | format version (2; version 1 had no code samples and no trajectory) |
//! | 2 | u16 | coded joints (16) |
//! | 4 | u32 | frames |
//! | 8 | f32 | fps |
//! | 12 | f32 | body scale, in the input's units |
//! | 16 | f32 | lambda scale used |
//! | 20 | f32 | speed threshold scale used |
//! | 24 | f32 | noise epsilon used |
//! | 28 | u32 | noise bound in frames (runs shorter than this are noise) |
//! | 32 | u16 | code samples per joint, `Lc` |
//! | 34 | u16 | trajectory samples, `Lt` |
//! | 36 | f32 | trajectory quantum, body scales per step |
//! | 40 | u32 | reserved, zero |
//! | 44 | f32 x 16 | space transformation speed per joint (transitions per second) |
//! | 108 | f32 x 16 | noise fraction per joint |
//! | 172 | u8 x 16 x Lc | cleaned codes resampled to Lc samples over normalised time, joint-major |
//! | . | i8 x Lt x 51 | trajectory, sample-major (16 joints and the root x left, up, front) |
//! | . | runs | space codes of every frame, run-length coded joint by joint (see `encode_runs`) |
//!
//! What the distances read (header, speed, code samples, trajectory) comes first and has a fixed
//! size for a given Lc and Lt, so a scan never touches the runs.
//! Format 1 (read, never written) ended its header at offset 36 with a reserved u32 at 32 and went
//! on with speed, noise and the frame codes.

use super::body_frame::{body_scale, Positions};
use super::relations::{space_codes, RuleScales, SPACE_COUNT};
use super::runs::{cleaned_codes, noise_fraction, noise_min_frames, transformation_speed};
use super::skeleton::{CODED_JOINT_COUNT, VALUES_PER_FRAME};
use super::trajectory::{compact_trajectory, QUANTUM, SAMPLE_WIDTH};
use crate::error::{ErrorKind, MotionError, Result};

pub const FORMAT_VERSION: u16 = 2;
/// The first format, which had neither code samples nor a trajectory.
pub const FORMAT_VERSION_1: u16 = 1;
/// Samples of each joint's cleaned code sequence the per-joint distance compares: METHOD.md
/// section 10 measured 32 best (16 loses about 0.005 mAP, 64 gains nothing).
pub const CODE_SAMPLES: usize = 16;
/// Samples of the re-ranking trajectory (see `trajectory`).
pub const TRAJECTORY_SAMPLES: usize = 16;
/// Fewest frames a clip may have: the speed relation and runs need two.
pub const MIN_FRAMES: usize = 2;
/// Most frames a clip may have: 100,000 frames is 55 minutes at 30 fps or 14 at 120 fps, and keeps
/// one value under 2 MB. Longer takes should be cut into clips before retrieval anyway.
pub const MAX_FRAMES: usize = 100_000;
/// Highest frame rate accepted: mocap systems record at up to a few hundred Hz.
pub const MAX_FPS: f32 = 10_000.0;
pub const HEADER_BYTES: usize = 44;
const SPEED_OFFSET: usize = HEADER_BYTES;
const NOISE_OFFSET: usize = SPEED_OFFSET + 4 * CODED_JOINT_COUNT;
pub const SAMPLES_OFFSET: usize = NOISE_OFFSET + 4 * CODED_JOINT_COUNT;
const V1_HEADER_BYTES: usize = 36;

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
    /// Cleaned codes resampled to `CODE_SAMPLES` a joint, joint-major (derived from `codes`).
    pub code_samples: Vec<u8>,
    /// Trajectory, `samples x 51` (empty for a value read in format 1).
    pub trajectory: Vec<i8>,
    pub trajectory_quantum: f32,
}

impl MotionFeatures {
    /// Features of a clip given as flat world positions, `frames x 17 x 3`, Y up.
    pub fn compute(values: &[f32], fps: f32, params: FeatureParams) -> Result<Self> {
        if !values.len().is_multiple_of(VALUES_PER_FRAME) {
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
            code_samples: Vec::new(),
            trajectory: compact_trajectory(&positions, scale, TRAJECTORY_SAMPLES),
            trajectory_quantum: QUANTUM,
        };
        value.derive();
        Ok(value)
    }

    /// The codes of one coded joint (slot 0..16).
    pub fn joint_codes(&self, slot: usize) -> &[u8] {
        let n = self.frames as usize;
        &self.codes[slot * n..(slot + 1) * n]
    }

    /// Sets the fields derived from the codes: speed, noise and the code samples.
    pub fn derive(&mut self) {
        let (speed, noise, samples) = self.derived();
        self.speed = speed;
        self.noise = noise;
        self.code_samples = samples;
    }

    /// Speed, noise fraction and code samples of every joint, derived from the codes.
    #[allow(clippy::type_complexity)]
    pub fn derived(&self) -> ([f32; CODED_JOINT_COUNT], [f32; CODED_JOINT_COUNT], Vec<u8>) {
        let mut speed = [0.0f32; CODED_JOINT_COUNT];
        let mut noise = [0.0f32; CODED_JOINT_COUNT];
        let mut samples = Vec::with_capacity(CODED_JOINT_COUNT * CODE_SAMPLES);
        for slot in 0..CODED_JOINT_COUNT {
            let codes = self.joint_codes(slot);
            let cleaned = cleaned_codes(codes, self.noise_min_frames);
            speed[slot] = transformation_speed(&cleaned, self.fps as f64) as f32;
            noise[slot] = noise_fraction(codes, self.noise_min_frames) as f32;
            samples.extend(sample_codes(&cleaned, CODE_SAMPLES));
        }
        (speed, noise, samples)
    }

    /// Whether the value carries a trajectory (format 2 does; format 1 did not).
    pub fn has_trajectory(&self) -> bool {
        !self.trajectory.is_empty()
    }

    /// The motion's overall speed: the mean of the joints' space transformation speeds.
    pub fn overall_speed(&self) -> f64 {
        self.speed.iter().map(|&v| v as f64).sum::<f64>() / CODED_JOINT_COUNT as f64
    }

    /// The on-disk bytes (without the varlena header).
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(
            SAMPLES_OFFSET + self.code_samples.len() + self.trajectory.len() + self.codes.len(),
        );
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
        out.extend_from_slice(&(CODE_SAMPLES as u16).to_le_bytes());
        out.extend_from_slice(&((self.trajectory.len() / SAMPLE_WIDTH) as u16).to_le_bytes());
        out.extend_from_slice(&self.trajectory_quantum.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        for v in self.speed.iter().chain(self.noise.iter()) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.code_samples);
        out.extend(self.trajectory.iter().map(|&v| v as u8));
        for slot in 0..CODED_JOINT_COUNT {
            encode_runs(self.joint_codes(slot), &mut out);
        }
        out
    }

    /// Decodes and fully validates bytes from an untrusted source (binary input, text input).
    pub fn decode_checked(bytes: &[u8], kind: ErrorKind) -> Result<Self> {
        let value = Self::decode(bytes, kind)?;
        value.validate(kind)?;
        // One value, one encoding: runs split or padded another way would compare unequal under
        // `=` to the same motion.
        if value.encode() != bytes {
            return Err(MotionError::new(
                kind,
                "invalid motion_features value: the runs are not in their canonical form",
            ));
        }
        Ok(value)
    }

    /// Decodes bytes; checks the layout but not the derived fields.
    pub fn decode(bytes: &[u8], kind: ErrorKind) -> Result<Self> {
        let bad =
            |why: String| MotionError::new(kind, format!("invalid motion_features value: {why}"));
        if bytes.len() < 4 {
            return Err(bad(format!(
                "{} bytes is shorter than the header",
                bytes.len()
            )));
        }
        let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]);
        let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        let f32_at = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        let version = u16_at(0);
        let (header, code_samples, trajectory_samples, quantum) = match version {
            FORMAT_VERSION if bytes.len() >= SAMPLES_OFFSET => {
                if u32_at(40) != 0 {
                    return Err(bad("reserved field is not zero".into()));
                }
                if u16_at(32) as usize != CODE_SAMPLES {
                    return Err(bad(format!("{} code samples, this build compares {CODE_SAMPLES}", u16_at(32))));
                }
                (HEADER_BYTES, CODE_SAMPLES, u16_at(34) as usize, f32_at(36))
            }
            FORMAT_VERSION_1 if bytes.len() >= V1_HEADER_BYTES + 128 => {
                if u32_at(32) != 0 {
                    return Err(bad("reserved field is not zero".into()));
                }
                (V1_HEADER_BYTES, 0, 0, 0.0)
            }
            FORMAT_VERSION | FORMAT_VERSION_1 => {
                return Err(bad(format!("{} bytes is shorter than the header", bytes.len())))
            }
            _ => {
                return Err(bad(format!(
                    "format version {version} is not known to this build (it reads versions 1 and {FORMAT_VERSION})"
                ))
                .with_hint("The value was written by another version of pg_motion."))
            }
        };
        if u16_at(2) as usize != CODED_JOINT_COUNT {
            return Err(bad(format!(
                "{} coded joints, expected {CODED_JOINT_COUNT}",
                u16_at(2)
            )));
        }
        let frames = u32_at(4);
        let speed_at = header;
        let noise_at = speed_at + 4 * CODED_JOINT_COUNT;
        let samples_at = noise_at + 4 * CODED_JOINT_COUNT;
        let trajectory_at = samples_at + CODED_JOINT_COUNT * code_samples;
        let codes_at = trajectory_at + trajectory_samples * SAMPLE_WIDTH;
        if frames as usize > MAX_FRAMES || bytes.len() < codes_at {
            return Err(bad(format!(
                "{} bytes do not hold a value of {frames} frames",
                bytes.len()
            )));
        }
        let codes = if version == FORMAT_VERSION_1 {
            let expected = codes_at as u64 + CODED_JOINT_COUNT as u64 * frames as u64;
            if bytes.len() as u64 != expected {
                return Err(bad(format!(
                    "{} bytes, expected {expected} for {frames} frames",
                    bytes.len()
                )));
            }
            bytes[codes_at..].to_vec()
        } else {
            let mut codes = Vec::with_capacity(CODED_JOINT_COUNT * frames as usize);
            let mut at = codes_at;
            for slot in 0..CODED_JOINT_COUNT {
                at = decode_runs(bytes, at, frames as usize, &mut codes).map_err(|why| {
                    bad(format!(
                        "runs of {}: {why}",
                        super::skeleton::JOINT_NAMES[slot + 1]
                    ))
                })?;
            }
            if at != bytes.len() {
                return Err(bad(format!(
                    "{} bytes after the last run",
                    bytes.len() - at
                )));
            }
            codes
        };
        let mut speed = [0.0f32; CODED_JOINT_COUNT];
        let mut noise = [0.0f32; CODED_JOINT_COUNT];
        for slot in 0..CODED_JOINT_COUNT {
            speed[slot] = f32_at(speed_at + 4 * slot);
            noise[slot] = f32_at(noise_at + 4 * slot);
        }
        let mut value = MotionFeatures {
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
            codes,
            code_samples: bytes[samples_at..trajectory_at].to_vec(),
            trajectory: bytes[trajectory_at..codes_at]
                .iter()
                .map(|&b| b as i8)
                .collect(),
            trajectory_quantum: quantum,
        };
        if version == FORMAT_VERSION_1 && value.frames as usize >= MIN_FRAMES {
            // Format 1 had no code samples: derive them, so every value compares alike.
            value.code_samples = value.derived().2;
        }
        Ok(value)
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
        // Every accepted value compares with every other alike: the trajectory has this build's
        // samples and quantum, so distances are symmetric and the index's boxes bound them.
        if self.trajectory.len() != TRAJECTORY_SAMPLES * SAMPLE_WIDTH {
            return Err(bad(format!(
                "the trajectory holds {} bytes, a value holds {TRAJECTORY_SAMPLES} samples of {SAMPLE_WIDTH}",
                self.trajectory.len()
            )));
        }
        if self.trajectory_quantum.to_bits() != QUANTUM.to_bits() {
            return Err(bad(format!(
                "trajectory quantum {} is not {QUANTUM}",
                self.trajectory_quantum
            )));
        }
        let (speed, noise, samples) = self.derived();
        if samples != self.code_samples {
            return Err(bad("the code samples do not follow from the codes".into()));
        }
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

/// `samples` codes picked over normalised time from a sequence (nearest frame: codes are
/// categories, not numbers to interpolate).
pub fn sample_codes(codes: &[u8], samples: usize) -> impl Iterator<Item = u8> + '_ {
    let n = codes.len();
    (0..samples).map(move |k| {
        let t = if samples > 1 {
            (k as f64 * (n - 1) as f64 / (samples - 1) as f64).round() as usize
        } else {
            0
        };
        codes[t.min(n - 1)]
    })
}

/// Run-length codes one joint's code sequence: a byte a run, the space in the low 5 bits and the
/// length less one in the high 3 bits; a length over 7 stores 7 there and the rest (length - 8)
/// follows as a little-endian base-128 varint. Flickering runs of 1-7 frames, the common case of
/// real captures, take one byte.
fn encode_runs(codes: &[u8], out: &mut Vec<u8>) {
    for run in super::runs::runs(codes, 0) {
        let len = run.frames;
        if len <= 7 {
            out.push(run.space | (((len - 1) as u8) << 5));
        } else {
            out.push(run.space | (7 << 5));
            let mut rest = len - 8;
            loop {
                let byte = (rest & 0x7f) as u8;
                rest >>= 7;
                if rest == 0 {
                    out.push(byte);
                    break;
                }
                out.push(byte | 0x80);
            }
        }
    }
}

/// Reads one joint's runs from `bytes[at..]` until they cover `frames` frames; returns where they
/// end.
fn decode_runs(
    bytes: &[u8],
    mut at: usize,
    frames: usize,
    out: &mut Vec<u8>,
) -> std::result::Result<usize, String> {
    let mut covered = 0usize;
    while covered < frames {
        let head = *bytes.get(at).ok_or("the value ends inside the runs")?;
        at += 1;
        let mut len = ((head >> 5) as usize) + 1;
        if len == 8 {
            let mut rest = 0usize;
            let mut shift = 0;
            loop {
                let byte = *bytes.get(at).ok_or("the value ends inside a run length")?;
                at += 1;
                if shift > 21 {
                    return Err("a run length is too long".into());
                }
                rest |= ((byte & 0x7f) as usize) << shift;
                shift += 7;
                if byte & 0x80 == 0 {
                    break;
                }
            }
            len = 8 + rest;
        }
        if covered + len > frames {
            return Err(format!("runs cover more than {frames} frames"));
        }
        out.extend(std::iter::repeat_n(head & 0x1f, len));
        covered += len;
    }
    Ok(at)
}

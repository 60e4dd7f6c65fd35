//! The `motion_features` value: what docs/method.md ("Spatial transformation features", "Time
//! properties") computes from a clip, plus the compact trajectory of "Re-ranking"; computed from a
//! recording (`recording`), stored in `format`'s layout, checked here when it comes from outside.

use super::format::{
    decode_runs, encode_runs, invalid, joint_values, Header, CODE_SAMPLES, CODE_SAMPLES_AT,
    NOISE_AT, RUNS_AT, SPEED_AT, TRAJECTORY_AT, TRAJECTORY_SAMPLES,
};
use super::params::FeatureParams;
use super::trajectory::SAMPLE_WIDTH;
use crate::error::{ErrorKind, MotionError, Result};
use crate::limits::{check_fps, check_frame_count, Recorded};
use crate::method::coding::relations::SPACE_COUNT;
use crate::method::coding::runs::{joint_properties, noise_min_frames, runs, sample_frames};
use crate::method::coding::skeleton::CODED_JOINT_COUNT;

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
    /// Trajectory, `TRAJECTORY_SAMPLES x 51`, in steps of `QUANTUM` body scales.
    pub trajectory: Vec<i8>,
    /// The joints the value compares as a query (`motion_part`); `None` for the whole body.
    pub part: Option<crate::method::parts::Part>,
}

impl MotionFeatures {
    /// The codes of one coded joint (slot 0..16).
    pub fn joint_codes(&self, slot: usize) -> &[u8] {
        let n = self.frames as usize;
        &self.codes[slot * n..(slot + 1) * n]
    }

    /// Speed, noise fraction and code samples of every joint, derived from the codes.
    #[allow(clippy::type_complexity)]
    pub fn derived(&self) -> ([f32; CODED_JOINT_COUNT], [f32; CODED_JOINT_COUNT], Vec<u8>) {
        let mut speed = [0.0f32; CODED_JOINT_COUNT];
        let mut noise = [0.0f32; CODED_JOINT_COUNT];
        let mut samples = Vec::with_capacity(CODED_JOINT_COUNT * CODE_SAMPLES);
        let n = self.frames as usize;
        let picks = sample_frames(n, CODE_SAMPLES);
        for slot in 0..CODED_JOINT_COUNT {
            let all = runs(self.joint_codes(slot), self.noise_min_frames);
            (speed[slot], noise[slot]) = joint_properties(&all, n, self.fps, &picks, &mut samples);
        }
        (speed, noise, samples)
    }

    /// The motion's overall speed: the mean of the joints' space transformation speeds.
    pub fn overall_speed(&self) -> f64 {
        self.speed.iter().map(|&v| v as f64).sum::<f64>() / CODED_JOINT_COUNT as f64
    }

    fn header(&self) -> Header {
        Header {
            frames: self.frames,
            fps: self.fps,
            body_scale: self.body_scale,
            params: self.params,
            noise_min_frames: self.noise_min_frames,
            part: self.part,
        }
    }

    /// The stored bytes (without the varlena header), in `format`'s layout.
    pub fn encode(&self) -> Vec<u8> {
        self.encode_with(|slot, out| encode_runs(self.joint_codes(slot), out))
    }

    /// The stored bytes, each joint's runs written by `runs(slot, out)`.
    pub(super) fn encode_with(&self, mut runs: impl FnMut(usize, &mut Vec<u8>)) -> Vec<u8> {
        let mut out = Vec::with_capacity(RUNS_AT + 4 * self.frames as usize);
        self.header().write(&mut out);
        for v in self.speed.iter().chain(self.noise.iter()) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.code_samples);
        out.extend(self.trajectory.iter().map(|&v| v as u8));
        for slot in 0..CODED_JOINT_COUNT {
            runs(slot, &mut out);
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
        let header = Header::parse(bytes, kind)?;
        let frames = header.frames as usize;
        let mut codes = Vec::with_capacity(CODED_JOINT_COUNT * frames);
        let mut at = RUNS_AT;
        for slot in 0..CODED_JOINT_COUNT {
            at = decode_runs(bytes, at, frames, &mut codes).map_err(|why| {
                invalid(
                    kind,
                    format!(
                        "runs of {}: {why}",
                        crate::method::coding::skeleton::JOINT_NAMES[slot + 1]
                    ),
                )
            })?;
        }
        if at != bytes.len() {
            return Err(invalid(
                kind,
                format!("{} bytes after the last run", bytes.len() - at),
            ));
        }
        Ok(MotionFeatures {
            frames: header.frames,
            fps: header.fps,
            body_scale: header.body_scale,
            params: header.params,
            noise_min_frames: header.noise_min_frames,
            part: header.part,
            speed: joint_values(bytes, SPEED_AT),
            noise: joint_values(bytes, NOISE_AT),
            codes,
            code_samples: bytes[CODE_SAMPLES_AT..TRAJECTORY_AT].to_vec(),
            trajectory: bytes[TRAJECTORY_AT..RUNS_AT]
                .iter()
                .map(|&b| b as i8)
                .collect(),
        })
    }

    /// Checks every field of a value from an untrusted source: ranges, codes, and that the derived
    /// speed and noise agree with the codes.
    pub fn validate(&self, kind: ErrorKind) -> Result<()> {
        let bad =
            |why: String| MotionError::new(kind, format!("invalid motion_features value: {why}"));
        check_frame_count(self.frames as usize, Recorded::Clip).map_err(|e| bad(e.message))?;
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
        let (speed, noise, samples) = self.derived();
        if samples != self.code_samples {
            return Err(bad("the code samples do not follow from the codes".into()));
        }
        for slot in 0..CODED_JOINT_COUNT {
            let name = crate::method::coding::skeleton::JOINT_NAMES[slot + 1];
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

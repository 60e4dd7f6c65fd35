//! The `motion_features` value: what docs/method.md ("Spatial transformation features", "Time
//! properties") computes from a clip, plus the compact trajectory of "Re-ranking". Its stored
//! form is `format`'s.

use std::borrow::Cow;

use super::body_frame::{body_frames, body_scale, BodyFrame, Positions};
use super::format::{
    decode_runs, encode_runs, invalid, joint_values, write_runs, Header, CODE_SAMPLES,
    CODE_SAMPLES_AT, NOISE_AT, RUNS_AT, SPEED_AT, TRAJECTORY_AT, TRAJECTORY_SAMPLES,
};
use super::relations::{space_codes, RuleScales, SPACE_COUNT};
use super::runs::{
    cleaned_runs, noise_fraction_of_runs, noise_min_frames, runs, sample_frames, sample_runs,
    transformation_speed, Run, RunIndex,
};
use super::skeleton::{CODED_JOINT_COUNT, VALUES_PER_FRAME};
use super::trajectory::{compact_trajectory, FrameSums, SAMPLE_WIDTH};
use crate::error::{ErrorKind, MotionError, Result};

/// Fewest frames a clip may have: the speed relation and runs need two.
pub const MIN_FRAMES: usize = 2;
/// Most frames a clip may have: 100,000 frames is 55 minutes at 30 fps or 14 at 120 fps, and keeps
/// one value under 2 MB. Longer recordings are takes, searched by their segments.
pub const MAX_FRAMES: usize = 100_000;
/// Most frames a take may have: 1,000,000 frames is 9.3 hours at 30 fps or 2.3 at 120 fps; its
/// joint array is 204 MB, a fifth of the 1 GB any Postgres value may have, and coding it needs
/// about as much again.
pub const MAX_TAKE_FRAMES: usize = 1_000_000;
/// Highest frame rate accepted: mocap systems record at up to a few hundred Hz.
pub const MAX_FPS: f32 = 10_000.0;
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
            // The method's default share; noise removal measured about neutral (bench/results/tuning.md).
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
pub fn frames_of_shape(dims: &[i32], kind: Recorded) -> Result<usize> {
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
    check_frame_count(frames, kind)?;
    Ok(frames)
}

/// What a recording is, which bounds its length: a clip (one `motion_features` value) or a take
/// (cut into segments).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Recorded {
    Clip,
    Take,
}

impl Recorded {
    fn name(self) -> &'static str {
        match self {
            Recorded::Clip => "clip",
            Recorded::Take => "take",
        }
    }

    pub fn max_frames(self) -> usize {
        match self {
            Recorded::Clip => MAX_FRAMES,
            Recorded::Take => MAX_TAKE_FRAMES,
        }
    }
}

/// Checks a recording's frame count: at least `MIN_FRAMES`, at most its kind's maximum.
pub fn check_frame_count(frames: usize, kind: Recorded) -> Result<()> {
    let max_frames = kind.max_frames();
    let what = kind.name();
    if frames < MIN_FRAMES {
        return Err(MotionError::invalid(format!(
            "a {what} needs at least {MIN_FRAMES} frames, this one has {frames}"
        )));
    }
    if frames > max_frames {
        let hint = match kind {
            Recorded::Clip => {
                "Store long recordings as takes and search them with motion_segments and motion_search."
            }
            Recorded::Take => "Cut the recording into takes that overlap by the longest window.",
        };
        return Err(MotionError::new(
            ErrorKind::TooLarge,
            format!("a {what} may have at most {max_frames} frames, this one has {frames}"),
        )
        .with_hint(hint));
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
    /// Trajectory, `TRAJECTORY_SAMPLES x 51`, in steps of `QUANTUM` body scales.
    pub trajectory: Vec<i8>,
}

impl MotionFeatures {
    /// Features of a clip given as flat world positions, `frames x 17 x 3`, Y up.
    pub fn compute(values: &[f32], fps: f32, params: FeatureParams) -> Result<Self> {
        let recording = Recording::new(values, fps, params, Recorded::Clip)?;
        Ok(recording.span(0, recording.frames()))
    }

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
        }
    }

    /// The stored bytes (without the varlena header), in `format`'s layout.
    pub fn encode(&self) -> Vec<u8> {
        self.encode_with(|slot, out| encode_runs(self.joint_codes(slot), out))
    }

    /// The stored bytes, each joint's runs written by `runs(slot, out)`.
    fn encode_with(&self, mut runs: impl FnMut(usize, &mut Vec<u8>)) -> Vec<u8> {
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
                    format!("runs of {}: {why}", super::skeleton::JOINT_NAMES[slot + 1]),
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

/// A recording whose frames have been coded once, so that the features of any span of it cost
/// little more than copying its codes: a clip (`MotionFeatures::compute`, one span, the whole) or
/// a long take (`segments`, many overlapping spans). A span's features are those of the span's
/// own frames, except that the body scale is the recording's and the speed of the span's first and
/// last two frames sees the frames beyond them.
pub struct Recording<'a> {
    values: Cow<'a, [f32]>,
    fps: f32,
    params: FeatureParams,
    scale: f64,
    axes: Vec<BodyFrame>,
    /// Joint-major: `codes[slot * frames + t]`.
    codes: Vec<u8>,
    /// Each joint's runs, for the runs of a span.
    runs: Vec<RunIndex>,
    /// For the body frame of a span.
    sums: FrameSums,
}

impl<'a> Recording<'a> {
    /// Checks and codes flat world positions, `frames x 17 x 3`, Y up.
    pub fn new(
        values: impl Into<Cow<'a, [f32]>>,
        fps: f32,
        params: FeatureParams,
        kind: Recorded,
    ) -> Result<Self> {
        let values = values.into();
        if !values.len().is_multiple_of(VALUES_PER_FRAME) {
            return Err(MotionError::invalid(format!(
                "joint array has {} values, not a multiple of {VALUES_PER_FRAME} (17 joints x 3)",
                values.len()
            )));
        }
        check_frame_count(values.len() / VALUES_PER_FRAME, kind)?;
        check_fps(fps)?;
        params.validate()?;
        check_finite(&values)?;
        let positions = Positions::new(&values);
        let scale = body_scale(&positions);
        if !(scale.is_finite() && scale > 0.0) {
            return Err(MotionError::invalid(
                "the legs have no length (hip, knee and ankle coincide): cannot scale the body",
            ));
        }
        // A value stores its body scale as `real`: one that would not fit would be written and
        // then refused by every reader.
        let stored_scale = scale as f32;
        if !(stored_scale.is_finite() && stored_scale > 0.0) {
            return Err(MotionError::new(
                ErrorKind::OutOfRange,
                format!("the body scale {scale} (mean leg length) is out of the range of real"),
            )
            .with_hint("Give the joint positions in a unit such as metres or centimetres."));
        }
        let scales = RuleScales {
            lambda_scale: params.lambda_scale as f64,
            speed_threshold_scale: params.speed_threshold_scale as f64,
        };
        let axes = body_frames(&positions, scale);
        let codes = space_codes(&positions, &axes, fps as f64, scale, scales);
        let n = axes.len();
        let runs = (0..CODED_JOINT_COUNT)
            .map(|slot| RunIndex::new(&codes[slot * n..(slot + 1) * n]))
            .collect();
        let sums = FrameSums::new(&axes);
        Ok(Recording {
            sums,
            values,
            fps,
            params,
            scale,
            axes,
            codes,
            runs,
        })
    }

    pub fn frames(&self) -> usize {
        self.axes.len()
    }

    pub fn fps(&self) -> f32 {
        self.fps
    }

    /// The features of frames `start..end` (`start < end <= frames()`, at least `MIN_FRAMES`).
    pub fn span(&self, start: usize, end: usize) -> MotionFeatures {
        let (mut value, _) = self.span_parts(start, end);
        let n = self.frames();
        value.codes.reserve_exact(CODED_JOINT_COUNT * (end - start));
        for slot in 0..CODED_JOINT_COUNT {
            value
                .codes
                .extend_from_slice(&self.codes[slot * n + start..slot * n + end]);
        }
        value
    }

    /// `span(start, end).encode()`, written from the span's runs without copying its codes.
    pub fn span_encoded(&self, start: usize, end: usize) -> Vec<u8> {
        let (value, runs) = self.span_parts(start, end);
        value.encode_with(|slot, out| write_runs(&runs[slot], out))
    }

    /// The span's value without its codes, and each joint's runs (noise flagged).
    fn span_parts(&self, start: usize, end: usize) -> (MotionFeatures, Vec<Vec<Run>>) {
        debug_assert!(start + MIN_FRAMES <= end && end <= self.frames());
        let len = end - start;
        let positions =
            Positions::new(&self.values[start * VALUES_PER_FRAME..end * VALUES_PER_FRAME]);
        let min_frames = noise_min_frames(len, self.fps as f64, self.params.noise_epsilon as f64);
        // What `derived` gives, from the span's runs rather than its codes.
        let picks = sample_frames(len, CODE_SAMPLES);
        let mut speed = [0.0; CODED_JOINT_COUNT];
        let mut noise = [0.0; CODED_JOINT_COUNT];
        let mut code_samples = Vec::with_capacity(CODED_JOINT_COUNT * CODE_SAMPLES);
        let mut runs = Vec::with_capacity(CODED_JOINT_COUNT);
        for slot in 0..CODED_JOINT_COUNT {
            let all = self.runs[slot].span(start, end, min_frames);
            (speed[slot], noise[slot]) =
                joint_properties(&all, len, self.fps, &picks, &mut code_samples);
            runs.push(all);
        }
        let value = MotionFeatures {
            frames: len as u32,
            fps: self.fps,
            body_scale: self.scale as f32,
            params: self.params,
            noise_min_frames: min_frames,
            speed,
            noise,
            codes: Vec::new(),
            code_samples,
            trajectory: compact_trajectory(
                &positions,
                &self.sums.clip_frame(&self.axes, start, end),
                self.scale,
                TRAJECTORY_SAMPLES,
            ),
        };
        (value, runs)
    }
}

/// Speed and noise fraction of one joint from its runs (noise flagged) over `frames` frames; its
/// codes at frames `picks` (`sample_frames`) go to `samples`.
fn joint_properties(
    all: &[Run],
    frames: usize,
    fps: f32,
    picks: &[usize],
    samples: &mut Vec<u8>,
) -> (f32, f32) {
    let cleaned = cleaned_runs(all);
    samples.extend(sample_runs(&cleaned, picks));
    (
        transformation_speed(&cleaned, frames, fps as f64) as f32,
        noise_fraction_of_runs(all, frames) as f32,
    )
}

//! A recording coded once, and the features of its spans: a clip (one span, the whole:
//! `MotionFeatures::compute`) or a long take (`segments`, many overlapping spans).

use std::borrow::Cow;

use super::features::MotionFeatures;
use super::format::{write_runs, CODE_SAMPLES, TRAJECTORY_SAMPLES};
use super::params::FeatureParams;
use super::trajectory::{compact_trajectory, FrameSums};
use crate::error::{ErrorKind, MotionError, Result};
use crate::limits::{check_fps, check_frame_count, Recorded, MIN_FRAMES};
use crate::method::coding::body_frame::{body_frames, body_scale, BodyFrame, Positions};
use crate::method::coding::relations::{space_codes, RuleScales};
use crate::method::coding::runs::{
    joint_properties, noise_min_frames, sample_frames, Run, RunIndex,
};
use crate::method::coding::skeleton::{CODED_JOINT_COUNT, VALUES_PER_FRAME};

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
                crate::method::coding::skeleton::JOINT_NAMES[joint],
                frame + 1,
                values[i]
            ),
        )
        .with_hint(crate::method::tracked::not_finite_hint()));
    }
    Ok(())
}

impl MotionFeatures {
    /// Features of a clip given as flat world positions, `frames x 17 x 3`, Y up; or of a query
    /// from three tracked points, where only the head and wrists hold positions and every other
    /// joint is NaN (`method::tracked`).
    pub fn compute(values: &[f32], fps: f32, params: FeatureParams) -> Result<Self> {
        if crate::method::tracked::is_tracked(values) {
            return crate::method::tracked::features(values, fps, params);
        }
        let recording = Recording::new(values, fps, params, Recorded::Clip)?;
        Ok(recording.span(0, recording.frames()))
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
        let mut value = self.span_parts(start, end, &mut SpanRuns::default());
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
        self.span_encoded_with(start, end, &mut SpanRuns::default())
    }

    /// `span_encoded`, gathering the span's runs in `runs` (kept from one span to the next, so
    /// that cutting a take allocates no runs per window). Cutting a take spends most of its time
    /// here, on rows of numbers that wider vector units handle more of at once, so on a
    /// processor with AVX-512 or AVX2 the same code runs compiled for it (`VectorUnit`). The
    /// bytes are the same on every processor: a wider unit changes how many numbers one
    /// instruction adds or multiplies, never what an addition or a multiplication gives (Rust
    /// never fuses a multiplication and an addition it was not asked to fuse).
    pub fn span_encoded_with(&self, start: usize, end: usize, runs: &mut SpanRuns) -> Vec<u8> {
        self.span_encoded_on(VectorUnit::detected(), start, end, runs)
    }

    /// `span_encoded_with` compiled for `unit`, or for the baseline where this processor lacks
    /// `unit`.
    pub(crate) fn span_encoded_on(
        &self,
        unit: VectorUnit,
        start: usize,
        end: usize,
        runs: &mut SpanRuns,
    ) -> Vec<u8> {
        match unit {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the processor has the unit, checked first.
            VectorUnit::Avx512 if unit.available() => unsafe {
                self.span_encoded_avx512(start, end, runs)
            },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            VectorUnit::Avx2 if unit.available() => unsafe {
                self.span_encoded_avx2(start, end, runs)
            },
            _ => self.span_encoded_baseline(start, end, runs),
        }
    }

    /// `span_encoded_baseline` compiled for AVX-512.
    ///
    /// # Safety
    /// The processor must have `VectorUnit::Avx512` (`VectorUnit::available`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq")]
    unsafe fn span_encoded_avx512(&self, start: usize, end: usize, runs: &mut SpanRuns) -> Vec<u8> {
        self.span_encoded_baseline(start, end, runs)
    }

    /// `span_encoded_baseline` compiled for AVX2.
    ///
    /// # Safety
    /// The processor must have `VectorUnit::Avx2` (`VectorUnit::available`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn span_encoded_avx2(&self, start: usize, end: usize, runs: &mut SpanRuns) -> Vec<u8> {
        self.span_encoded_baseline(start, end, runs)
    }

    /// `span_encoded_with` for the build's target processor. Inlined, with the trajectory it
    /// computes, into each of the functions above, where it is compiled for their vector unit.
    #[inline(always)]
    fn span_encoded_baseline(&self, start: usize, end: usize, runs: &mut SpanRuns) -> Vec<u8> {
        let value = self.span_parts(start, end, runs);
        value.encode_with(|slot, out| write_runs(runs.joint(slot), out))
    }

    /// The span's value without its codes; each joint's runs (noise flagged) go to `runs`.
    #[inline(always)]
    fn span_parts(&self, start: usize, end: usize, runs: &mut SpanRuns) -> MotionFeatures {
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
        runs.runs.clear();
        for slot in 0..CODED_JOINT_COUNT {
            let from = runs.runs.len();
            self.runs[slot].span_into(
                start,
                end,
                min_frames,
                &mut runs.first[slot],
                &mut runs.runs,
            );
            runs.ends[slot] = runs.runs.len();
            (speed[slot], noise[slot]) =
                joint_properties(&runs.runs[from..], len, self.fps, &picks, &mut code_samples);
        }
        MotionFeatures {
            frames: len as u32,
            fps: self.fps,
            body_scale: self.scale as f32,
            params: self.params,
            noise_min_frames: min_frames,
            part: None,
            speed,
            noise,
            codes: Vec::new(),
            code_samples,
            trajectory: compact_trajectory(
                &positions,
                &self.sums.clip_frame(&self.axes, start, end),
                self.scale,
                self.fps,
                TRAJECTORY_SAMPLES,
            ),
        }
    }
}

/// The vector units a window's features are computed with, widest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum VectorUnit {
    /// AVX-512 (its foundation, byte and word, vector length and doubleword and quadword
    /// instructions): x86-64 processors since about 2017 (Intel) and 2022 (AMD).
    #[cfg(target_arch = "x86_64")]
    Avx512,
    /// AVX2: x86-64 processors since about 2013.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// What the build's target guarantees (SSE2 on x86-64).
    Baseline,
}

impl VectorUnit {
    /// Every unit, widest first.
    pub(crate) const ALL: &[VectorUnit] = &[
        #[cfg(target_arch = "x86_64")]
        VectorUnit::Avx512,
        #[cfg(target_arch = "x86_64")]
        VectorUnit::Avx2,
        VectorUnit::Baseline,
    ];

    /// Whether this processor (and its operating system) has the unit.
    pub(crate) fn available(self) -> bool {
        match self {
            #[cfg(target_arch = "x86_64")]
            VectorUnit::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("avx512dq")
            }
            #[cfg(target_arch = "x86_64")]
            VectorUnit::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            VectorUnit::Baseline => true,
        }
    }

    /// The widest unit this processor has (the detection is cached by the standard library).
    pub(crate) fn detected() -> VectorUnit {
        *Self::ALL
            .iter()
            .find(|u| u.available())
            .unwrap_or(&VectorUnit::Baseline)
    }
}

/// Every joint's runs over a span, one after another.
pub struct SpanRuns {
    runs: Vec<Run>,
    /// Where each joint's runs end in `runs`.
    ends: [usize; CODED_JOINT_COUNT],
    /// Each joint's first run of the last span (`RunIndex::span_into`).
    first: [usize; CODED_JOINT_COUNT],
}

impl Default for SpanRuns {
    fn default() -> Self {
        SpanRuns {
            runs: Vec::new(),
            ends: [0; CODED_JOINT_COUNT],
            first: [usize::MAX; CODED_JOINT_COUNT],
        }
    }
}

impl SpanRuns {
    fn joint(&self, slot: usize) -> &[Run] {
        let from = if slot == 0 { 0 } else { self.ends[slot - 1] };
        &self.runs[from..self.ends[slot]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::segments::{windows, WindowParams};
    use crate::method::test_poses::{turned, walk_clip};

    /// Every window of a take has the same bytes whichever vector unit computed them: a
    /// processor's unit must never change what the segments table stores or what a search finds.
    #[test]
    fn every_vector_unit_gives_a_window_the_same_bytes() {
        // Walks of different gaits, one turned, so that windows have facings of every kind.
        let mut take = walk_clip(400, 30.0, 1);
        take.extend(turned(&walk_clip(300, 30.0, 2), 2.1));
        take.extend(walk_clip(350, 30.0, 3));
        let recording = Recording::new(take, 30.0, FeatureParams::default(), Recorded::Take)
            .expect("a walk codes");
        let spans = windows(recording.frames(), 30.0, &WindowParams::default());
        let baseline: Vec<Vec<u8>> = {
            let mut runs = SpanRuns::default();
            spans
                .iter()
                .map(|w| recording.span_encoded_baseline(w.start, w.end, &mut runs))
                .collect()
        };
        assert!(baseline.len() > 300, "{} windows", baseline.len());
        assert_eq!(
            baseline[0],
            recording.span(spans[0].start, spans[0].end).encode()
        );
        for &unit in VectorUnit::ALL.iter().filter(|u| u.available()) {
            let mut runs = SpanRuns::default();
            for (w, expected) in spans.iter().zip(&baseline) {
                let bytes = recording.span_encoded_on(unit, w.start, w.end, &mut runs);
                assert!(bytes == *expected, "{unit:?} differs on frames {w:?}");
            }
        }
    }
}

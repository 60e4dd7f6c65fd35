//! A borrowed view of the part of a stored `motion_features` value that the distances read:
//! speeds, code samples and the trajectory. Parsing it copies nothing for format 2 and never
//! touches the run-coded frame codes at the end of the value.

use std::borrow::Cow;

use super::features::{
    MotionFeatures, CODE_SAMPLES, FORMAT_VERSION, HEADER_BYTES, SAMPLES_OFFSET, TRAJECTORY_SAMPLES,
};
use super::skeleton::CODED_JOINT_COUNT;
use super::trajectory::{QUANTUM, SAMPLE_WIDTH};
use crate::error::{ErrorKind, MotionError, Result};

#[derive(Clone, Debug)]
pub struct FeaturesView<'a> {
    pub frames: u32,
    pub fps: f32,
    pub speed: [f32; CODED_JOINT_COUNT],
    code_samples: Cow<'a, [u8]>,
    trajectory: Cow<'a, [i8]>,
    pub trajectory_quantum: f32,
}

impl<'a> FeaturesView<'a> {
    /// The view of stored bytes (`Corrupted` where they do not parse).
    pub fn parse(bytes: &'a [u8]) -> Result<Self> {
        let version = bytes.get(..2).map(|b| u16::from_le_bytes([b[0], b[1]]));
        if version != Some(FORMAT_VERSION) {
            // Format 1 (or damage): decode fully, which derives or refuses.
            let owned = MotionFeatures::decode(bytes, ErrorKind::Corrupted)?;
            return Ok(FeaturesView::owned(owned));
        }
        let bad = || {
            MotionError::new(
                ErrorKind::Corrupted,
                "invalid motion_features value: truncated",
            )
        };
        if bytes.len() < SAMPLES_OFFSET {
            return Err(bad());
        }
        let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]);
        let f32_at = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        let code_samples = u16_at(32) as usize;
        let trajectory_samples = u16_at(34) as usize;
        if code_samples != CODE_SAMPLES
            || trajectory_samples != TRAJECTORY_SAMPLES
            || f32_at(36).to_bits() != QUANTUM.to_bits()
        {
            return Err(MotionError::new(
                ErrorKind::Corrupted,
                "invalid motion_features value: sample counts or quantum are not this build's",
            ));
        }
        let samples_end = SAMPLES_OFFSET + CODED_JOINT_COUNT * code_samples;
        let trajectory_end = samples_end + trajectory_samples * SAMPLE_WIDTH;
        if bytes.len() < trajectory_end {
            return Err(bad());
        }
        let mut speed = [0.0f32; CODED_JOINT_COUNT];
        for (slot, s) in speed.iter_mut().enumerate() {
            *s = f32_at(HEADER_BYTES + 4 * slot);
        }
        let raw = &bytes[samples_end..trajectory_end];
        // SAFETY: i8 and u8 have the same size and alignment; every bit pattern is valid.
        let trajectory =
            unsafe { std::slice::from_raw_parts(raw.as_ptr() as *const i8, raw.len()) };
        Ok(FeaturesView {
            frames: u32::from_le_bytes(bytes[4..8].try_into().unwrap()),
            fps: f32_at(8),
            speed,
            code_samples: Cow::Borrowed(&bytes[SAMPLES_OFFSET..samples_end]),
            trajectory: Cow::Borrowed(trajectory),
            trajectory_quantum: f32_at(36),
        })
    }

    /// The view of a value in memory.
    pub fn owned(value: MotionFeatures) -> FeaturesView<'static> {
        FeaturesView {
            frames: value.frames,
            fps: value.fps,
            speed: value.speed,
            code_samples: Cow::Owned(value.code_samples),
            trajectory: Cow::Owned(value.trajectory),
            trajectory_quantum: value.trajectory_quantum,
        }
    }

    /// The code samples of one coded joint.
    #[inline]
    pub fn codes(&self, slot: usize) -> &[u8] {
        &self.code_samples[slot * CODE_SAMPLES..(slot + 1) * CODE_SAMPLES]
    }

    /// The trajectory, `samples x 51` (empty for a format-1 value).
    #[inline]
    pub fn trajectory(&self) -> &[i8] {
        &self.trajectory
    }

    pub fn has_trajectory(&self) -> bool {
        !self.trajectory.is_empty()
    }
}

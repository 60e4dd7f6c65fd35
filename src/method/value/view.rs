//! A borrowed view of the part of a stored `motion_features` value that the distances read:
//! speeds, code samples and the trajectory. Parsing it copies nothing and never touches the
//! run-coded frame codes at the end of the value.

use std::borrow::Cow;

use crate::error::{ErrorKind, Result};
use crate::method::coding::skeleton::CODED_JOINT_COUNT;
use crate::method::value::features::MotionFeatures;
use crate::method::value::format::{
    joint_values, Header, CODE_SAMPLES, CODE_SAMPLES_AT, RUNS_AT, SPEED_AT, TRAJECTORY_AT,
};

#[derive(Clone, Debug)]
pub struct FeaturesView<'a> {
    pub frames: u32,
    pub fps: f32,
    pub speed: [f32; CODED_JOINT_COUNT],
    /// The joints the value compares as a query; `None` for the whole body.
    pub part: Option<crate::method::parts::Part>,
    code_samples: Cow<'a, [u8]>,
    trajectory: Cow<'a, [i8]>,
}

impl<'a> FeaturesView<'a> {
    /// Parses a stored value's fixed-size part (the header `format` checks, speeds, code samples,
    /// trajectory) without copying it or reading the runs.
    pub fn parse(bytes: &'a [u8]) -> Result<FeaturesView<'a>> {
        let header = Header::parse(bytes, ErrorKind::Corrupted)?;
        let raw = &bytes[TRAJECTORY_AT..RUNS_AT];
        // SAFETY: i8 and u8 have the same size and alignment, and every bit pattern is valid.
        let trajectory =
            unsafe { std::slice::from_raw_parts(raw.as_ptr() as *const i8, raw.len()) };
        Ok(FeaturesView {
            frames: header.frames,
            fps: header.fps,
            speed: joint_values(bytes, SPEED_AT),
            part: header.part,
            code_samples: Cow::Borrowed(&bytes[CODE_SAMPLES_AT..TRAJECTORY_AT]),
            trajectory: Cow::Borrowed(trajectory),
        })
    }

    /// The view of a value in memory.
    pub fn owned(value: MotionFeatures) -> FeaturesView<'static> {
        FeaturesView {
            frames: value.frames,
            fps: value.fps,
            speed: value.speed,
            part: value.part,
            code_samples: Cow::Owned(value.code_samples),
            trajectory: Cow::Owned(value.trajectory),
        }
    }

    /// The code samples of one coded joint.
    #[inline]
    pub fn codes(&self, slot: usize) -> &[u8] {
        &self.code_samples[slot * CODE_SAMPLES..(slot + 1) * CODE_SAMPLES]
    }

    /// The trajectory, `TRAJECTORY_SAMPLES x 51`, in steps of `QUANTUM` body scales.
    #[inline]
    pub fn trajectory(&self) -> &[i8] {
        &self.trajectory
    }
}

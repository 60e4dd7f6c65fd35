//! Every limit pg_motion holds its input to, in one place: the sizes a value, a take, a file or a
//! training may reach, why each is what it is, and the checks that apply them. `motion_limits()`
//! lists them from `LIMITS`; docs/reference.md ("Limits") documents them (a test compares the two).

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
/// Most segments one take may give: at the defaults a 9-hour take gives 440,000.
pub const MAX_SEGMENTS: usize = 5_000_000;
/// Most durations a window ladder may have: a step of 1.1 from 0.1 s to 10 minutes needs 92.
pub const MAX_DURATIONS: usize = 100;
/// Most hits one `motion_search` may ask for.
pub const MAX_SEARCH_HITS: usize = 10_000;
/// The most joints (BVH), bones (ASF) or nodes (FBX, glTF: the rig's and every other object's) a
/// file may have: production rigs with fingers and faces run to a few hundred, and forward
/// kinematics visits up to this many a frame.
pub const MAX_RIG_JOINTS: usize = 1_000;
/// The largest ASF skeleton read, in bytes: real ones take a few kilobytes, and the parser keeps
/// its tokens in memory.
pub const MAX_SKELETON_BYTES: usize = 8 << 20;
/// The largest BVH, AMC, FBX or glTF file the importers read: 512 MiB holds 100,000 frames (the
/// most a clip may have) of a rig of some 80 joints with six channels each, written with 11
/// characters a number; the bulk loader stops inflating a compressed file at this size.
pub const MAX_FILE_BYTES: usize = 512 << 20;
/// Most training pairs a retrain may draw: about 20 s a million on one core, cancellable.
pub const MAX_PAIRS: i64 = 1_000_000;

/// Every limit as `motion_limits()` lists it: name, value, what it bounds.
pub const LIMITS: [(&str, i64, &str); 10] = [
    (
        "clip_frames",
        MAX_FRAMES as i64,
        "frames of a clip or motion_features value",
    ),
    (
        "take_frames",
        MAX_TAKE_FRAMES as i64,
        "frames of a take (motion_segments, motion_resample, motion_variation)",
    ),
    (
        "take_segments",
        MAX_SEGMENTS as i64,
        "segments one take may give",
    ),
    (
        "ladder_durations",
        MAX_DURATIONS as i64,
        "durations of a window ladder",
    ),
    (
        "fps",
        MAX_FPS as i64,
        "frame rate, frames per second (above 0)",
    ),
    (
        "rig_joints",
        MAX_RIG_JOINTS as i64,
        "joints of a BVH rig, bones of an ASF skeleton, nodes of an FBX or glTF file",
    ),
    (
        "skeleton_bytes",
        MAX_SKELETON_BYTES as i64,
        "bytes of an ASF skeleton",
    ),
    (
        "file_bytes",
        MAX_FILE_BYTES as i64,
        "bytes of a BVH, AMC, FBX or glTF file",
    ),
    (
        "training_pairs",
        MAX_PAIRS,
        "training pairs of a retrain (at least 20)",
    ),
    (
        "search_hits",
        MAX_SEARCH_HITS as i64,
        "hits one motion_search may ask for (k)",
    ),
];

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

/// Refuses a file over `MAX_FILE_BYTES` before any of it is read (`what`: "BVH", "FBX", ...).
pub fn check_file_size(what: &str, text: &(impl AsRef<[u8]> + ?Sized)) -> Result<()> {
    let text = text.as_ref();
    if text.len() > MAX_FILE_BYTES {
        return Err(MotionError::new(
            ErrorKind::TooLarge,
            format!(
                "a {what} file may have at most {MAX_FILE_BYTES} bytes, this one has {}",
                text.len()
            ),
        )
        .with_hint("Cut the recording into files of at most 100,000 frames."));
    }
    Ok(())
}

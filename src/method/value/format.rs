//! The stored form of a `motion_features` value: little-endian, behind Postgres' varlena header.
//! This module is its one owner: the owned decoder (`features`) and the zero-copy view the
//! distances read (`view`) both parse the header here, and only here are offsets known.
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u16 | format version (2) |
//! | 2 | u16 | coded joints (16) |
//! | 4 | u32 | frames |
//! | 8 | f32 | fps |
//! | 12 | f32 | body scale, in the input's units |
//! | 16 | f32 | lambda scale used |
//! | 20 | f32 | speed threshold scale used |
//! | 24 | f32 | noise epsilon used |
//! | 28 | u32 | noise bound in frames (runs shorter than this are noise) |
//! | 32 | u16 | code samples per joint (16) |
//! | 34 | u16 | trajectory samples (16) |
//! | 36 | f32 | trajectory quantum, body scales per step (1/40) |
//! | 40 | u32 | part: the joints a query compares, a bit per canonical joint (0: the whole body) |
//! | 44 | f32 x 16 | space transformation speed per joint (transitions per second) |
//! | 108 | f32 x 16 | noise fraction per joint |
//! | 172 | u8 x 16 x 16 | cleaned codes resampled to 16 samples over normalised time, joint-major |
//! | 428 | i8 x 16 x 51 | trajectory, sample-major (16 joints and the root x left, up, front) |
//! | 1244 | runs | space codes of every frame, run-length coded joint by joint ([`encode_runs`]) |
//!
//! What the distances read (header, speed, code samples, trajectory) comes first and has a fixed
//! size, so a scan never touches the runs. A value of the whole body stores 0 as its part, as every
//! value did before parts (docs/method.md, "Parts"), so values stored then read unchanged. The
//! sample counts and the quantum are written into every value so that a value of another build is
//! refused rather than misread.

use super::params::FeatureParams;
use crate::error::{ErrorKind, MotionError, Result};
use crate::limits::MAX_FRAMES;
use crate::method::coding::skeleton::CODED_JOINT_COUNT;
use crate::method::parts::Part;
use crate::method::value::trajectory::{QUANTUM, SAMPLE_WIDTH};

pub const FORMAT_VERSION: u16 = 2;
/// Samples of each joint's cleaned code sequence the per-joint distance compares: the count every
/// benchmark in `bench/results` ran with.
pub const CODE_SAMPLES: usize = 16;
/// Samples of the re-ranking trajectory (docs/method.md, "Re-ranking").
pub const TRAJECTORY_SAMPLES: usize = 16;

pub const HEADER_BYTES: usize = 44;
/// Where the part is (`Header::part`).
pub const PART_AT: usize = 40;
pub const SPEED_AT: usize = HEADER_BYTES;
pub const NOISE_AT: usize = SPEED_AT + 4 * CODED_JOINT_COUNT;
pub const CODE_SAMPLES_AT: usize = NOISE_AT + 4 * CODED_JOINT_COUNT;
pub const TRAJECTORY_AT: usize = CODE_SAMPLES_AT + CODED_JOINT_COUNT * CODE_SAMPLES;
pub const RUNS_AT: usize = TRAJECTORY_AT + TRAJECTORY_SAMPLES * SAMPLE_WIDTH;

/// The header's fields that vary from value to value; the others are this build's constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Header {
    pub frames: u32,
    pub fps: f32,
    pub body_scale: f32,
    pub params: FeatureParams,
    pub noise_min_frames: u32,
    /// The joints a query compares; `None` for the whole body.
    pub part: Option<Part>,
}

fn u16_at(bytes: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([bytes[at], bytes[at + 1]])
}

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(bytes[at..at + 4].try_into().expect("four bytes"))
}

pub fn f32_at(bytes: &[u8], at: usize) -> f32 {
    f32::from_le_bytes(bytes[at..at + 4].try_into().expect("four bytes"))
}

/// The error for a value that is not in this format, of the kind the caller reports.
pub fn invalid(kind: ErrorKind, why: impl std::fmt::Display) -> MotionError {
    MotionError::new(kind, format!("invalid motion_features value: {why}"))
}

impl Header {
    /// Reads the header and checks everything about the layout that does not need the runs: the
    /// version, the counts and quantum of this build, the part, the frame limit, and
    /// that the fixed-size part is all there.
    pub fn parse(bytes: &[u8], kind: ErrorKind) -> Result<Header> {
        if bytes.len() < 2 {
            return Err(invalid(
                kind,
                format!("{} bytes hold no header", bytes.len()),
            ));
        }
        let version = u16_at(bytes, 0);
        if version != FORMAT_VERSION {
            return Err(invalid(
                kind,
                format!("format version {version} is not known to this build (it reads {FORMAT_VERSION})"),
            )
            .with_hint("The value was written by another version of pg_motion."));
        }
        if bytes.len() < RUNS_AT {
            return Err(invalid(
                kind,
                format!(
                    "{} bytes is shorter than the fixed part of a value ({RUNS_AT})",
                    bytes.len()
                ),
            ));
        }
        if u16_at(bytes, 2) as usize != CODED_JOINT_COUNT {
            return Err(invalid(
                kind,
                format!(
                    "{} coded joints, expected {CODED_JOINT_COUNT}",
                    u16_at(bytes, 2)
                ),
            ));
        }
        if u16_at(bytes, 32) as usize != CODE_SAMPLES
            || u16_at(bytes, 34) as usize != TRAJECTORY_SAMPLES
            || f32_at(bytes, 36).to_bits() != QUANTUM.to_bits()
        {
            return Err(invalid(
                kind,
                format!(
                    "{} code samples, {} trajectory samples and quantum {}; this build uses {CODE_SAMPLES}, {TRAJECTORY_SAMPLES} and {QUANTUM}",
                    u16_at(bytes, 32),
                    u16_at(bytes, 34),
                    f32_at(bytes, 36)
                ),
            ));
        }
        let part_bits = u32_at(bytes, PART_AT);
        let part = Part::from_bits(part_bits);
        if part_bits != 0 && part.is_none() {
            return Err(invalid(
                kind,
                format!("part {part_bits:#x} names joints beyond the skeleton's"),
            ));
        }
        let frames = u32_at(bytes, 4);
        if frames as usize > MAX_FRAMES {
            return Err(invalid(
                kind,
                format!("{frames} frames is over the limit of {MAX_FRAMES}"),
            ));
        }
        Ok(Header {
            frames,
            fps: f32_at(bytes, 8),
            body_scale: f32_at(bytes, 12),
            params: FeatureParams {
                lambda_scale: f32_at(bytes, 16),
                speed_threshold_scale: f32_at(bytes, 20),
                noise_epsilon: f32_at(bytes, 24),
            },
            noise_min_frames: u32_at(bytes, 28),
            part,
        })
    }

    /// Writes the header (`HEADER_BYTES` bytes).
    pub fn write(&self, out: &mut Vec<u8>) {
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
        out.extend_from_slice(&(TRAJECTORY_SAMPLES as u16).to_le_bytes());
        out.extend_from_slice(&QUANTUM.to_le_bytes());
        out.extend_from_slice(&self.part.map_or(0, Part::bits).to_le_bytes());
    }
}

/// A stored value restricted to `part` (`None`: the whole body again): the same bytes but its
/// part field, after checking the header as `Header::parse` does.
pub fn with_part(bytes: &[u8], part: Option<Part>) -> Result<Vec<u8>> {
    let header = Header::parse(bytes, ErrorKind::Corrupted)?;
    if header.part.is_some_and(Part::is_tracked) {
        return Err(MotionError::invalid(
            "a query from three tracked points compares its head and wrists as they are: it cannot be restricted to a part",
        )
        .with_hint("Compare it with whole-body values as it is: ORDER BY features <~> q."));
    }
    let mut out = bytes.to_vec();
    out[PART_AT..PART_AT + 4].copy_from_slice(&part.map_or(0, Part::bits).to_le_bytes());
    Ok(out)
}

/// The 16 per-joint f32 values stored at `at` (speeds or noise fractions).
pub fn joint_values(bytes: &[u8], at: usize) -> [f32; CODED_JOINT_COUNT] {
    let mut out = [0.0f32; CODED_JOINT_COUNT];
    for (slot, v) in out.iter_mut().enumerate() {
        *v = f32_at(bytes, at + 4 * slot);
    }
    out
}

/// Appends one joint's codes as runs: a byte `space | (length - 1) << 5` for runs of up to 7
/// frames; longer runs set the length bits to 7 and follow with `length - 8` in base-128 digits,
/// lowest first, the high bit marking that another digit follows.
pub fn encode_runs(codes: &[u8], out: &mut Vec<u8>) {
    write_runs(&crate::method::coding::runs::runs(codes, 0), out);
}

/// Writes runs as `encode_runs` does (their noise flags play no part).
pub fn write_runs(runs: &[crate::method::coding::runs::Run], out: &mut Vec<u8>) {
    for run in runs {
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
pub fn decode_runs(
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

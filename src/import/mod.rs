//! Importers: mocap files to world positions of the 17 canonical joints. Plain Rust, no Postgres.
//!
//! - `bvh`: BVH hierarchies and motion, forward kinematics with any channel order.
//! - `asf_amc`: ASF skeletons and AMC motion (Acclaim, as HDM05 and CMU write them).
//! - `joint_map`: which joint or bone of a rig stands for each canonical joint.
//! - `resample`: changing a clip's frame rate.

pub mod asf_amc;
pub mod bvh;
pub mod joint_map;
pub mod resample;
pub mod rotation;

use crate::error::short;

#[cfg(test)]
mod tests;

/// A clip of world positions of the canonical joints.
#[derive(Clone, Debug, PartialEq)]
pub struct Clip {
    pub fps: f32,
    /// `frames x 17 x 3`, flat, Y up.
    pub positions: Vec<f32>,
}

impl Clip {
    pub fn frames(&self) -> usize {
        self.positions.len() / crate::method::skeleton::VALUES_PER_FRAME
    }
}

/// A finite number from a token of a mocap file, or the error `err` builds for its line.
pub(crate) fn finite_number(
    tok: &str,
    line: usize,
    what: &str,
    err: impl Fn(usize, String) -> crate::error::MotionError,
) -> crate::error::Result<f64> {
    let v: f64 = match plain_decimal(tok.as_bytes()) {
        Some(v) => v,
        None => tok
            .parse()
            .map_err(|_| err(line, format!("{what} \"{}\" is not a number", short(tok))))?,
    };
    if !v.is_finite() {
        return Err(err(
            line,
            format!("{what} is {}: values must be finite", short(tok)),
        ));
    }
    Ok(v)
}

/// The value of a plain decimal `[+-]digits[.digits]` of at most 15 significant digits, the form
/// nearly every value of a mocap file takes, or `None` for anything else (which `str::parse`
/// then reads). Both the digits and the power of ten are exact doubles, so one correctly rounded
/// division gives exactly what `str::parse` gives (Clinger's fast path); it skips the general
/// parser's work, which took a fifth of a BVH import (perf, bench/results/ingest.md).
#[inline]
fn plain_decimal(tok: &[u8]) -> Option<f64> {
    const POW10: [f64; 16] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
    ];
    let (negative, digits) = match tok.first()? {
        b'-' => (true, &tok[1..]),
        b'+' => (false, &tok[1..]),
        _ => (false, tok),
    };
    let (mut mantissa, mut count, mut fraction, mut seen_point, mut any) =
        (0u64, 0usize, 0usize, false, false);
    for &b in digits {
        match b {
            b'0'..=b'9' => {
                any = true;
                if mantissa > 0 || b != b'0' {
                    count += 1;
                }
                mantissa = mantissa * 10 + (b - b'0') as u64;
                if seen_point {
                    fraction += 1;
                }
                if count > 15 || fraction > 15 {
                    return None;
                }
            }
            b'.' if !seen_point => seen_point = true,
            _ => return None,
        }
    }
    if !any {
        return None;
    }
    let v = mantissa as f64 / POW10[fraction];
    Some(if negative { -v } else { v })
}

/// Where in a file a parse error is, for messages: `line N`.
pub(crate) fn at_line(line: usize) -> String {
    format!("line {line}")
}

/// The most joints (BVH) or bones (ASF) a rig may have: production rigs with fingers and faces
/// run to a few hundred, and forward kinematics visits up to this many a frame.
pub const MAX_RIG_JOINTS: usize = 1_000;
/// The joints forward kinematics must visit to place the `chosen` ones: they and their ancestors
/// (`parent_of` gives a joint's parent), so that a rig's other branches cost nothing a frame.
pub(crate) fn with_ancestors(
    count: usize,
    chosen: &[usize],
    parent_of: impl Fn(usize) -> Option<usize>,
) -> Vec<bool> {
    let mut needed = vec![false; count];
    for &c in chosen {
        let mut at = Some(c);
        while let Some(j) = at {
            if needed[j] {
                break;
            }
            needed[j] = true;
            at = parent_of(j);
        }
    }
    needed
}

/// At most a dozen names, then how many more there are: rig joint lists in hints stay short.
pub(crate) fn some_names(names: &[String]) -> String {
    const SHOWN: usize = 12;
    let mut out: Vec<String> = names
        .iter()
        .take(SHOWN)
        .map(|n| short(n).into_owned())
        .collect();
    if names.len() > SHOWN {
        out.push(format!("and {} more", names.len() - SHOWN));
    }
    out.join(", ")
}

#[cfg(test)]
mod number_tests {
    use super::plain_decimal;

    #[test]
    fn the_fast_path_reads_exactly_what_the_general_parser_reads() {
        let mut state = 0x9e3779b97f4a7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut taken = 0;
        for _ in 0..200_000 {
            let r = next();
            let int = r % 10u64.pow((r >> 40) as u32 % 9);
            let frac_digits = (r >> 48) as usize % 12;
            let frac = next() % 10u64.pow(frac_digits as u32);
            let sign = ["", "-", "+"][(r >> 60) as usize % 3];
            let text = match (r >> 56) % 4 {
                0 => format!("{sign}{int}"),
                1 => format!("{sign}{int}.{frac:0frac_digits$}"),
                2 => format!("{sign}.{frac:0frac_digits$}"),
                _ => format!("{sign}{int}."),
            };
            let general: Result<f64, _> = text.parse();
            match plain_decimal(text.as_bytes()) {
                Some(v) => {
                    taken += 1;
                    assert_eq!(v.to_bits(), general.unwrap().to_bits(), "{text}");
                }
                None => assert!(general.is_err() || text.len() > 16, "{text}"),
            }
        }
        assert!(taken > 150_000, "{taken}");
        for odd in [
            "", "-", ".", "+.", "1e5", "1.2.3", "--1", "0x10", "inf", "NaN", "1 ", "١",
        ] {
            assert_eq!(plain_decimal(odd.as_bytes()), None, "{odd}");
        }
        assert_eq!(
            plain_decimal(b"-0").map(f64::to_bits),
            Some((-0.0f64).to_bits())
        );
        assert_eq!(plain_decimal(b"0.1"), Some(0.1));
        assert_eq!(plain_decimal(b"1234567890.12345"), Some(1234567890.12345));
        assert_eq!(plain_decimal(b"12345678901234567"), None);
    }
}

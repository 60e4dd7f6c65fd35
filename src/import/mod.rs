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
    let v: f64 = tok
        .parse()
        .map_err(|_| err(line, format!("{what} \"{}\" is not a number", short(tok))))?;
    if !v.is_finite() {
        return Err(err(
            line,
            format!("{what} is {}: values must be finite", short(tok)),
        ));
    }
    Ok(v)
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

//! Importers: mocap files to world positions of the 17 canonical joints. Plain Rust, no Postgres.
//!
//! - `bvh`: BVH hierarchies and motion, forward kinematics with any channel order.
//! - `asf`, `amc`: ASF skeletons and AMC motion (Acclaim, as HDM05 and CMU write them).
//! - `fbx`: FBX (binary and ASCII, through ufbx), its takes evaluated at the file's frame rate.
//! - `fbx_arrays`: a binary FBX's compressed arrays inflated before ufbx reads it.
//! - `gltf`: glTF 2.0 (`.glb`, `.gltf` with embedded buffers), animations sampled and posed.
//! - `joint_map`: which joint or bone of a rig stands for each canonical joint, and the rig
//!   presets that recognise the usual humanoid rigs by their names.
//! - `resample`: changing a clip's frame rate.

pub mod amc;
pub mod asf;
pub mod augment;
pub mod bvh;
pub mod fbx;
pub mod fbx_arrays;
pub mod gltf;
pub mod joint_map;
mod numbers;
pub mod resample;
pub mod rotation;

use crate::error::short;

#[cfg(test)]
mod exchange_tests;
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
        self.positions.len() / crate::method::coding::skeleton::VALUES_PER_FRAME
    }
}

/// The lines of `text` as `str::lines` gives them, found by a plain loop over the bytes: on the
/// short lines of an AMC file (26 bytes on average) that is faster than the vectorised search
/// `str::lines` starts again for every line, which took a seventh of an AMC import (perf,
/// `bench/import.rs --set amc`).
pub(crate) fn short_lines(text: &str) -> impl Iterator<Item = &str> {
    let mut rest = text;
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        Some(match rest.bytes().position(|b| b == b'\n') {
            Some(end) => {
                let line = &rest[..end];
                rest = &rest[end + 1..];
                line.strip_suffix('\r').unwrap_or(line)
            }
            None => std::mem::take(&mut rest),
        })
    })
}

/// The animations an FBX file (its takes) or a glTF file holds, as `(name, start seconds, end
/// seconds)`: glTF when the bytes open as a GLB container or as JSON, FBX otherwise.
pub fn animations(data: &[u8]) -> crate::error::Result<Vec<(String, f64, f64)>> {
    let json = data.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{');
    if data.starts_with(b"glTF") || json {
        gltf::takes(data)
    } else {
        fbx::takes(data)
    }
}

/// Where in a file a parse error is, for messages: `line N`.
pub(crate) fn at_line(line: usize) -> String {
    format!("line {line}")
}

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

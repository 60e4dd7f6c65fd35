//! Acclaim ASF skeletons, as HDM05 and CMU write them (their AMC motion: `amc`).
//!
//! Conventions (the CMU / HDM05 ones): bone directions are given in world coordinates at rest;
//! a bone's `axis` (angles in its order) gives its local frame `C`; the rotation of a frame is the
//! dof angles about fixed axes in the order the `dof` line lists them, so a bone's world rotation
//! is `G = G_parent C M C^-1`, and the bone ends at `start + length * G direction`. A bone starts
//! where its parent ends. `:units length L` means file lengths are `L` times inches' 1/... in CMU's
//! words "multiply by (1/L) * 2.54 / 100 for metres": positions come out in metres.

use std::collections::{HashMap, HashSet};

use super::rotation::{fixed_axes, transpose, Axis, Mat3, Vec3, IDENTITY};
use crate::error::short;
use crate::error::{ErrorKind, MotionError, Result};
use crate::limits::{MAX_RIG_JOINTS, MAX_SKELETON_BYTES};

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Dof {
    Rotation(Axis),
    Translation(Axis),
}

#[derive(Clone, Debug)]
pub(super) struct Bone {
    pub(super) name: String,
    pub(super) direction: Vec3,
    pub(super) length: f64,
    /// The bone's local frame `C` and its inverse.
    pub(super) frame: Mat3,
    pub(super) frame_inverse: Mat3,
    pub(super) dofs: Vec<Dof>,
    pub(super) parent: Option<usize>,
}

/// A parsed ASF skeleton. Bone 0 is the root.
#[derive(Clone, Debug)]
pub struct Asf {
    pub(super) bones: Vec<Bone>,
    /// Bones in an order where every parent comes before its children.
    pub(super) order: Vec<usize>,
    /// Metres per file length unit.
    pub(super) metres_per_unit: f64,
    pub(super) degrees: bool,
}

fn asf_err(line: usize, why: impl std::fmt::Display) -> MotionError {
    MotionError::text(format!("ASF {}: {why}", super::at_line(line)))
}

fn asf_number(tok: &str, line: usize, what: &str) -> Result<f64> {
    super::numbers::finite_number(tok, line, what, asf_err)
}

fn axis_of(c: char) -> Option<Axis> {
    match c.to_ascii_uppercase() {
        'X' => Some(Axis::X),
        'Y' => Some(Axis::Y),
        'Z' => Some(Axis::Z),
        _ => None,
    }
}

/// `axis a b c XYZ` (or the root's `orientation` with `axis XYZ`): the frame matrix.
fn frame_of(angles: [f64; 3], order: &str, line: usize, degrees: bool) -> Result<Mat3> {
    let axes: Vec<Axis> = order.chars().filter_map(axis_of).collect();
    if axes.len() != 3 || order.len() != 3 {
        return Err(asf_err(
            line,
            format!(
                "axis order \"{}\" is not a permutation of XYZ",
                short(order)
            ),
        ));
    }
    let to_deg = |v: f64| if degrees { v } else { v.to_degrees() };
    // Angles are given for X, Y, Z; the order says in which sequence they apply.
    let turns: Vec<(Axis, f64)> = axes
        .iter()
        .map(|&a| (a, to_deg(angles[a as usize])))
        .collect();
    Ok(fixed_axes(&turns))
}

fn parse_dof(tok: &str, line: usize) -> Result<Dof> {
    let lower = tok.to_ascii_lowercase();
    let axis = lower.chars().nth(1).and_then(axis_of);
    match (lower.chars().next(), axis, lower.len()) {
        (Some('r'), Some(a), 2) => Ok(Dof::Rotation(a)),
        (Some('t'), Some(a), 2) => Ok(Dof::Translation(a)),
        _ => Err(asf_err(
            line,
            format!(
                "unsupported dof \"{}\" (rx ry rz tx ty tz are read)",
                short(tok)
            ),
        )),
    }
}

impl Asf {
    pub fn parse(text: &str) -> Result<Asf> {
        if text.len() > MAX_SKELETON_BYTES {
            return Err(MotionError::new(
                ErrorKind::TooLarge,
                format!(
                    "an ASF skeleton may have at most {MAX_SKELETON_BYTES} bytes, this one has {}",
                    text.len()
                ),
            ));
        }
        let lines: Vec<(usize, Vec<&str>)> = text
            .lines()
            .enumerate()
            .map(|(i, l)| {
                (
                    i + 1,
                    l.split('#')
                        .next()
                        .unwrap_or("")
                        .split_ascii_whitespace()
                        .collect::<Vec<_>>(),
                )
            })
            .filter(|(_, toks)| !toks.is_empty())
            .collect();
        let mut metres_per_unit = 0.0254 / 0.45; // CMU's default `length 0.45`
        let mut degrees = true;
        let mut root: Option<Bone> = None;
        let mut root_order: Option<(Vec<Dof>, usize)> = None;
        let mut root_axis = ("XYZ".to_string(), 0usize);
        let mut root_orientation = [0.0; 3];
        let mut bones: Vec<Bone> = Vec::new();
        let mut names: HashSet<String> = HashSet::from(["root".to_string()]);
        let mut hierarchy: Vec<(usize, Vec<String>)> = Vec::new();
        let mut section = String::new();
        let mut k = 0;
        let mut seen_bonedata = false;
        while k < lines.len() {
            let (line, toks) = (&lines[k].0, &lines[k].1);
            let line = *line;
            if toks[0].starts_with(':') {
                section = toks[0].to_ascii_lowercase();
                match section.as_str() {
                    ":root" => {
                        root = Some(Bone {
                            name: "root".into(),
                            direction: [0.0; 3],
                            length: 0.0,
                            frame: IDENTITY,
                            frame_inverse: IDENTITY,
                            dofs: Vec::new(),
                            parent: None,
                        })
                    }
                    ":bonedata" => seen_bonedata = true,
                    _ => {}
                }
                k += 1;
                continue;
            }
            match section.as_str() {
                ":units" => match toks[0] {
                    "length" if toks.len() >= 2 => {
                        let unit = asf_number(toks[1], line, "length unit")?;
                        if unit <= 0.0 {
                            return Err(asf_err(line, "length unit must be above 0"));
                        }
                        metres_per_unit = 0.0254 / unit;
                    }
                    "angle" if toks.len() >= 2 => degrees = !toks[1].eq_ignore_ascii_case("rad"),
                    _ => {}
                },
                ":root" => match toks[0].to_ascii_lowercase().as_str() {
                    "order" => {
                        let dofs = toks[1..]
                            .iter()
                            .map(|t| parse_dof(t, line))
                            .collect::<Result<Vec<_>>>()?;
                        root_order = Some((dofs, line));
                    }
                    "axis" if toks.len() >= 2 => root_axis = (toks[1].to_string(), line),
                    "orientation" if toks.len() >= 4 => {
                        for (i, slot) in root_orientation.iter_mut().enumerate() {
                            *slot = asf_number(toks[i + 1], line, "orientation")?;
                        }
                    }
                    _ => {}
                },
                ":bonedata" if toks[0].eq_ignore_ascii_case("begin") => {
                    crate::interrupt::check();
                    let (bone, next) = Self::parse_bone(&lines, k + 1, degrees)?;
                    if !names.insert(bone.name.clone()) {
                        return Err(asf_err(
                            line,
                            format!("bone \"{}\" is defined twice", short(&bone.name)),
                        ));
                    }
                    if bones.len() + 1 >= MAX_RIG_JOINTS {
                        return Err(MotionError::new(
                            ErrorKind::TooLarge,
                            format!(
                                "ASF {}: the skeleton has more than {MAX_RIG_JOINTS} bones",
                                super::at_line(line)
                            ),
                        ));
                    }
                    bones.push(bone);
                    k = next;
                    continue;
                }
                ":hierarchy" => {
                    let first = toks[0].to_ascii_lowercase();
                    if first != "begin" && first != "end" {
                        hierarchy.push((line, toks.iter().map(|t| t.to_string()).collect()));
                    }
                }
                _ => {}
            }
            k += 1;
        }
        let last_line = lines.last().map(|l| l.0).unwrap_or(1);
        let mut root =
            root.ok_or_else(|| asf_err(last_line, "the skeleton has no :root section"))?;
        let (root_dofs, _) = root_order
            .ok_or_else(|| asf_err(last_line, "the :root section has no \"order\" line"))?;
        root.dofs = root_dofs;
        root.frame = frame_of(root_orientation, &root_axis.0, root_axis.1, degrees)?;
        root.frame_inverse = transpose(&root.frame);
        if !seen_bonedata {
            return Err(asf_err(last_line, "the skeleton has no :bonedata section"));
        }
        let mut all = vec![root];
        all.extend(bones);
        let index: HashMap<String, usize> = all
            .iter()
            .enumerate()
            .map(|(i, b)| (b.name.clone(), i))
            .collect();
        for (line, names) in &hierarchy {
            let parent = *index.get(&names[0]).ok_or_else(|| {
                asf_err(
                    *line,
                    format!("hierarchy names unknown bone \"{}\"", short(&names[0])),
                )
            })?;
            for child in &names[1..] {
                let c = *index.get(child).ok_or_else(|| {
                    asf_err(
                        *line,
                        format!("hierarchy names unknown bone \"{}\"", short(child)),
                    )
                })?;
                if c == 0 || all[c].parent.is_some() {
                    return Err(asf_err(
                        *line,
                        format!("bone \"{}\" is given a second parent", short(child)),
                    ));
                }
                all[c].parent = Some(parent);
            }
        }
        // Parents before children: walk down from the root; bones not reached are left out.
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); all.len()];
        for (c, b) in all.iter().enumerate() {
            if let Some(p) = b.parent {
                children[p].push(c);
            }
        }
        let mut order = vec![0usize];
        let mut i = 0;
        while i < order.len() {
            order.extend_from_slice(&children[order[i]]);
            i += 1;
        }
        Ok(Asf {
            bones: all,
            order,
            metres_per_unit,
            degrees,
        })
    }

    fn parse_bone(
        lines: &[(usize, Vec<&str>)],
        mut k: usize,
        degrees: bool,
    ) -> Result<(Bone, usize)> {
        let start = lines.get(k.saturating_sub(1)).map(|l| l.0).unwrap_or(1);
        let mut name = None;
        let mut direction = None;
        let mut length = None;
        let mut frame = IDENTITY;
        let mut dofs = Vec::new();
        while k < lines.len() {
            let (line, toks) = (lines[k].0, &lines[k].1);
            k += 1;
            let key = toks[0].to_ascii_lowercase();
            let need = |n: usize| {
                if toks.len() < n + 1 {
                    Err(asf_err(
                        line,
                        format!("\"{}\" needs {n} values", short(toks[0])),
                    ))
                } else {
                    Ok(())
                }
            };
            match key.as_str() {
                "end" => {
                    let name: String = name.ok_or_else(|| asf_err(line, "bone has no name"))?;
                    let direction: Vec3 = direction.ok_or_else(|| {
                        asf_err(line, format!("bone \"{name}\" has no direction"))
                    })?;
                    let length: f64 = length
                        .ok_or_else(|| asf_err(line, format!("bone \"{name}\" has no length")))?;
                    return Ok((
                        Bone {
                            name,
                            direction,
                            length,
                            frame,
                            frame_inverse: transpose(&frame),
                            dofs,
                            parent: None,
                        },
                        k,
                    ));
                }
                "name" => {
                    need(1)?;
                    name = Some(toks[1].to_string());
                }
                "direction" => {
                    need(3)?;
                    let mut d = [0.0; 3];
                    for (i, slot) in d.iter_mut().enumerate() {
                        *slot = asf_number(toks[i + 1], line, "direction")?;
                    }
                    direction = Some(d);
                }
                "length" => {
                    need(1)?;
                    length = Some(asf_number(toks[1], line, "length")?);
                }
                "axis" => {
                    need(4)?;
                    let mut a = [0.0; 3];
                    for (i, slot) in a.iter_mut().enumerate() {
                        *slot = asf_number(toks[i + 1], line, "axis")?;
                    }
                    frame = frame_of(a, toks[4], line, degrees)?;
                }
                "dof" => {
                    dofs = toks[1..]
                        .iter()
                        .map(|t| parse_dof(t, line))
                        .collect::<Result<Vec<_>>>()?;
                }
                "begin" => {
                    return Err(asf_err(
                        line,
                        "\"begin\" inside a bone: a bone lacks its \"end\"",
                    ))
                }
                _ => {}
            }
        }
        Err(asf_err(
            start,
            "bone block is not closed by \"end\" (truncated?)",
        ))
    }

    pub fn bone_names(&self) -> Vec<String> {
        self.bones.iter().map(|b| b.name.clone()).collect()
    }
}

impl Asf {
    /// The bones forward kinematics must visit to place the `chosen` ones.
    pub(super) fn needed(&self, chosen: &[usize]) -> Vec<bool> {
        super::with_ancestors(self.bones.len(), chosen, |b| self.bones[b].parent)
    }
}

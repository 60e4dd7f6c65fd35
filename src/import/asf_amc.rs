//! Acclaim ASF skeletons and AMC motion, as HDM05 and CMU write them.
//!
//! Conventions (the CMU / HDM05 ones): bone directions are given in world coordinates at rest;
//! a bone's `axis` (angles in its order) gives its local frame `C`; the rotation of a frame is the
//! dof angles about fixed axes in the order the `dof` line lists them, so a bone's world rotation
//! is `G = G_parent C M C^-1`, and the bone ends at `start + length * G direction`. A bone starts
//! where its parent ends. `:units length L` means file lengths are `L` times inches' 1/... in CMU's
//! words "multiply by (1/L) * 2.54 / 100 for metres": positions come out in metres.

use std::collections::HashMap;

use super::joint_map::{parse_overrides, resolve, ASF_CANDIDATES};
use super::rotation::{add, apply, fixed_axes, mul, transpose, Axis, Mat3, Vec3, IDENTITY};
use super::Clip;
use crate::error::{MotionError, Result};
use crate::method::features::MAX_FRAMES;
use crate::method::skeleton::JOINT_COUNT;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Dof {
    Rotation(Axis),
    Translation(Axis),
}

#[derive(Clone, Debug)]
struct Bone {
    name: String,
    direction: Vec3,
    length: f64,
    /// The bone's local frame `C` and its inverse.
    frame: Mat3,
    frame_inverse: Mat3,
    dofs: Vec<Dof>,
    parent: Option<usize>,
}

/// A parsed ASF skeleton. Bone 0 is the root.
#[derive(Clone, Debug)]
pub struct Asf {
    bones: Vec<Bone>,
    /// Bones in an order where every parent comes before its children.
    order: Vec<usize>,
    /// Metres per file length unit.
    metres_per_unit: f64,
    degrees: bool,
}

fn asf_err(line: usize, why: impl std::fmt::Display) -> MotionError {
    MotionError::text(format!("ASF {}: {why}", super::at_line(line)))
}

fn amc_err(line: usize, why: impl std::fmt::Display) -> MotionError {
    MotionError::text(format!("AMC {}: {why}", super::at_line(line)))
}

fn asf_number(tok: &str, line: usize, what: &str) -> Result<f64> {
    super::finite_number(tok, line, what, asf_err)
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
            format!("axis order \"{order}\" is not a permutation of XYZ"),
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
            format!("unsupported dof \"{tok}\" (rx ry rz tx ty tz are read)"),
        )),
    }
}

impl Asf {
    pub fn parse(text: &str) -> Result<Asf> {
        let lines: Vec<(usize, Vec<&str>)> = text
            .lines()
            .enumerate()
            .map(|(i, l)| {
                (
                    i + 1,
                    l.split('#')
                        .next()
                        .unwrap_or("")
                        .split_whitespace()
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
                    let (bone, next) = Self::parse_bone(&lines, k + 1, degrees)?;
                    if bones.iter().any(|b| b.name == bone.name) || bone.name == "root" {
                        return Err(asf_err(
                            line,
                            format!("bone \"{}\" is defined twice", bone.name),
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
                    format!("hierarchy names unknown bone \"{}\"", names[0]),
                )
            })?;
            for child in &names[1..] {
                let c = *index.get(child).ok_or_else(|| {
                    asf_err(*line, format!("hierarchy names unknown bone \"{child}\""))
                })?;
                if c == 0 || all[c].parent.is_some() {
                    return Err(asf_err(
                        *line,
                        format!("bone \"{child}\" is given a second parent"),
                    ));
                }
                all[c].parent = Some(parent);
            }
        }
        // Parents before children: walk down from the root; bones not reached are left out.
        let mut order = vec![0usize];
        let mut i = 0;
        while i < order.len() {
            let p = order[i];
            for (c, b) in all.iter().enumerate() {
                if b.parent == Some(p) {
                    order.push(c);
                }
            }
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
                    Err(asf_err(line, format!("\"{}\" needs {n} values", toks[0])))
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

/// Parsed AMC frames: the dof values of every bone in every frame, `frames x bones`.
struct Amc {
    values: Vec<Vec<Vec<f64>>>,
}

fn parse_amc(asf: &Asf, text: &str) -> Result<Amc> {
    let index: HashMap<&str, usize> = asf
        .bones
        .iter()
        .enumerate()
        .map(|(i, b)| (b.name.as_str(), i))
        .collect();
    let needed: Vec<usize> = asf
        .order
        .iter()
        .copied()
        .filter(|&b| !asf.bones[b].dofs.is_empty())
        .collect();
    let mut frames: Vec<Vec<Vec<f64>>> = Vec::new();
    let mut current: Option<(usize, usize)> = None; // frame number, its line
    let mut row: Vec<Vec<f64>> = vec![Vec::new(); asf.bones.len()];
    let mut present = vec![false; asf.bones.len()];
    let close = |frames: &mut Vec<Vec<Vec<f64>>>,
                 row: &mut Vec<Vec<f64>>,
                 present: &mut Vec<bool>,
                 at: (usize, usize)|
     -> Result<()> {
        if let Some(&b) = needed.iter().find(|&&b| !present[b]) {
            return Err(amc_err(
                at.1,
                format!("frame {} lacks bone \"{}\"", at.0, asf.bones[b].name),
            ));
        }
        if frames.len() >= MAX_FRAMES {
            return Err(amc_err(at.1, format!("more than {MAX_FRAMES} frames")));
        }
        frames.push(std::mem::replace(row, vec![Vec::new(); asf.bones.len()]));
        present.iter_mut().for_each(|p| *p = false);
        Ok(())
    };
    let mut last_line = 1;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        last_line = line;
        let raw = raw.trim();
        if raw.is_empty() || raw.starts_with('#') || raw.starts_with(':') {
            continue;
        }
        let toks: Vec<&str> = raw.split_whitespace().collect();
        if toks.len() == 1 && toks[0].chars().all(|c| c.is_ascii_digit()) {
            if let Some(at) = current {
                close(&mut frames, &mut row, &mut present, at)?;
            }
            current = Some((toks[0].parse().unwrap_or(0), line));
            continue;
        }
        if current.is_none() {
            return Err(amc_err(
                line,
                format!("\"{}\" comes before the first frame number", toks[0]),
            ));
        }
        let bone = *index.get(toks[0]).ok_or_else(|| {
            amc_err(
                line,
                format!("bone \"{}\" is not in the ASF skeleton", toks[0]),
            )
        })?;
        let expected = asf.bones[bone].dofs.len();
        if toks.len() - 1 != expected {
            return Err(amc_err(
                line,
                format!(
                    "bone \"{}\" has {} values, its dof has {expected}",
                    toks[0],
                    toks.len() - 1
                ),
            ));
        }
        if present[bone] {
            return Err(amc_err(
                line,
                format!("bone \"{}\" appears twice in one frame", toks[0]),
            ));
        }
        row[bone] = toks[1..]
            .iter()
            .map(|t| super::finite_number(t, line, "value", amc_err))
            .collect::<Result<Vec<_>>>()?;
        present[bone] = true;
    }
    match current {
        Some(at) => close(&mut frames, &mut row, &mut present, at)?,
        None => return Err(amc_err(last_line, "no frames")),
    }
    // A last frame cut off mid-way was caught by `close`: it lacks a bone.
    Ok(Amc { values: frames })
}

impl Asf {
    /// World position where every bone starts (index 0: the root), one frame, in metres.
    fn bone_starts(&self, values: &[Vec<f64>]) -> Vec<Vec3> {
        let n = self.bones.len();
        let mut rotation = vec![IDENTITY; n];
        let mut end = vec![[0.0; 3]; n];
        let mut start = vec![[0.0; 3]; n];
        let to_deg = |v: f64| if self.degrees { v } else { v.to_degrees() };
        for &b in &self.order {
            let bone = &self.bones[b];
            let mut turns = Vec::with_capacity(3);
            let mut translation = [0.0; 3];
            for (k, dof) in bone.dofs.iter().enumerate() {
                let v = values[b].get(k).copied().unwrap_or(0.0);
                match *dof {
                    Dof::Rotation(a) => turns.push((a, to_deg(v))),
                    Dof::Translation(a) => translation[a as usize] = v,
                }
            }
            let local = mul(&mul(&bone.frame, &fixed_axes(&turns)), &bone.frame_inverse);
            match bone.parent {
                None => {
                    rotation[b] = local;
                    start[b] = translation;
                    end[b] = translation;
                }
                Some(p) => {
                    rotation[b] = mul(&rotation[p], &local);
                    start[b] = end[p];
                    let d = bone.direction;
                    let r = apply(
                        &rotation[b],
                        [d[0] * bone.length, d[1] * bone.length, d[2] * bone.length],
                    );
                    end[b] = add(start[b], r);
                }
            }
        }
        start
            .iter()
            .map(|p| {
                [
                    p[0] * self.metres_per_unit,
                    p[1] * self.metres_per_unit,
                    p[2] * self.metres_per_unit,
                ]
            })
            .collect()
    }
}

/// Imports an ASF skeleton and AMC motion: world positions of the 17 canonical joints, in metres.
/// AMC files do not record their frame rate: `fps` gives it (HDM05 and CMU record at 120).
pub fn import(
    asf_text: &str,
    amc_text: &str,
    fps: f32,
    joint_map: Option<&serde_json::Value>,
) -> Result<Clip> {
    crate::method::features::check_fps(fps)?;
    let overrides = parse_overrides(joint_map)?;
    let asf = Asf::parse(asf_text)?;
    let chosen = resolve(
        &asf.bone_names(),
        &ASF_CANDIDATES,
        &overrides,
        "ASF skeleton",
    )?;
    let amc = parse_amc(&asf, amc_text)?;
    let mut positions = Vec::with_capacity(amc.values.len() * JOINT_COUNT * 3);
    for frame in &amc.values {
        let starts = asf.bone_starts(frame);
        for &b in &chosen {
            positions.extend(starts[b].iter().map(|&v| v as f32));
        }
    }
    Ok(Clip { fps, positions })
}

//! Acclaim ASF skeletons and AMC motion, as HDM05 and CMU write them.
//!
//! Conventions (the CMU / HDM05 ones): bone directions are given in world coordinates at rest;
//! a bone's `axis` (angles in its order) gives its local frame `C`; the rotation of a frame is the
//! dof angles about fixed axes in the order the `dof` line lists them, so a bone's world rotation
//! is `G = G_parent C M C^-1`, and the bone ends at `start + length * G direction`. A bone starts
//! where its parent ends. `:units length L` means file lengths are `L` times inches' 1/... in CMU's
//! words "multiply by (1/L) * 2.54 / 100 for metres": positions come out in metres.

use std::collections::{HashMap, HashSet};

use super::joint_map::{parse_overrides, resolve, ASF_CANDIDATES};
use super::rotation::{add, apply, fixed_axes, mul, transpose, Axis, Mat3, Vec3, IDENTITY};
use super::{Clip, MAX_RIG_JOINTS};
use crate::error::short;
use crate::error::{ErrorKind, MotionError, Result};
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

/// The largest ASF skeleton read, in bytes: real ones take a few kilobytes, and the parser keeps
/// its tokens in memory.
pub const MAX_SKELETON_BYTES: usize = 8 << 20;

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
    fn needed(&self, chosen: &[usize]) -> Vec<bool> {
        super::with_ancestors(self.bones.len(), chosen, |b| self.bones[b].parent)
    }
}

/// Forward kinematics of one AMC frame, with buffers kept from frame to frame.
struct Pose<'a> {
    asf: &'a Asf,
    /// Bones to visit, parents first: the needed ones in `asf.order`.
    visit: Vec<usize>,
    /// Where each bone's dof values start in a frame's row.
    first_value: Vec<usize>,
    rotation: Vec<Mat3>,
    end: Vec<Vec3>,
    start: Vec<Vec3>,
}

impl<'a> Pose<'a> {
    fn new(asf: &'a Asf, needed: &[bool]) -> Self {
        let n = asf.bones.len();
        let mut first_value = Vec::with_capacity(n);
        let mut total = 0;
        for bone in &asf.bones {
            first_value.push(total);
            total += bone.dofs.len();
        }
        Pose {
            asf,
            visit: asf.order.iter().copied().filter(|&b| needed[b]).collect(),
            first_value,
            rotation: vec![IDENTITY; n],
            end: vec![[0.0; 3]; n],
            start: vec![[0.0; 3]; n],
        }
    }

    fn values(&self) -> usize {
        self.asf.bones.iter().map(|b| b.dofs.len()).sum()
    }

    /// Places the needed bones' starts (file units) for one frame's row of dof values.
    fn place(&mut self, row: &[f64]) {
        let asf = self.asf;
        let to_deg = |v: f64| if asf.degrees { v } else { v.to_degrees() };
        let mut turns = Vec::with_capacity(6);
        for &b in &self.visit {
            let bone = &asf.bones[b];
            turns.clear();
            let mut translation = [0.0; 3];
            for (k, dof) in bone.dofs.iter().enumerate() {
                let v = row[self.first_value[b] + k];
                match *dof {
                    Dof::Rotation(a) => turns.push((a, to_deg(v))),
                    Dof::Translation(a) => translation[a as usize] = v,
                }
            }
            let local = mul(&mul(&bone.frame, &fixed_axes(&turns)), &bone.frame_inverse);
            match bone.parent {
                None => {
                    self.rotation[b] = local;
                    self.start[b] = translation;
                    self.end[b] = translation;
                }
                Some(p) => {
                    self.rotation[b] = mul(&self.rotation[p], &local);
                    self.start[b] = self.end[p];
                    let d = bone.direction;
                    let r = apply(
                        &self.rotation[b],
                        [d[0] * bone.length, d[1] * bone.length, d[2] * bone.length],
                    );
                    self.end[b] = add(self.start[b], r);
                }
            }
        }
    }
}

/// Reads AMC frames and places the chosen bones' starts, in metres, frame by frame: memory grows
/// with the clip (51 values a frame), not with the skeleton's size times the frames.
fn read_amc(asf: &Asf, chosen: &[usize; JOINT_COUNT], text: &str) -> Result<Vec<f32>> {
    let index: HashMap<&str, usize> = asf
        .bones
        .iter()
        .enumerate()
        .map(|(i, b)| (b.name.as_str(), i))
        .collect();
    let required: Vec<usize> = asf
        .order
        .iter()
        .copied()
        .filter(|&b| !asf.bones[b].dofs.is_empty())
        .collect();
    let mut pose = Pose::new(asf, &asf.needed(chosen));
    // follows[b]: the bone that came after bone b on the last line that followed one (index
    // `bones.len()` stands for a frame number line).
    let mut follows = vec![usize::MAX; asf.bones.len() + 1];
    let mut previous = asf.bones.len();
    let mut row = vec![0.0f64; pose.values()];
    // The frame (counted from 1) in which each bone last appeared.
    let mut seen_in = vec![0usize; asf.bones.len()];
    let mut frames = 0usize;
    let mut current: Option<(usize, usize)> = None; // the frame's number in the file, its line
    let mut positions = Vec::new();
    let mut close =
        |pose: &mut Pose<'_>, row: &[f64], seen_in: &[usize], frames: usize, at: (usize, usize)| {
            if let Some(&b) = required.iter().find(|&&b| seen_in[b] != frames) {
                return Err(amc_err(
                    at.1,
                    format!(
                        "frame {} lacks bone \"{}\"",
                        at.0,
                        short(&asf.bones[b].name)
                    ),
                ));
            }
            pose.place(row);
            for &b in chosen.iter() {
                positions.extend(
                    pose.start[b]
                        .iter()
                        .map(|&v| (v * asf.metres_per_unit) as f32),
                );
            }
            Ok(())
        };
    let mut last_line = 1;
    for (i, raw) in super::short_lines(text).enumerate() {
        crate::interrupt::check();
        let line = i + 1;
        last_line = line;
        let raw = raw.trim();
        if raw.is_empty() || raw.starts_with('#') || raw.starts_with(':') {
            continue;
        }
        // The first token names a bone or is a frame number; the values follow it.
        let (head, values) = raw
            .split_once(|c: char| c.is_ascii_whitespace())
            .unwrap_or((raw, ""));
        let alone = values.bytes().all(|b| b.is_ascii_whitespace());
        if alone && head.bytes().all(|b| b.is_ascii_digit()) {
            if let Some(at) = current {
                close(&mut pose, &row, &seen_in, frames, at)?;
            }
            if frames >= MAX_FRAMES {
                return Err(MotionError::new(
                    ErrorKind::TooLarge,
                    format!(
                        "AMC {}: more than {MAX_FRAMES} frames",
                        super::at_line(line)
                    ),
                ));
            }
            frames += 1;
            current = Some((head.parse().unwrap_or(0), line));
            previous = asf.bones.len();
            continue;
        }
        if current.is_none() {
            return Err(amc_err(
                line,
                format!("\"{}\" comes before the first frame number", short(head)),
            ));
        }
        // Files list a frame's bones in the same order every frame: the bone that followed the
        // previous one last time is nearly always the one here, and one comparison finds it.
        let guess = follows[previous];
        let bone = if guess < asf.bones.len() && asf.bones[guess].name == head {
            guess
        } else {
            *index.get(head).ok_or_else(|| {
                amc_err(
                    line,
                    format!("bone \"{}\" is not in the ASF skeleton", short(head)),
                )
            })?
        };
        follows[previous] = bone;
        previous = bone;
        if seen_in[bone] == frames {
            return Err(amc_err(
                line,
                format!("bone \"{}\" appears twice in one frame", short(head)),
            ));
        }
        let expected = asf.bones[bone].dofs.len();
        let first = pose.first_value[bone];
        let got = super::line_values(
            values,
            &mut row[first..first + expected],
            line,
            "value",
            amc_err,
        )?;
        if got != expected {
            return Err(amc_err(
                line,
                format!(
                    "bone \"{}\" has {got} values, its dof has {expected}",
                    short(head)
                ),
            ));
        }
        seen_in[bone] = frames;
    }
    // A last frame cut off mid-way is caught by `close`: it lacks a bone.
    match current {
        Some(at) => close(&mut pose, &row, &seen_in, frames, at)?,
        None => return Err(amc_err(last_line, "no frames")),
    }
    Ok(positions)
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
    super::check_file_size("AMC", amc_text)?;
    let overrides = parse_overrides(joint_map)?;
    let asf = Asf::parse(asf_text)?;
    let chosen = resolve(
        &asf.bone_names(),
        &ASF_CANDIDATES,
        &overrides,
        "ASF skeleton",
    )?;
    let positions = read_amc(&asf, &chosen, amc_text)?;
    Ok(Clip { fps, positions })
}

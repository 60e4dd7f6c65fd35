//! Acclaim AMC motion over an ASF skeleton (`asf`): forward kinematics frame by frame, and the
//! import of a skeleton and its motion as the 17 canonical joints.

use super::asf::{Asf, Dof};
use super::joint_map::{parse_overrides, resolve, ASF_CANDIDATES};
use std::collections::HashMap;

use super::rotation::{add, apply, fixed_axes, mul, Mat3, Vec3, IDENTITY};
use super::Clip;
use crate::error::short;
use crate::error::{ErrorKind, MotionError, Result};
use crate::limits::MAX_FRAMES;
use crate::method::coding::skeleton::JOINT_COUNT;

fn amc_err(line: usize, why: impl std::fmt::Display) -> MotionError {
    MotionError::text(format!("AMC {}: {why}", super::at_line(line)))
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
        let got = super::numbers::line_values(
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
    crate::limits::check_fps(fps)?;
    crate::limits::check_file_size("AMC", amc_text)?;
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

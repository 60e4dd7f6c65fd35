//! BVH: the hierarchy (offsets, channels in any order, End Sites) and the motion, turned into
//! world positions of the canonical joints by forward kinematics.
//!
//! Conventions: a joint's translation is its OFFSET, with any position channels replacing the
//! matching components (the Bandai Namco files carry six channels on every joint, and their
//! position channels repeat the offsets); rotations are about the moving axes in the order the
//! channels list them, so `Zrotation Xrotation Yrotation` is `Rz Rx Ry`; angles in degrees.

use super::joint_map::{parse_overrides, resolve_rig};
use super::rotation::{add, apply, turn_moving, Axis, Mat3, Vec3, IDENTITY};
use std::collections::HashSet;

use super::Clip;
use crate::error::{short, ErrorKind, MotionError, Result};
use crate::limits::{check_file_size, MAX_FRAMES, MAX_RIG_JOINTS};
use crate::method::coding::skeleton::JOINT_COUNT;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Channel {
    Position(Axis),
    Rotation(Axis),
}

#[derive(Clone, Debug)]
struct Joint {
    name: String,
    parent: Option<usize>,
    offset: Vec3,
    channels: Vec<Channel>,
    /// Index of this joint's first channel in a frame line.
    first_channel: usize,
}

/// A BVH hierarchy: its joints (every parent before its children) and how many values a frame
/// line holds.
#[derive(Clone, Debug)]
struct Hierarchy {
    joints: Vec<Joint>,
    channel_count: usize,
}

fn err(line: usize, why: impl std::fmt::Display) -> MotionError {
    MotionError::text(format!("BVH {}: {why}", super::at_line(line)))
}

/// The lines of a file, numbered from 0, read once from the start.
type Lines<'a> = std::iter::Enumerate<std::str::Lines<'a>>;

/// The tokens of the hierarchy, read lazily up to the line `MOTION`: memory does not grow with
/// the file.
struct Tokens<'a, 'l> {
    lines: &'l mut Lines<'a>,
    current: std::str::SplitAsciiWhitespace<'a>,
    line: usize,
    /// The line number of `MOTION`, once it was reached.
    motion_at: Option<usize>,
}

impl<'a, 'l> Tokens<'a, 'l> {
    fn new(lines: &'l mut Lines<'a>) -> Self {
        Tokens {
            lines,
            current: "".split_ascii_whitespace(),
            line: 1,
            motion_at: None,
        }
    }

    fn next_token(&mut self) -> Option<(&'a str, usize)> {
        loop {
            if let Some(tok) = self.current.next() {
                return Some((tok, self.line));
            }
            if self.motion_at.is_some() {
                return None;
            }
            let (i, line) = self.lines.next()?;
            self.line = i + 1;
            if line.trim().eq_ignore_ascii_case("MOTION") {
                self.motion_at = Some(i + 1);
                return None;
            }
            self.current = line.split_ascii_whitespace();
        }
    }

    fn take(&mut self, expecting: &str) -> Result<(&'a str, usize)> {
        self.next_token().ok_or_else(|| {
            err(
                self.line,
                format!("file ends where {expecting} was expected (truncated?)"),
            )
        })
    }

    fn expect(&mut self, word: &str) -> Result<usize> {
        let (tok, line) = self.take(&format!("\"{word}\""))?;
        if tok.eq_ignore_ascii_case(word) {
            Ok(line)
        } else {
            Err(err(
                line,
                format!("expected \"{word}\", found \"{}\"", short(tok)),
            ))
        }
    }

    fn number(&mut self, what: &str) -> Result<f64> {
        let (tok, line) = self.take(what)?;
        parse_number(tok, line, what)
    }
}

fn parse_number(tok: &str, line: usize, what: &str) -> Result<f64> {
    super::numbers::finite_number(tok, line, what, err)
}

fn parse_channel(tok: &str, line: usize) -> Result<Channel> {
    let unknown = || err(line, format!("unknown channel \"{}\"", short(tok)));
    let mut chars = tok.chars();
    let axis = match chars.next().map(|c| c.to_ascii_uppercase()) {
        Some('X') => Axis::X,
        Some('Y') => Axis::Y,
        Some('Z') => Axis::Z,
        _ => return Err(unknown()),
    };
    match chars.as_str().to_ascii_lowercase().as_str() {
        "position" => Ok(Channel::Position(axis)),
        "rotation" => Ok(Channel::Rotation(axis)),
        _ => Err(unknown()),
    }
}

impl Hierarchy {
    /// Reads `HIERARCHY` up to `MOTION`; returns the hierarchy and the line number of `MOTION`.
    fn parse(lines: &mut Lines<'_>) -> Result<(Hierarchy, usize)> {
        let mut tokens = Tokens::new(lines);
        tokens.expect("HIERARCHY")?;
        let mut joints: Vec<Joint> = Vec::new();
        let mut names: HashSet<String> = HashSet::new();
        let mut channel_count = 0usize;
        // Stack of open braces: Some(joint) for a joint, None for an End Site.
        let mut stack: Vec<Option<usize>> = Vec::new();
        let (first, line) = tokens.take("ROOT")?;
        if !first.eq_ignore_ascii_case("ROOT") {
            return Err(err(
                line,
                format!("expected ROOT, found \"{}\"", short(first)),
            ));
        }
        let (name, _) = tokens.take("the root's name")?;
        // The block about to open: name, parent, and whether it is an End Site.
        let mut pending: Option<(&str, Option<usize>, bool)> = Some((name, None, false));
        loop {
            crate::interrupt::check();
            if let Some((name, parent, end_site)) = pending.take() {
                tokens.expect("{")?;
                tokens.expect("OFFSET")?;
                let offset = [
                    tokens.number("OFFSET x")?,
                    tokens.number("OFFSET y")?,
                    tokens.number("OFFSET z")?,
                ];
                if end_site {
                    stack.push(None);
                } else {
                    let (tok, line) = tokens.take("CHANNELS")?;
                    if !tok.eq_ignore_ascii_case("CHANNELS") {
                        return Err(err(
                            line,
                            format!(
                                "expected CHANNELS for joint \"{}\", found \"{}\"",
                                short(name),
                                short(tok)
                            ),
                        ));
                    }
                    let (count, line) = tokens.take("the channel count")?;
                    let count: usize = count.parse().ok().filter(|&c| c <= 6).ok_or_else(|| {
                        err(
                            line,
                            format!("channel count \"{}\" is not 0..6", short(count)),
                        )
                    })?;
                    let mut channels = Vec::with_capacity(count);
                    for _ in 0..count {
                        let (tok, line) = tokens.take("a channel name")?;
                        channels.push(parse_channel(tok, line)?);
                    }
                    if !names.insert(name.to_ascii_lowercase()) {
                        return Err(err(
                            line,
                            format!("joint \"{}\" is defined twice", short(name)),
                        ));
                    }
                    if joints.len() >= MAX_RIG_JOINTS {
                        return Err(MotionError::new(
                            ErrorKind::TooLarge,
                            format!(
                                "BVH {}: the rig has more than {MAX_RIG_JOINTS} joints",
                                super::at_line(line)
                            ),
                        ));
                    }
                    joints.push(Joint {
                        name: name.to_string(),
                        parent,
                        offset,
                        channels,
                        first_channel: channel_count,
                    });
                    channel_count += count;
                    stack.push(Some(joints.len() - 1));
                }
            }
            if stack.is_empty() {
                break;
            }
            let (tok, line) = tokens.take("JOINT, End Site or }")?;
            let parent = *stack.last().expect("a block is open");
            match tok.to_ascii_uppercase().as_str() {
                "}" => {
                    stack.pop();
                    if stack.is_empty() {
                        break;
                    }
                }
                "JOINT" => {
                    let Some(parent) = parent else {
                        return Err(err(line, "an End Site cannot have joints"));
                    };
                    let (name, _) = tokens.take("a joint name")?;
                    pending = Some((name, Some(parent), false));
                }
                "END" => {
                    tokens.expect("Site")?;
                    pending = Some(("", parent, true));
                }
                _ => {
                    return Err(err(
                        line,
                        format!("expected JOINT, End Site or }}, found \"{}\"", short(tok)),
                    ))
                }
            }
        }
        if let Some((tok, line)) = tokens.next_token() {
            return Err(err(
                line,
                format!("unexpected \"{}\" after the hierarchy", short(tok)),
            ));
        }
        let Some(motion_at) = tokens.motion_at else {
            return Err(err(tokens.line, "no MOTION section (truncated?)"));
        };
        Ok((
            Hierarchy {
                joints,
                channel_count,
            },
            motion_at,
        ))
    }

    fn joint_names(&self) -> Vec<String> {
        self.joints.iter().map(|j| j.name.clone()).collect()
    }

    /// The joints forward kinematics must visit to place the `chosen` ones, and of those the
    /// ones whose world rotation a child needs (a joint with no visited child needs only its
    /// position, which saves its sines and cosines).
    fn needed(&self, chosen: &[usize]) -> (Vec<bool>, Vec<bool>) {
        let needed = super::with_ancestors(self.joints.len(), chosen, |j| self.joints[j].parent);
        let mut turned = vec![false; self.joints.len()];
        for (j, joint) in self.joints.iter().enumerate() {
            if let (true, Some(p)) = (needed[j], joint.parent) {
                turned[p] = true;
            }
        }
        (needed, turned)
    }

    /// World rotations and positions of the needed joints in one frame line (rotations only of
    /// the `turned` joints).
    fn pose(
        &self,
        line: &[f64],
        (needed, turned): (&[bool], &[bool]),
        rotations: &mut [Mat3],
        positions: &mut [Vec3],
    ) {
        for (j, joint) in self.joints.iter().enumerate() {
            if !needed[j] {
                continue;
            }
            let (parent_rotation, parent_position) = match joint.parent {
                Some(p) => (rotations[p], positions[p]),
                None => (IDENTITY, [0.0; 3]),
            };
            let mut translation = joint.offset;
            let mut rotation = parent_rotation;
            let values = &line[joint.first_channel..joint.first_channel + joint.channels.len()];
            for (channel, &v) in joint.channels.iter().zip(values) {
                match *channel {
                    Channel::Position(axis) => translation[axis as usize] = v,
                    // About the moving axes: each turn multiplies on the right.
                    Channel::Rotation(axis) if turned[j] && v != 0.0 => {
                        rotation = turn_moving(&rotation, axis, v)
                    }
                    Channel::Rotation(_) => {}
                }
            }
            positions[j] = add(parent_position, apply(&parent_rotation, translation));
            rotations[j] = rotation;
        }
    }
}

/// Frames per second from a frame time, snapped to a whole number within 0.01% (files round the
/// frame time: Bandai's 0.0333333 s is 30 fps).
pub fn fps_of_frame_time(frame_time: f64) -> f32 {
    let fps = 1.0 / frame_time;
    let whole = fps.round();
    if whole > 0.0 && ((fps - whole) / whole).abs() < 1e-4 {
        whole as f32
    } else {
        fps as f32
    }
}

/// Imports a BVH file: world positions of the 17 canonical joints, in the file's units.
///
/// Memory grows with the clip (51 values a frame, at most `MAX_FRAMES` frames), never with what
/// the file declares: each frame line becomes positions as it is read.
pub fn import(text: &str, joint_map: Option<&serde_json::Value>) -> Result<Clip> {
    check_file_size("BVH", text)?;
    let overrides = parse_overrides(joint_map)?;
    let mut lines = text.lines().enumerate();
    let (hierarchy, motion_at) = Hierarchy::parse(&mut lines)?;
    let chosen = resolve_rig(&hierarchy.joint_names(), Some("bvh"), &overrides, "BVH rig")?;
    let (needed, turned) = hierarchy.needed(&chosen);

    // MOTION: "Frames: N", "Frame Time: T", then N lines of channel_count values.
    let mut rest = lines.filter(|(_, l)| !l.trim().is_empty()).peekable();
    let (i, frames_line) = rest
        .next()
        .ok_or_else(|| err(motion_at, "MOTION has no \"Frames:\" line (truncated?)"))?;
    let frames = frames_line
        .trim()
        .strip_prefix("Frames:")
        .and_then(|v| v.trim().parse::<usize>().ok())
        .ok_or_else(|| {
            err(
                i + 1,
                format!(
                    "expected \"Frames: N\", found \"{}\"",
                    short(frames_line.trim())
                ),
            )
        })?;
    if frames > MAX_FRAMES {
        return Err(MotionError::new(
            ErrorKind::TooLarge,
            format!(
                "BVH {}: {frames} frames is over the limit of {MAX_FRAMES}",
                super::at_line(i + 1)
            ),
        ));
    }
    let (i, time_line) = rest
        .next()
        .ok_or_else(|| err(i + 1, "no \"Frame Time:\" line (truncated?)"))?;
    let frame_time = time_line
        .trim()
        .strip_prefix("Frame Time:")
        .ok_or_else(|| {
            err(
                i + 1,
                format!(
                    "expected \"Frame Time: T\", found \"{}\"",
                    short(time_line.trim())
                ),
            )
        })
        .and_then(|v| parse_number(v.trim(), i + 1, "Frame Time"))?;
    if frame_time <= 0.0 {
        return Err(err(i + 1, "Frame Time must be above 0"));
    }
    let channel_count = hierarchy.channel_count;
    // Room for what the file can hold: a frame line takes at least two bytes.
    let mut positions = Vec::with_capacity(frames.min(text.len() / 2 + 1) * JOINT_COUNT * 3);
    let mut values = vec![0.0; channel_count];
    let mut rotations = vec![IDENTITY; hierarchy.joints.len()];
    let mut world = vec![[0.0; 3]; hierarchy.joints.len()];
    let mut seen = 0usize;
    let mut last_line = i + 1;
    while let Some((i, line)) = rest.next() {
        crate::interrupt::check();
        seen += 1;
        last_line = i + 1;
        if seen > frames {
            return Err(err(
                i + 1,
                format!("more frame lines than \"Frames: {frames}\" says"),
            ));
        }
        let got = super::numbers::line_values(line, &mut values, i + 1, "channel value", err)?;
        if got < channel_count && rest.peek().is_none() {
            return Err(err(
                i + 1,
                format!(
                    "truncated: frame {seen} has {got} of {channel_count} values and the file ends there"
                ),
            ));
        }
        if got != channel_count {
            return Err(err(
                i + 1,
                format!(
                    "frame {seen} has {got} values, the hierarchy has {channel_count} channels"
                ),
            ));
        }
        hierarchy.pose(&values, (&needed, &turned), &mut rotations, &mut world);
        for &j in &chosen {
            positions.extend(world[j].iter().map(|&v| v as f32));
        }
    }
    if seen < frames {
        return Err(err(
            last_line,
            format!("truncated: \"Frames: {frames}\" but the file ends after {seen} frames"),
        ));
    }
    if seen == 0 {
        return Err(MotionError::text("BVH has no frames"));
    }
    Ok(Clip {
        fps: fps_of_frame_time(frame_time),
        positions,
    })
}

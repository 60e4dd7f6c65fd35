//! BVH: the hierarchy (offsets, channels in any order, End Sites) and the motion, turned into
//! world positions of the canonical joints by forward kinematics.
//!
//! Conventions: a joint's translation is its OFFSET, with any position channels replacing the
//! matching components (the Bandai Namco files carry six channels on every joint, and their
//! position channels repeat the offsets); rotations are about the moving axes in the order the
//! channels list them, so `Zrotation Xrotation Yrotation` is `Rz Rx Ry`; angles in degrees.

use super::joint_map::{parse_overrides, resolve, BVH_CANDIDATES};
use super::rotation::{add, apply, moving_axes, mul, Axis, Mat3, Vec3, IDENTITY};
use super::Clip;
use crate::error::{MotionError, Result};
use crate::method::features::MAX_FRAMES;
use crate::method::skeleton::JOINT_COUNT;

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

/// A parsed BVH file.
#[derive(Clone, Debug)]
pub struct Bvh {
    joints: Vec<Joint>,
    channel_count: usize,
    pub frame_time: f64,
    /// `frames x channel_count`, flat.
    values: Vec<f64>,
}

fn err(line: usize, why: impl std::fmt::Display) -> MotionError {
    MotionError::text(format!("BVH {}: {why}", super::at_line(line)))
}

struct Tokens<'a> {
    items: Vec<(&'a str, usize)>,
    next: usize,
    last_line: usize,
}

impl<'a> Tokens<'a> {
    fn take(&mut self, expecting: &str) -> Result<(&'a str, usize)> {
        match self.items.get(self.next) {
            Some(&(tok, line)) => {
                self.next += 1;
                Ok((tok, line))
            }
            None => Err(err(
                self.last_line,
                format!("file ends where {expecting} was expected (truncated?)"),
            )),
        }
    }

    fn expect(&mut self, word: &str) -> Result<usize> {
        let (tok, line) = self.take(&format!("\"{word}\""))?;
        if tok.eq_ignore_ascii_case(word) {
            Ok(line)
        } else {
            Err(err(line, format!("expected \"{word}\", found \"{tok}\"")))
        }
    }

    fn number(&mut self, what: &str) -> Result<f64> {
        let (tok, line) = self.take(what)?;
        parse_number(tok, line, what)
    }
}

fn parse_number(tok: &str, line: usize, what: &str) -> Result<f64> {
    super::finite_number(tok, line, what, err)
}

fn parse_channel(tok: &str, line: usize) -> Result<Channel> {
    let axis = match tok.chars().next().map(|c| c.to_ascii_uppercase()) {
        Some('X') => Axis::X,
        Some('Y') => Axis::Y,
        Some('Z') => Axis::Z,
        _ => return Err(err(line, format!("unknown channel \"{tok}\""))),
    };
    match tok[1..].to_ascii_lowercase().as_str() {
        "position" => Ok(Channel::Position(axis)),
        "rotation" => Ok(Channel::Rotation(axis)),
        _ => Err(err(line, format!("unknown channel \"{tok}\""))),
    }
}

impl Bvh {
    pub fn parse(text: &str) -> Result<Bvh> {
        let motion_at = text
            .lines()
            .position(|l| l.trim().eq_ignore_ascii_case("MOTION"));
        let lines: Vec<&str> = text.lines().collect();
        let hierarchy_end = motion_at.unwrap_or(lines.len());
        let mut items = Vec::new();
        for (i, line) in lines[..hierarchy_end].iter().enumerate() {
            for tok in line.split_whitespace() {
                items.push((tok, i + 1));
            }
        }
        let mut tokens = Tokens {
            items,
            next: 0,
            last_line: hierarchy_end.max(1),
        };
        tokens.expect("HIERARCHY")?;
        let mut joints: Vec<Joint> = Vec::new();
        let mut channel_count = 0usize;
        // Stack of open braces: Some(joint) for a joint, None for an End Site.
        let mut stack: Vec<Option<usize>> = Vec::new();
        let (first, line) = tokens.take("ROOT")?;
        if !first.eq_ignore_ascii_case("ROOT") {
            return Err(err(line, format!("expected ROOT, found \"{first}\"")));
        }
        let (name, _) = tokens.take("the root's name")?;
        // The block about to open: name, parent, and whether it is an End Site.
        let mut pending: Option<(String, Option<usize>, bool)> =
            Some((name.to_string(), None, false));
        loop {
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
                            format!("expected CHANNELS for joint \"{name}\", found \"{tok}\""),
                        ));
                    }
                    let (count, line) = tokens.take("the channel count")?;
                    let count: usize = count.parse().ok().filter(|&c| c <= 6).ok_or_else(|| {
                        err(line, format!("channel count \"{count}\" is not 0..6"))
                    })?;
                    let mut channels = Vec::with_capacity(count);
                    for _ in 0..count {
                        let (tok, line) = tokens.take("a channel name")?;
                        channels.push(parse_channel(tok, line)?);
                    }
                    if joints.iter().any(|j| j.name.eq_ignore_ascii_case(&name)) {
                        return Err(err(line, format!("joint \"{name}\" is defined twice")));
                    }
                    joints.push(Joint {
                        name,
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
            let parent = *stack.last().unwrap();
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
                    pending = Some((name.to_string(), Some(parent), false));
                }
                "END" => {
                    tokens.expect("Site")?;
                    pending = Some((String::new(), parent, true));
                }
                _ => {
                    return Err(err(
                        line,
                        format!("expected JOINT, End Site or }}, found \"{tok}\""),
                    ))
                }
            }
        }
        if let Some(&(tok, line)) = tokens.items.get(tokens.next) {
            return Err(err(
                line,
                format!("unexpected \"{tok}\" after the hierarchy"),
            ));
        }
        let Some(motion_at) = motion_at else {
            return Err(err(lines.len(), "no MOTION section (truncated?)"));
        };

        // MOTION: "Frames: N", "Frame Time: T", then N lines of channel_count values.
        let mut rest = lines
            .iter()
            .enumerate()
            .skip(motion_at + 1)
            .filter(|(_, l)| !l.trim().is_empty());
        let (i, frames_line) = rest
            .next()
            .ok_or_else(|| err(motion_at + 1, "MOTION has no \"Frames:\" line (truncated?)"))?;
        let frames = frames_line
            .trim()
            .strip_prefix("Frames:")
            .and_then(|v| v.trim().parse::<usize>().ok())
            .ok_or_else(|| {
                err(
                    i + 1,
                    format!("expected \"Frames: N\", found \"{}\"", frames_line.trim()),
                )
            })?;
        if frames > MAX_FRAMES {
            return Err(err(
                i + 1,
                format!("{frames} frames is over the limit of {MAX_FRAMES}"),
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
                    format!("expected \"Frame Time: T\", found \"{}\"", time_line.trim()),
                )
            })
            .and_then(|v| parse_number(v.trim(), i + 1, "Frame Time"))?;
        if frame_time <= 0.0 {
            return Err(err(i + 1, "Frame Time must be above 0"));
        }
        let mut values = Vec::with_capacity(frames * channel_count);
        let mut seen = 0usize;
        let mut last_line = i + 1;
        let mut rest = rest.peekable();
        while let Some((i, line)) = rest.next() {
            seen += 1;
            last_line = i + 1;
            if seen > frames {
                return Err(err(
                    i + 1,
                    format!("more frame lines than \"Frames: {frames}\" says"),
                ));
            }
            let before = values.len();
            for tok in line.split_whitespace() {
                values.push(parse_number(tok, i + 1, "channel value")?);
            }
            let got = values.len() - before;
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
        }
        if seen < frames {
            return Err(err(
                last_line,
                format!("truncated: \"Frames: {frames}\" but the file ends after {seen} frames"),
            ));
        }
        Ok(Bvh {
            joints,
            channel_count,
            frame_time,
            values,
        })
    }

    pub fn frames(&self) -> usize {
        self.values
            .len()
            .checked_div(self.channel_count)
            .unwrap_or(0)
    }

    pub fn joint_names(&self) -> Vec<String> {
        self.joints.iter().map(|j| j.name.clone()).collect()
    }

    /// World positions of every joint in one frame.
    fn world_positions(&self, frame: usize) -> Vec<Vec3> {
        let line = &self.values[frame * self.channel_count..(frame + 1) * self.channel_count];
        let mut rotations: Vec<Mat3> = Vec::with_capacity(self.joints.len());
        let mut positions: Vec<Vec3> = Vec::with_capacity(self.joints.len());
        let mut turns = Vec::with_capacity(3);
        for joint in &self.joints {
            let mut translation = joint.offset;
            turns.clear();
            for (k, channel) in joint.channels.iter().enumerate() {
                let v = line[joint.first_channel + k];
                match *channel {
                    Channel::Position(axis) => translation[axis as usize] = v,
                    Channel::Rotation(axis) => turns.push((axis, v)),
                }
            }
            let local = moving_axes(&turns);
            let (parent_rotation, parent_position) = match joint.parent {
                Some(p) => (rotations[p], positions[p]),
                None => (IDENTITY, [0.0; 3]),
            };
            positions.push(add(parent_position, apply(&parent_rotation, translation)));
            rotations.push(mul(&parent_rotation, &local));
        }
        positions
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
pub fn import(text: &str, joint_map: Option<&serde_json::Value>) -> Result<Clip> {
    let overrides = parse_overrides(joint_map)?;
    let bvh = Bvh::parse(text)?;
    let chosen = resolve(&bvh.joint_names(), &BVH_CANDIDATES, &overrides, "BVH rig")?;
    let frames = bvh.frames();
    if frames == 0 {
        return Err(MotionError::text("BVH has no frames"));
    }
    let mut positions = Vec::with_capacity(frames * JOINT_COUNT * 3);
    for t in 0..frames {
        let world = bvh.world_positions(t);
        for &i in &chosen {
            positions.extend(world[i].iter().map(|&v| v as f32));
        }
    }
    Ok(Clip {
        fps: fps_of_frame_time(bvh.frame_time),
        positions,
    })
}

//! glTF 2.0 (binary `.glb`, or `.gltf` JSON with its buffers embedded as `data:` URIs): a node
//! hierarchy whose animations move the rig's joints, sampled at a frame rate and turned into world
//! positions of the canonical joints by forward kinematics. glTF is in metres with Y up, as a
//! `motion_clip` is, so positions come out as the file holds them.
//!
//! Parsing is the `gltf` crate's (JSON and GLB containers, validation of references); what it
//! reads is bounded here before anything is allocated from it: the file's size, its nodes, the
//! frames a sampling gives, and every keyframe accessor is read through the crate's checked views.

use gltf::animation::util::ReadOutputs;
use gltf::animation::{Interpolation, Property};

use super::joint_map::{parse_overrides, resolve_rig};
use super::rotation::Vec3;
use super::Clip;
use crate::error::{short, ErrorKind, MotionError, Result};
use crate::limits::{check_file_size, MAX_FPS, MAX_FRAMES, MAX_RIG_JOINTS};
use crate::method::coding::skeleton::VALUES_PER_FRAME;

fn err(why: impl std::fmt::Display) -> MotionError {
    MotionError::text(format!("glTF: {why}"))
}

/// A rotation as a unit quaternion `[x, y, z, w]`, glTF's order.
type Quat = [f64; 4];

/// A node's local transform.
#[derive(Clone, Copy, Debug)]
struct Trs {
    t: Vec3,
    r: Quat,
    s: Vec3,
}

/// An affine map: a 3x3 linear part (rows) and a translation.
#[derive(Clone, Copy, Debug)]
struct Affine {
    m: [[f64; 3]; 3],
    t: Vec3,
}

impl Affine {
    const IDENTITY: Affine = Affine {
        m: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0; 3],
    };

    /// `T * R * S`, glTF's order.
    fn of(trs: &Trs) -> Affine {
        let [x, y, z, w] = trs.r;
        let r = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - z * w),
                2.0 * (x * z + y * w),
            ],
            [
                2.0 * (x * y + z * w),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - x * w),
            ],
            [
                2.0 * (x * z - y * w),
                2.0 * (y * z + x * w),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        let mut m = r;
        for row in &mut m {
            for (c, v) in row.iter_mut().enumerate() {
                *v *= trs.s[c];
            }
        }
        Affine { m, t: trs.t }
    }

    /// `self` after `inner`: a point goes through `inner` first.
    fn then(&self, inner: &Affine) -> Affine {
        let mut m = [[0.0; 3]; 3];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| self.m[i][k] * inner.m[k][j]).sum();
            }
        }
        Affine {
            m,
            t: self.apply(inner.t),
        }
    }

    fn apply(&self, p: Vec3) -> Vec3 {
        let mut out = self.t;
        for (i, o) in out.iter_mut().enumerate() {
            *o += (0..3).map(|k| self.m[i][k] * p[k]).sum::<f64>();
        }
        out
    }
}

/// One animated property of one node: its keyframe times and values (4 values a key for
/// rotations, 3 otherwise; three times as many for cubic splines: in-tangent, value, out-tangent).
struct Channel {
    node: usize,
    property: Property,
    interpolation: Interpolation,
    times: Vec<f32>,
    values: Vec<f64>,
}

impl Channel {
    fn width(&self) -> usize {
        if self.property == Property::Rotation {
            4
        } else {
            3
        }
    }

    /// The value at time `t` (clamped to the keys' range), into `out`; `key` is where the search
    /// starts and is left at the key before `t`, so that a sampling forward in time costs O(1).
    fn sample(&self, t: f32, key: &mut usize, out: &mut [f64]) {
        let w = self.width();
        let n = self.times.len();
        let cubic = self.interpolation == Interpolation::CubicSpline;
        let value = |k: usize| {
            let at = if cubic { (3 * k + 1) * w } else { k * w };
            &self.values[at..at + w]
        };
        if t <= self.times[0] || n == 1 {
            out.copy_from_slice(value(0));
            return;
        }
        if t >= self.times[n - 1] {
            out.copy_from_slice(value(n - 1));
            return;
        }
        if self.times[*key] > t {
            *key = 0;
        }
        while *key + 1 < n && self.times[*key + 1] <= t {
            *key += 1;
        }
        let k = *key;
        let (t0, t1) = (self.times[k] as f64, self.times[k + 1] as f64);
        let dt = t1 - t0;
        let s = if dt > 0.0 {
            ((t as f64 - t0) / dt).clamp(0.0, 1.0)
        } else {
            0.0
        };
        match self.interpolation {
            Interpolation::Step => out.copy_from_slice(value(k)),
            Interpolation::Linear if w == 4 => slerp(value(k), value(k + 1), s, out),
            Interpolation::Linear => {
                for (i, o) in out.iter_mut().enumerate() {
                    *o = value(k)[i] * (1.0 - s) + value(k + 1)[i] * s;
                }
            }
            Interpolation::CubicSpline => {
                let out_tangent = &self.values[(3 * k + 2) * w..(3 * k + 3) * w];
                let in_tangent = &self.values[(3 * (k + 1)) * w..(3 * (k + 1) + 1) * w];
                let (s2, s3) = (s * s, s * s * s);
                for (i, o) in out.iter_mut().enumerate() {
                    *o = (2.0 * s3 - 3.0 * s2 + 1.0) * value(k)[i]
                        + (s3 - 2.0 * s2 + s) * dt * out_tangent[i]
                        + (-2.0 * s3 + 3.0 * s2) * value(k + 1)[i]
                        + (s3 - s2) * dt * in_tangent[i];
                }
                if w == 4 {
                    normalise(out);
                }
            }
        }
    }
}

/// Spherical interpolation between unit quaternions along the shorter arc.
fn slerp(a: &[f64], b: &[f64], s: f64, out: &mut [f64]) {
    let mut dot: f64 = (0..4).map(|i| a[i] * b[i]).sum();
    let sign = if dot < 0.0 { -1.0 } else { 1.0 };
    dot *= sign;
    let (wa, wb) = if dot > 0.9995 {
        (1.0 - s, s)
    } else {
        let theta = dot.clamp(-1.0, 1.0).acos();
        let sin = theta.sin();
        (((1.0 - s) * theta).sin() / sin, (s * theta).sin() / sin)
    };
    for i in 0..4 {
        out[i] = wa * a[i] + wb * sign * b[i];
    }
    normalise(out);
}

fn normalise(q: &mut [f64]) {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if n > 0.0 && n.is_finite() {
        q.iter_mut().for_each(|v| *v /= n);
    } else {
        q.copy_from_slice(&[0.0, 0.0, 0.0, 1.0]);
    }
}

/// The file's buffers: the GLB's binary chunk, or `data:` URIs decoded.
fn buffers(doc: &gltf::Gltf) -> Result<Vec<Vec<u8>>> {
    let mut out = Vec::new();
    for buffer in doc.buffers() {
        out.push(match buffer.source() {
            gltf::buffer::Source::Bin => doc
                .blob
                .clone()
                .ok_or_else(|| err("a buffer refers to the binary chunk, which the file lacks"))?,
            gltf::buffer::Source::Uri(uri) => data_uri(uri)?,
        });
    }
    Ok(out)
}

/// The bytes of a `data:...;base64,` URI. Files beside the document are not read: the server
/// imports one value, so external buffers must be embedded (a `.glb`, or `.gltf` with data URIs).
fn data_uri(uri: &str) -> Result<Vec<u8>> {
    let Some(rest) = uri.strip_prefix("data:") else {
        return Err(MotionError::invalid(format!(
            "glTF: the buffer \"{}\" is a separate file, which the server cannot read",
            short(uri)
        ))
        .with_hint("Export a .glb, or a .gltf with its buffers embedded."));
    };
    let Some((_, encoded)) = rest.split_once(";base64,") else {
        return Err(err("a data URI buffer that is not base64"));
    };
    base64(encoded.as_bytes()).ok_or_else(|| err("a data URI buffer that is not valid base64"))
}

/// Standard base64 (padding optional); `None` on any other byte.
fn base64(text: &[u8]) -> Option<Vec<u8>> {
    let digit = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    };
    let text = text
        .strip_suffix(b"==")
        .or_else(|| text.strip_suffix(b"="))
        .unwrap_or(text);
    let mut out = Vec::with_capacity(text.len() / 4 * 3 + 3);
    for (i, chunk) in text.chunks(4).enumerate() {
        crate::interrupt::check_every(i);
        let mut v = 0u32;
        for &c in chunk {
            v = (v << 6) | digit(c)?;
        }
        match chunk.len() {
            4 => out.extend_from_slice(&[(v >> 16) as u8, (v >> 8) as u8, v as u8]),
            3 => out.extend_from_slice(&[(v >> 10) as u8, (v >> 2) as u8]),
            2 => out.push((v >> 4) as u8),
            _ => return None,
        }
    }
    Some(out)
}

/// A parsed file: the document and its buffers.
struct File {
    doc: gltf::Gltf,
    buffers: Vec<Vec<u8>>,
}

fn open(data: &[u8]) -> Result<File> {
    check_file_size("glTF", data)?;
    let doc = gltf::Gltf::from_slice(data).map_err(|e| err(short(&e.to_string())))?;
    let nodes = doc.nodes().len();
    if nodes > MAX_RIG_JOINTS {
        return Err(MotionError::new(
            ErrorKind::TooLarge,
            format!("glTF: {nodes} nodes is over the limit of {MAX_RIG_JOINTS}"),
        ));
    }
    check_animations(doc.as_json())?;
    let buffers = buffers(&doc)?;
    Ok(File { doc, buffers })
}

/// What the `gltf` crate's validation leaves to its readers, which would panic on it: every
/// channel's target node and property, its keyframe accessors' types (times are `SCALAR` floats;
/// translations and scales `VEC3` floats; rotations `VEC4` floats or normalised integers, as the
/// specification allows; sparse accessors are not read), and every sampler's interpolation.
fn check_animations(root: &gltf::json::Root) -> Result<()> {
    use gltf::json::accessor::{ComponentType, Type};
    use gltf::json::animation::Property as Path;
    use gltf::json::validation::Checked;
    let accessor_is = |index: usize, ty: Type, components: &[ComponentType]| {
        root.accessors.get(index).is_some_and(|a| {
            a.sparse.is_none()
                && a.type_ == Checked::Valid(ty)
                && matches!(a.component_type, Checked::Valid(c) if components.contains(&c.0))
        })
    };
    for (a, animation) in root.animations.iter().enumerate() {
        for (c, channel) in animation.channels.iter().enumerate() {
            let bad = |why: &str| err(format!("animation {a}, channel {c}: {why}"));
            let Some(sampler) = animation.samplers.get(channel.sampler.value()) else {
                return Err(bad("its sampler is not in the file"));
            };
            if channel.target.node.value() >= root.nodes.len() {
                return Err(bad("its node is not in the file"));
            }
            let float = [ComponentType::F32];
            let output_ok = match channel.target.path {
                Checked::Valid(Path::Translation) | Checked::Valid(Path::Scale) => {
                    accessor_is(sampler.output.value(), Type::Vec3, &float)
                }
                Checked::Valid(Path::Rotation) => accessor_is(
                    sampler.output.value(),
                    Type::Vec4,
                    &[
                        ComponentType::F32,
                        ComponentType::I8,
                        ComponentType::U8,
                        ComponentType::I16,
                        ComponentType::U16,
                    ],
                ),
                // Morph target weights are not read.
                Checked::Valid(Path::MorphTargetWeights) => true,
                Checked::Invalid => return Err(bad("it animates an unknown property")),
            };
            if !output_ok || !accessor_is(sampler.input.value(), Type::Scalar, &float) {
                return Err(bad("its keyframes are not of the types glTF gives them"));
            }
        }
        if animation
            .samplers
            .iter()
            .any(|s| matches!(s.interpolation, Checked::Invalid))
        {
            return Err(err(format!("animation {a}: an unknown interpolation")));
        }
    }
    Ok(())
}

/// The name a take goes by: the animation's name, or `animation N` (from 0) where it has none.
fn take_name(animation: &gltf::Animation) -> String {
    animation
        .name()
        .map(str::to_string)
        .unwrap_or_else(|| format!("animation {}", animation.index()))
}

/// The file's animations as `(name, start seconds, end seconds)`.
pub fn takes(data: &[u8]) -> Result<Vec<(String, f64, f64)>> {
    let file = open(data)?;
    let mut out = Vec::new();
    for animation in file.doc.animations() {
        let channels = channels(&file, &animation)?;
        let (start, end) = time_range(&channels);
        out.push((take_name(&animation), start as f64, end as f64));
    }
    Ok(out)
}

/// The translation, rotation and scale channels of `animation`, read and checked.
fn channels(file: &File, animation: &gltf::Animation) -> Result<Vec<Channel>> {
    let mut out = Vec::new();
    for (i, channel) in animation.channels().enumerate() {
        crate::interrupt::check();
        let property = channel.target().property();
        if property == Property::MorphTargetWeights {
            continue;
        }
        let reader = channel.reader(|b| file.buffers.get(b.index()).map(Vec::as_slice));
        let bad = || {
            err(format!(
                "animation channel {i} has keyframes the buffers do not hold"
            ))
        };
        let times: Vec<f32> = reader.read_inputs().ok_or_else(bad)?.collect();
        let mut values = Vec::new();
        match reader.read_outputs().ok_or_else(bad)? {
            ReadOutputs::Translations(it) => it.for_each(|v| values.extend(v.map(f64::from))),
            ReadOutputs::Scales(it) => it.for_each(|v| values.extend(v.map(f64::from))),
            ReadOutputs::Rotations(it) => {
                it.into_f32().for_each(|v| values.extend(v.map(f64::from)))
            }
            ReadOutputs::MorphTargetWeights(_) => continue,
        }
        let interpolation = channel.sampler().interpolation();
        let width = if property == Property::Rotation { 4 } else { 3 };
        let per_key = width
            * if interpolation == Interpolation::CubicSpline {
                3
            } else {
                1
            };
        if times.is_empty()
            || values.len() != times.len() * per_key
            || times.iter().any(|t| !t.is_finite())
            || values.iter().any(|v| !v.is_finite())
            || times.windows(2).any(|w| w[1] < w[0])
        {
            return Err(err(format!(
                "animation channel {i}: its keyframes are not finite, ordered values, one per time"
            )));
        }
        out.push(Channel {
            node: channel.target().node().index(),
            property,
            interpolation,
            times,
            values,
        });
    }
    Ok(out)
}

fn time_range(channels: &[Channel]) -> (f32, f32) {
    let start = channels
        .iter()
        .map(|c| c.times[0])
        .fold(f32::INFINITY, f32::min);
    let end = channels
        .iter()
        .map(|c| c.times[c.times.len() - 1])
        .fold(f32::NEG_INFINITY, f32::max);
    if start.is_finite() {
        (start, end)
    } else {
        (0.0, 0.0)
    }
}

/// The frame rate the keyframes were sampled at: glTF records none, so the median step of the
/// channel with the most keys, snapped to a whole number as a BVH's frame time is.
fn keyframe_rate(channels: &[Channel]) -> Option<f32> {
    let densest = channels.iter().max_by_key(|c| c.times.len())?;
    let mut steps: Vec<f32> = densest
        .times
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if steps.is_empty() {
        return None;
    }
    steps.sort_by(f32::total_cmp);
    Some(super::bvh::fps_of_frame_time(steps[steps.len() / 2] as f64))
}

/// Imports one animation of a glTF file (`take` names it; without a name, the first), sampled at
/// `fps` (without one, the rate of its keyframes): world positions of the canonical joints, in
/// metres, Y up.
pub fn import(
    data: &[u8],
    joint_map: Option<&serde_json::Value>,
    take: Option<&str>,
    fps: Option<f32>,
) -> Result<Clip> {
    let file = open(data)?;
    let overrides = parse_overrides(joint_map)?;
    let node_count = file.doc.nodes().len();
    let names: Vec<String> = file
        .doc
        .nodes()
        .map(|n| n.name().unwrap_or("").to_string())
        .collect();
    let chosen = resolve_rig(&names, None, &overrides, "glTF rig")?;

    let animations: Vec<gltf::Animation> = file.doc.animations().collect();
    let animation = match take {
        Some(name) => animations
            .iter()
            .find(|a| take_name(a) == name)
            .ok_or_else(|| {
                MotionError::new(
                    ErrorKind::UndefinedObject,
                    format!("glTF: the file has no animation \"{}\"", short(name)),
                )
                .with_hint(format!(
                    "Its animations: {}.",
                    animations
                        .iter()
                        .map(take_name)
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?,
        None => animations
            .first()
            .ok_or_else(|| MotionError::invalid("glTF: the file has no animation"))?,
    };
    let channels = channels(&file, animation)?;

    // Parents, and an order that visits every parent before its children.
    let mut parent = vec![None; node_count];
    for node in file.doc.nodes() {
        for child in node.children() {
            if parent[child.index()].is_some() || child.index() == node.index() {
                return Err(err(format!(
                    "node {} has more than one parent",
                    child.index()
                )));
            }
            parent[child.index()] = Some(node.index());
        }
    }
    let needed = super::with_ancestors(node_count, &chosen, |j| parent[j]);
    let mut depth = vec![0usize; node_count];
    for (j, d) in depth.iter_mut().enumerate() {
        let mut at = parent[j];
        while let Some(p) = at {
            *d += 1;
            if *d > node_count {
                return Err(err("the node hierarchy has a cycle"));
            }
            at = parent[p];
        }
    }
    let mut order: Vec<usize> = (0..node_count).filter(|&j| needed[j]).collect();
    order.sort_by_key(|&j| depth[j]);

    let (start, end) = time_range(&channels);
    let fps = match fps {
        Some(f) => f,
        None => keyframe_rate(&channels).ok_or_else(|| {
            MotionError::invalid("glTF: the animation has one key a channel, so no frame rate")
                .with_hint("Give the rate to sample at with fps => ...")
        })?,
    };
    if !(fps > 0.0 && fps <= MAX_FPS) {
        return Err(MotionError::invalid(format!(
            "glTF: a frame rate of {fps} is outside (0, {MAX_FPS}]"
        )));
    }
    let frames = ((end - start) as f64 * fps as f64 + 0.5).floor() + 1.0;
    if frames > MAX_FRAMES as f64 {
        return Err(MotionError::new(
            ErrorKind::TooLarge,
            format!("glTF: {frames} frames at {fps} fps is over the limit of {MAX_FRAMES}"),
        ));
    }
    let frames = frames as usize;

    // Each node's local transform, its rest pose until a channel moves it.
    let mut local: Vec<Trs> = file
        .doc
        .nodes()
        .map(|n| {
            let (t, r, s) = n.transform().decomposed();
            Trs {
                t: t.map(f64::from),
                r: r.map(f64::from),
                s: s.map(f64::from),
            }
        })
        .collect();
    let moving: Vec<&Channel> = channels.iter().filter(|c| needed[c.node]).collect();
    let mut keys = vec![0usize; moving.len()];
    let mut world = vec![Affine::IDENTITY; node_count];
    let mut positions = Vec::with_capacity(frames * VALUES_PER_FRAME);
    for f in 0..frames {
        crate::interrupt::check_every(f);
        let t = start + (f as f64 / fps as f64) as f32;
        for (c, key) in moving.iter().zip(keys.iter_mut()) {
            let trs = &mut local[c.node];
            match c.property {
                Property::Translation => c.sample(t, key, &mut trs.t),
                Property::Rotation => c.sample(t, key, &mut trs.r),
                Property::Scale => c.sample(t, key, &mut trs.s),
                Property::MorphTargetWeights => {}
            }
        }
        for &j in &order {
            let here = Affine::of(&local[j]);
            world[j] = match parent[j] {
                Some(p) => world[p].then(&here),
                None => here,
            };
        }
        for &j in &chosen {
            positions.extend(world[j].t.map(|v| v as f32));
        }
    }
    if positions.iter().any(|v| !v.is_finite()) {
        return Err(err("the animation places a joint at a non-finite position"));
    }
    Ok(Clip { fps, positions })
}

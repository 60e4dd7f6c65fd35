//! FBX (binary and ASCII, every version the studios' tools write), read by ufbx: the file is
//! converted to metres with Y up as it loads, each of its takes (animation stacks) is evaluated
//! at the file's frame rate, and the canonical joints are posed by composing the evaluated local
//! transforms of the rig's nodes down from the scene's root.
//!
//! ufbx parses in C inside the backend: what it may allocate is capped (`MEMORY_PER_FILE_BYTE`),
//! it loads no other file, and a pending cancel stops it at its next progress report. A binary
//! file's compressed arrays are inflated before it reads them (`fbx_arrays`), within the same cap.
//!
//! A node that its take moves only through its translation, rotation and scaling curves is posed
//! by sampling those curves from frame to frame (`Sampled`), where that gives ufbx's own pose;
//! any other node by ufbx's evaluation of its properties at each frame.

use super::bvh::fps_of_frame_time;
use super::joint_map::{parse_overrides, resolve_rig};
use super::Clip;
use crate::error::{short, ErrorKind, MotionError, Result};
use crate::limits::{check_file_size, MAX_FPS, MAX_FRAMES, MAX_RIG_JOINTS};
use crate::method::coding::skeleton::VALUES_PER_FRAME;

/// What ufbx may allocate a byte of file, on top of `MEMORY_BASE`: its scene of a file takes a
/// few times the file's size, so 32 leaves room for any real file (the tests' 10,000-frame take
/// of 11 MB loads within it) without letting a small hostile file claim gigabytes.
const MEMORY_PER_FILE_BYTE: usize = 32;
/// The allowance every file has, for ufbx's fixed tables: 64 MiB.
const MEMORY_BASE: usize = 64 << 20;

fn err(why: impl std::fmt::Display) -> MotionError {
    MotionError::text(format!("FBX: {why}"))
}

/// How an import reads a file and poses its nodes: `Reading::FAST` is what `import` does;
/// `Reading::UFBX` leaves both to ufbx, as 0.8.0 did (what the tests and `bench/import.rs`
/// compare with).
#[derive(Clone, Copy, Debug)]
pub struct Reading {
    /// Inflate a binary file's arrays before ufbx reads it (`fbx_arrays`).
    pub inflate_first: bool,
    /// Pose the nodes that allow it by sampling their curves (`Sampled`).
    pub sample_curves: bool,
}

impl Reading {
    pub const FAST: Reading = Reading {
        inflate_first: true,
        sample_curves: true,
    };
    pub const UFBX: Reading = Reading {
        inflate_first: false,
        sample_curves: false,
    };
}

/// Loads `data` as a scene in metres, Y up, right-handed, without geometry.
fn load(data: &[u8], reading: Reading) -> Result<ufbx::SceneRoot> {
    check_file_size("FBX", data)?;
    let limit = MEMORY_BASE.saturating_add(data.len().saturating_mul(MEMORY_PER_FILE_BYTE));
    let allocator = || ufbx::AllocatorOpts {
        memory_limit: limit,
        ..Default::default()
    };
    let mut cancelled = false;
    let mut progress = |_: &ufbx::Progress| {
        if crate::interrupt::pending() {
            cancelled = true;
            ufbx::ProgressResult::Cancel
        } else {
            ufbx::ProgressResult::Continue
        }
    };
    let opts = ufbx::LoadOpts {
        temp_allocator: allocator(),
        result_allocator: allocator(),
        ignore_geometry: true,
        ignore_embedded: true,
        load_external_files: false,
        target_axes: ufbx::CoordinateAxes::right_handed_y_up(),
        target_unit_meters: 1.0,
        inherit_mode_handling: ufbx::InheritModeHandling::Compensate,
        progress_cb: ufbx::ProgressCb::Mut(&mut progress),
        progress_interval_hint: 1 << 20,
        ..Default::default()
    };
    // Blender's and most tools' key arrays inflate faster here than in ufbx (`fbx_arrays`).
    let plain = reading
        .inflate_first
        .then(|| super::fbx_arrays::inflated(data, limit))
        .flatten();
    let scene = ufbx::load_memory(plain.as_deref().unwrap_or(data), opts);
    if cancelled {
        // The cancel that stopped the loader ends the statement here.
        crate::interrupt::check();
    }
    let scene = scene.map_err(|e| match e.type_ {
        ufbx::ErrorType::MemoryLimit | ufbx::ErrorType::AllocationLimit => MotionError::new(
            ErrorKind::TooLarge,
            format!("FBX: the file needs more than {limit} bytes of memory to read"),
        ),
        _ => err(short(&e.description)),
    })?;
    if scene.nodes.len() <= 1 {
        // ufbx reads what it can of a damaged file: one with no node but the root is no scene.
        return Err(err("the file holds no nodes (is it an FBX scene?)"));
    }
    if scene.nodes.len() > MAX_RIG_JOINTS {
        return Err(MotionError::new(
            ErrorKind::TooLarge,
            format!(
                "FBX: {} nodes is over the limit of {MAX_RIG_JOINTS}",
                scene.nodes.len()
            ),
        ));
    }
    Ok(scene)
}

/// The file's takes as `(name, start seconds, end seconds)`.
pub fn takes(data: &[u8]) -> Result<Vec<(String, f64, f64)>> {
    let scene = load(data, Reading::FAST)?;
    Ok(scene
        .anim_stacks
        .iter()
        .map(|s| (s.element.name.to_string(), s.time_begin, s.time_end))
        .collect())
}

/// Imports one take of an FBX file (`take` names it; without a name, the take the file has
/// current): world positions of the canonical joints in metres, Y up, at the file's frame rate.
pub fn import(
    data: &[u8],
    joint_map: Option<&serde_json::Value>,
    take: Option<&str>,
) -> Result<Clip> {
    import_reading(data, joint_map, take, Reading::FAST)
}

/// `import`, reading the file and posing its nodes as `reading` says.
pub fn import_reading(
    data: &[u8],
    joint_map: Option<&serde_json::Value>,
    take: Option<&str>,
    reading: Reading,
) -> Result<Clip> {
    let scene = load(data, reading)?;
    let overrides = parse_overrides(joint_map)?;
    let names: Vec<String> = scene
        .nodes
        .iter()
        .map(|n| n.element.name.to_string())
        .collect();
    let chosen = resolve_rig(&names, None, &overrides, "FBX rig")?;

    let (anim, begin, end) = match take {
        Some(name) => {
            let stack = scene
                .anim_stacks
                .iter()
                .find(|s| &*s.element.name == name)
                .ok_or_else(|| {
                    MotionError::new(
                        ErrorKind::UndefinedObject,
                        format!("FBX: the file has no take \"{}\"", short(name)),
                    )
                    .with_hint(format!(
                        "Its takes: {}.",
                        scene
                            .anim_stacks
                            .iter()
                            .map(|s| s.element.name.to_string())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ))
                })?;
            (&*stack.anim, stack.time_begin, stack.time_end)
        }
        None => (&*scene.anim, scene.anim.time_begin, scene.anim.time_end),
    };
    // The file's rate, snapped to a whole number as a BVH's is (Blender writes 30.00003).
    let fps = scene.settings.frames_per_second;
    if !(fps > 0.0 && fps <= MAX_FPS as f64) {
        return Err(MotionError::invalid(format!(
            "FBX: the file's frame rate {fps} is outside (0, {MAX_FPS}]"
        )));
    }
    if !(begin.is_finite() && end.is_finite() && end >= begin) {
        return Err(err("the take's time range is not a range"));
    }
    let fps = fps_of_frame_time(1.0 / fps) as f64;
    let frames = ((end - begin) * fps + 0.5).floor() + 1.0;
    if frames > MAX_FRAMES as f64 {
        return Err(MotionError::new(
            ErrorKind::TooLarge,
            format!("FBX: {frames} frames at {fps} fps is over the limit of {MAX_FRAMES}"),
        ));
    }
    let frames = frames as usize;

    // The nodes to pose, parents before children (ufbx's depth of each).
    let index = |n: &ufbx::Node| n.element.typed_id as usize;
    let parent: Vec<Option<usize>> = scene
        .nodes
        .iter()
        .map(|n| n.parent.as_ref().map(|p| index(p)))
        .collect();
    if parent.iter().flatten().any(|&p| p >= scene.nodes.len()) {
        return Err(err("a node's parent is not among the file's nodes"));
    }
    let needed = super::with_ancestors(scene.nodes.len(), &chosen, |j| parent[j]);
    let mut order: Vec<usize> = (0..scene.nodes.len()).filter(|&j| needed[j]).collect();
    order.sort_by_key(|&j| scene.nodes[j].node_depth);

    // Each node posed by sampling its own curves where that gives what ufbx's evaluation gives
    // (checked on the node), by ufbx's evaluation of the node's properties otherwise.
    let mut posers: Vec<Option<Sampled>> = order
        .iter()
        .map(|&j| {
            let node = &scene.nodes[j];
            (reading.sample_curves && !node.is_root)
                .then(|| Sampled::new(anim, node, begin, end))
                .flatten()
        })
        .collect();
    // Frames are posed a block at a time, node by node: each curve's keys are then read in
    // order for a block's frames rather than one key of every curve for each frame. A node's
    // world matrices of the block are at its place in `order`.
    let mut slot = vec![usize::MAX; scene.nodes.len()];
    for (k, &j) in order.iter().enumerate() {
        slot[j] = k;
    }
    let mut world = vec![ufbx::Matrix::default(); order.len() * FRAME_BLOCK];
    let mut values = vec![[0.0; 9]; FRAME_BLOCK];
    let mut times = Vec::with_capacity(FRAME_BLOCK);
    let mut positions = Vec::with_capacity(frames * VALUES_PER_FRAME);
    for first in (0..frames).step_by(FRAME_BLOCK) {
        let block = FRAME_BLOCK.min(frames - first);
        times.clear();
        times.extend((first..first + block).map(|f| begin + f as f64 / fps));
        for (k, (&j, poser)) in order.iter().zip(&mut posers).enumerate() {
            crate::interrupt::check();
            let node = &scene.nodes[j];
            if let Some(sampled) = poser {
                sampled.sample(&times, &mut values);
            }
            for (i, &t) in times.iter().enumerate() {
                world[k * FRAME_BLOCK + i] = if node.is_root {
                    // The root carries the conversion to metres and Y up, and is never animated.
                    node.node_to_world
                } else {
                    let local = ufbx::transform_to_matrix(&match poser {
                        Some(sampled) => sampled.compose(&values[i]),
                        None => ufbx::evaluate_transform(anim, node, t),
                    });
                    // A parent comes before its children in `order`: its slot is filled.
                    match parent[j] {
                        Some(p) => ufbx::matrix_mul(&world[slot[p] * FRAME_BLOCK + i], &local),
                        None => local,
                    }
                };
            }
        }
        for i in 0..block {
            for &j in &chosen {
                let m = &world[slot[j] * FRAME_BLOCK + i];
                positions.extend([m.m03 as f32, m.m13 as f32, m.m23 as f32]);
            }
        }
    }
    if positions.iter().any(|v| !v.is_finite()) {
        return Err(err("the take places a joint at a non-finite position"));
    }
    Ok(Clip {
        fps: fps as f32,
        positions,
    })
}

/// Frames posed together (a block's world matrices take 96 bytes a frame and node posed: 24 kB
/// a node).
const FRAME_BLOCK: usize = 256;

/// The FBX properties a node's local transform is made of that a take animates here.
const ANIMATED: [&str; 3] = ["Lcl Translation", "Lcl Rotation", "Lcl Scaling"];
/// How far, relative to the entry's size (or absolutely below 1), an entry of the sampled local
/// matrix may lie from ufbx's own at the checked times: both compute the same operations in the
/// same order, so they agree to rounding; anything more means a case the sampling does not cover.
const SAMPLED_TOLERANCE: f64 = 1e-9;

/// One curve of a take sampled at increasing times: the key reached is kept from one sample to
/// the next, so a take's frames cost a step each rather than a search each.
struct Channel<'a> {
    curve: Option<&'a ufbx::AnimCurve>,
    /// The value without a curve (or a curve without keys).
    default: f64,
    /// The first key after the last time sampled.
    next: usize,
}

impl<'a> Channel<'a> {
    /// The channel of `curve`, or of `default` without one; a curve whose keys all hold one
    /// value with flat tangents is that value at every time (Blender keys every channel of every
    /// bone, most of them constant).
    fn new(curve: Option<&'a ufbx::AnimCurve>, default: f64) -> Self {
        if let Some(c) = curve {
            let keys: &[ufbx::Keyframe] = &c.keyframes;
            if let [first, rest @ ..] = keys {
                let flat = |k: &ufbx::Keyframe| {
                    k.value == first.value && k.left.dy == 0.0 && k.right.dy == 0.0
                };
                if flat(first) && rest.iter().all(flat) {
                    return Channel {
                        curve: None,
                        default: first.value,
                        next: 0,
                    };
                }
            }
        }
        Channel {
            curve,
            default,
            next: 0,
        }
    }

    /// The curve at `t`, as `ufbx::evaluate_curve` gives it: that function answers where `t`
    /// lies between two keys or beyond the curve; a key's own time and the ends are answered
    /// here as it answers them.
    fn at(&mut self, t: f64) -> f64 {
        let Some(curve) = self.curve else {
            return self.default;
        };
        let keys: &[ufbx::Keyframe] = &curve.keyframes;
        match keys {
            [] => return self.default,
            [only] => return only.value,
            _ => {}
        }
        if t < curve.min_time || t > curve.max_time {
            return ufbx::evaluate_curve(curve, t, self.default);
        }
        if self.next > 0 && keys[self.next - 1].time > t {
            self.next = 0;
        }
        while self.next < keys.len() && keys[self.next].time <= t {
            self.next += 1;
        }
        match self.next {
            0 => keys[0].value,
            n if n == keys.len() => keys[n - 1].value,
            n if keys[n - 1].time == t => keys[n - 1].value,
            n => between(&keys[n - 1], &keys[n], t)
                .unwrap_or_else(|| ufbx::evaluate_curve(curve, t, self.default)),
        }
    }
}

/// A curve's value at `t` strictly between its keys `prev` and `next`, by the key's
/// interpolation: constant, linear, or the cubic Bezier whose control points the keys' tangents
/// place a third of the way in (FBX's `dx`, `dy`). `None` where the cubic's time is not a
/// function of its parameter (a tangent reaching past the other key) or the solve does not
/// settle: ufbx answers those.
fn between(prev: &ufbx::Keyframe, next: &ufbx::Keyframe, t: f64) -> Option<f64> {
    let step = 1.0 / (next.time - prev.time);
    let x = (t - prev.time) * step;
    match prev.interpolation {
        ufbx::Interpolation::ConstantPrev => Some(prev.value),
        ufbx::Interpolation::ConstantNext => Some(next.value),
        ufbx::Interpolation::Linear => Some(prev.value * (1.0 - x) + next.value * x),
        ufbx::Interpolation::Cubic => {
            // The Bezier's time from 0 to 1 through control points c1 and c2: find the
            // parameter s where it is x (Newton's method from s = x), then its value there.
            let c1 = prev.right.dx as f64 * step;
            let c2 = 1.0 - next.left.dx as f64 * step;
            if !((0.0..=1.0).contains(&c1) && (0.0..=1.0).contains(&c2)) {
                return None;
            }
            let (a, b, c) = (3.0 * c1 - 3.0 * c2 + 1.0, 3.0 * c2 - 6.0 * c1, 3.0 * c1);
            let mut s = x;
            let mut settled = false;
            for _ in 0..BEZIER_STEPS {
                let residual = ((a * s + b) * s + c) * s - x;
                if residual.abs() <= BEZIER_RESIDUAL {
                    settled = true;
                    break;
                }
                let slope = (3.0 * a * s + 2.0 * b) * s + c;
                if slope == 0.0 {
                    break;
                }
                s -= residual / slope;
            }
            if !settled {
                return None;
            }
            let (y0, y3) = (prev.value, next.value);
            let (y1, y2) = (y0 + prev.right.dy as f64, y3 - next.left.dy as f64);
            let r = 1.0 - s;
            Some(r * r * r * y0 + 3.0 * (r * r * s * y1 + r * s * s * y2) + s * s * s * y3)
        }
    }
}

/// Newton steps a Bezier solve may take: with the control points inside the segment the time is
/// monotone and a handful reach `BEZIER_RESIDUAL` (Blender's tangents, a third of the way in,
/// make it a straight line: one step).
const BEZIER_STEPS: usize = 12;
/// Where the solved time is taken as exact: a few units in the last place of 1.
const BEZIER_RESIDUAL: f64 = 1e-15;

/// A node whose local transform a take changes only through its translation, rotation and
/// scaling curves: posed from those curves and the node's fixed pivots, offsets and pre- and
/// post-rotations, composed as ufbx composes them (FBX's
/// `T * Roff * Rp * Rpre * R * Rpost^-1 * Rp^-1 * Soff * Sp * S * Sp^-1`).
struct Sampled<'a> {
    /// Translation, rotation (Euler degrees), scaling: x, y, z of each.
    channels: [Channel<'a>; 9],
    order: ufbx::RotationOrder,
    use_rotation_space: bool,
    scale_pivot: ufbx::Vec3,
    scale_offset: ufbx::Vec3,
    rotation_pivot: ufbx::Vec3,
    rotation_offset: ufbx::Vec3,
    /// The pre-rotation and the post-rotation's inverse; `None` for none.
    pre_rotation: Option<ufbx::Quat>,
    post_rotation_inverse: Option<ufbx::Quat>,
    /// The last Euler rotation sampled and its quaternion (most frames of a slow joint repeat
    /// it, every frame of a joint the take does not turn).
    last_rotation: Option<([f64; 3], Option<ufbx::Quat>)>,
}

impl<'a> Sampled<'a> {
    /// The node's sampler, or `None` where ufbx's evaluation must pose it: a take of several
    /// layers or with overrides, a node with other animated properties, one that ufbx adjusts
    /// (axis or unit conversion on the node, mirroring, scale inheritance compensated), or one
    /// whose sampled pose differs from ufbx's at the take's start, middle or end.
    fn new(anim: &'a ufbx::Anim, node: &'a ufbx::Node, begin: f64, end: f64) -> Option<Self> {
        if anim.layers.len() != 1 {
            return None;
        }
        let layer = &anim.layers[0];
        // ufbx takes a first layer's values as they are, whatever its blending.
        let plain_take = layer.weight == 1.0
            && !layer.weight_is_animated
            && anim.prop_overrides.is_empty()
            && anim.transform_overrides.is_empty()
            && anim.override_layer_weights.is_empty();
        let plain_node = !node.has_adjust_transform
            && node.adjust_mirror_axis == ufbx::MirrorAxis::None
            && !node.is_scale_helper
            && node.scale_helper.is_none()
            && node
                .parent
                .as_ref()
                .is_none_or(|p| p.inherit_scale_node.is_none());
        let props = ufbx::find_anim_props(layer, &node.element);
        if !plain_take || !plain_node || props.iter().any(|p| !ANIMATED.contains(&&*p.prop_name)) {
            return None;
        }
        let vec3 = |name: &str, default: f64| -> ufbx::Vec3 {
            match ufbx::find_prop(&node.element.props, name) {
                Some(p) => ufbx::Vec3 {
                    x: p.value_vec4.x,
                    y: p.value_vec4.y,
                    z: p.value_vec4.z,
                },
                None => ufbx::Vec3 {
                    x: default,
                    y: default,
                    z: default,
                },
            }
        };
        let mut channels: Vec<Channel> = Vec::with_capacity(9);
        for (name, default) in ANIMATED.iter().zip([0.0, 0.0, 1.0]) {
            let value = props.iter().find(|p| &*p.prop_name == *name);
            let fixed = vec3(name, default);
            for (axis, fixed) in [fixed.x, fixed.y, fixed.z].into_iter().enumerate() {
                channels.push(match value {
                    Some(p) => Channel::new(
                        p.anim_value.curves[axis].as_deref(),
                        [
                            p.anim_value.default_value.x,
                            p.anim_value.default_value.y,
                            p.anim_value.default_value.z,
                        ][axis],
                    ),
                    None => Channel {
                        curve: None,
                        default: fixed,
                        next: 0,
                    },
                });
            }
        }
        let mut sampled = Sampled {
            channels: channels.try_into().ok()?,
            order: node.rotation_order,
            use_rotation_space: node.use_rotation_space,
            scale_pivot: vec3("ScalingPivot", 0.0),
            scale_offset: vec3("ScalingOffset", 0.0),
            rotation_pivot: vec3("RotationPivot", 0.0),
            rotation_offset: vec3("RotationOffset", 0.0),
            pre_rotation: rotation(vec3("PreRotation", 0.0), false),
            post_rotation_inverse: rotation(vec3("PostRotation", 0.0), true),
            last_rotation: None,
        };
        for t in [begin, 0.5 * (begin + end), end] {
            let mine = ufbx::transform_to_matrix(&sampled.at(t));
            let theirs = ufbx::transform_to_matrix(&ufbx::evaluate_transform(anim, node, t));
            if !matrices_agree(&mine, &theirs) {
                return None;
            }
        }
        // The checks moved the keys reached: the take starts again from its first frame.
        for c in &mut sampled.channels {
            c.next = 0;
        }
        Some(sampled)
    }

    /// The node's local transform at `t`.
    fn at(&mut self, t: f64) -> ufbx::Transform {
        let mut v = [[0.0; 9]];
        self.sample(&[t], &mut v);
        self.compose(&v[0])
    }

    /// The node's channels at each of `times` (increasing) into `values`, a curve at a time.
    fn sample(&mut self, times: &[f64], values: &mut [[f64; 9]]) {
        for (k, c) in self.channels.iter_mut().enumerate() {
            for (v, &t) in values.iter_mut().zip(times) {
                v[k] = c.at(t);
            }
        }
    }

    /// The local transform of the channels' values `v`.
    fn compose(&mut self, v: &[f64; 9]) -> ufbx::Transform {
        let vec = |i: usize| ufbx::Vec3 {
            x: v[i],
            y: v[i + 1],
            z: v[i + 2],
        };
        let (translation, rotation, scaling) = (vec(0), vec(3), vec(6));
        let mut x = Trs::identity();
        x.sub(self.scale_pivot);
        x.scale(scaling);
        x.add(self.scale_pivot);
        x.add(self.scale_offset);
        x.sub(self.rotation_pivot);
        let order = if self.use_rotation_space {
            self.order
        } else {
            ufbx::RotationOrder::Xyz
        };
        let euler = [rotation.x, rotation.y, rotation.z];
        let q = match self.last_rotation {
            Some((last, q)) if last == euler => q,
            _ => {
                let q = rotation_in(rotation, order, false);
                self.last_rotation = Some((euler, q));
                q
            }
        };
        if self.use_rotation_space {
            x.rotate(self.post_rotation_inverse);
            x.rotate(q);
            x.rotate(self.pre_rotation);
        } else {
            x.rotate(q);
        }
        x.add(self.rotation_pivot);
        x.add(self.rotation_offset);
        x.add(translation);
        x.0
    }
}

/// Whether two local matrices agree within `SAMPLED_TOLERANCE`.
fn matrices_agree(a: &ufbx::Matrix, b: &ufbx::Matrix) -> bool {
    let entries = |m: &ufbx::Matrix| {
        [
            m.m00, m.m10, m.m20, m.m01, m.m11, m.m21, m.m02, m.m12, m.m22, m.m03, m.m13, m.m23,
        ]
    };
    entries(a)
        .iter()
        .zip(entries(b))
        .all(|(x, y)| (x - y).abs() <= SAMPLED_TOLERANCE * x.abs().max(y.abs()).max(1.0))
}

/// The rotation of the Euler angles `v` (degrees, FBX's fixed XYZ order for pre- and
/// post-rotations), or its inverse; `None` for a zero rotation, which ufbx skips.
fn rotation(v: ufbx::Vec3, inverse: bool) -> Option<ufbx::Quat> {
    rotation_in(v, ufbx::RotationOrder::Xyz, inverse)
}

/// `rotation` in the order `order`.
fn rotation_in(v: ufbx::Vec3, order: ufbx::RotationOrder, inverse: bool) -> Option<ufbx::Quat> {
    if v.x == 0.0 && v.y == 0.0 && v.z == 0.0 {
        return None;
    }
    let mut q = ufbx::euler_to_quat(v, order);
    if inverse {
        (q.x, q.y, q.z) = (-q.x, -q.y, -q.z);
    }
    Some(q)
}

/// A transform built up by the steps ufbx builds a node's with, each applied on the left.
struct Trs(ufbx::Transform);

impl Trs {
    fn identity() -> Self {
        Trs(ufbx::Transform {
            translation: ufbx::Vec3 {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            },
            rotation: ufbx::Quat {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
            scale: ufbx::Vec3 {
                x: 1.0,
                y: 1.0,
                z: 1.0,
            },
        })
    }

    fn add(&mut self, v: ufbx::Vec3) {
        let t = &mut self.0.translation;
        (t.x, t.y, t.z) = (t.x + v.x, t.y + v.y, t.z + v.z);
    }

    fn sub(&mut self, v: ufbx::Vec3) {
        let t = &mut self.0.translation;
        (t.x, t.y, t.z) = (t.x - v.x, t.y - v.y, t.z - v.z);
    }

    fn scale(&mut self, v: ufbx::Vec3) {
        let (t, s) = (&mut self.0.translation, &mut self.0.scale);
        (t.x, t.y, t.z) = (t.x * v.x, t.y * v.y, t.z * v.z);
        (s.x, s.y, s.z) = (s.x * v.x, s.y * v.y, s.z * v.z);
    }

    /// Rotates by `q` (`None`: a zero rotation, skipped as ufbx skips it).
    fn rotate(&mut self, q: Option<ufbx::Quat>) {
        let Some(q) = q else {
            return;
        };
        self.0.rotation = if self.0.rotation.w != 1.0 {
            ufbx::quat_mul(q, self.0.rotation)
        } else {
            q
        };
        let t = self.0.translation;
        if !(t.x == 0.0 && t.y == 0.0 && t.z == 0.0) {
            self.0.translation = ufbx::quat_rotate_vec3(q, t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A kick exported by Blender (the fuzzing seed): its nodes posed from their sampled curves
    /// land where ufbx's evaluation of every node puts them, at every frame.
    #[test]
    fn sampled_nodes_pose_as_ufbx_evaluates_them() {
        let data = include_bytes!("../../fuzz/seeds/fbx/kick.fbx");
        let sampled = import_reading(data, None, None, Reading::FAST).unwrap();
        let evaluated = import_reading(data, None, None, Reading::UFBX).unwrap();
        assert_eq!(sampled.positions.len(), evaluated.positions.len());
        assert!(sampled.frames() >= 4);
        let worst = sampled
            .positions
            .iter()
            .zip(&evaluated.positions)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst <= 1e-6, "{worst} m apart");
        // Every animated node of the file took the sampled path.
        let scene = load(data, Reading::UFBX).unwrap();
        let anim = &scene.anim;
        let (begin, end) = (anim.time_begin, anim.time_end);
        let posed = scene
            .nodes
            .iter()
            .filter(|n| !n.is_root)
            .filter(|n| Sampled::new(anim, n, begin, end).is_some())
            .count();
        assert_eq!(posed, scene.nodes.len() - 1);
    }

    /// The same file with its arrays compressed (the fuzzing seed) imports to the same values
    /// whether its arrays are inflated first or by ufbx.
    #[test]
    fn inflating_first_changes_no_value() {
        let data = include_bytes!("../../fuzz/seeds/fbx/kick_compressed.fbx");
        let by_ufbx = Reading {
            inflate_first: false,
            sample_curves: true,
        };
        let first = import(data, None, None).unwrap();
        assert_eq!(first, import_reading(data, None, None, by_ufbx).unwrap());
        let plain = include_bytes!("../../fuzz/seeds/fbx/kick.fbx");
        assert_eq!(first, import(plain, None, None).unwrap());
    }
}

//! FBX (binary and ASCII, every version the studios' tools write), read by ufbx: the file is
//! converted to metres with Y up as it loads, each of its takes (animation stacks) is evaluated
//! at the file's frame rate, and the canonical joints are posed by composing the evaluated local
//! transforms of the rig's nodes down from the scene's root.
//!
//! ufbx parses in C inside the backend: what it may allocate is capped (`MEMORY_PER_FILE_BYTE`),
//! it loads no other file, and a pending cancel stops it at its next progress report.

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

/// Loads `data` as a scene in metres, Y up, right-handed, without geometry.
fn load(data: &[u8]) -> Result<ufbx::SceneRoot> {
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
    let scene = ufbx::load_memory(data, opts);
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
    let scene = load(data)?;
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
    import_posed(data, joint_map, take, true)
}

/// `import`, with `fast` false posing every node by ufbx's evaluation of its properties (what the
/// tests and `bench/import.rs` compare the sampled nodes with).
pub fn import_posed(
    data: &[u8],
    joint_map: Option<&serde_json::Value>,
    take: Option<&str>,
    fast: bool,
) -> Result<Clip> {
    let scene = load(data)?;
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
            (fast && !node.is_root)
                .then(|| Sampled::new(anim, node, begin, end))
                .flatten()
        })
        .collect();
    let mut world = vec![ufbx::Matrix::default(); scene.nodes.len()];
    let mut positions = Vec::with_capacity(frames * VALUES_PER_FRAME);
    for f in 0..frames {
        crate::interrupt::check_every(f);
        let t = begin + f as f64 / fps;
        for (&j, poser) in order.iter().zip(&mut posers) {
            let node = &scene.nodes[j];
            world[j] = if node.is_root {
                // The root carries the conversion to metres and Y up, and is never animated.
                node.node_to_world
            } else {
                let local = ufbx::transform_to_matrix(&match poser {
                    Some(sampled) => sampled.at(t),
                    None => ufbx::evaluate_transform(anim, node, t),
                });
                match parent[j] {
                    Some(p) => ufbx::matrix_mul(&world[p], &local),
                    None => local,
                }
            };
        }
        for &j in &chosen {
            let m = &world[j];
            positions.extend([m.m03 as f32, m.m13 as f32, m.m23 as f32]);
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

impl Channel<'_> {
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
            _ => ufbx::evaluate_curve(curve, t, self.default),
        }
    }
}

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
    pre_rotation: ufbx::Vec3,
    post_rotation: ufbx::Vec3,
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
                    Some(p) => Channel {
                        curve: p.anim_value.curves[axis].as_deref(),
                        default: [
                            p.anim_value.default_value.x,
                            p.anim_value.default_value.y,
                            p.anim_value.default_value.z,
                        ][axis],
                        next: 0,
                    },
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
            pre_rotation: vec3("PreRotation", 0.0),
            post_rotation: vec3("PostRotation", 0.0),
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
        let mut v = [0.0; 9];
        for (v, c) in v.iter_mut().zip(&mut self.channels) {
            *v = c.at(t);
        }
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
        if self.use_rotation_space {
            x.rotate(self.post_rotation, ufbx::RotationOrder::Xyz, true);
            x.rotate(rotation, self.order, false);
            x.rotate(self.pre_rotation, ufbx::RotationOrder::Xyz, false);
        } else {
            x.rotate(rotation, ufbx::RotationOrder::Xyz, false);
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

    /// Rotates by the Euler angles `v` (degrees) in `order`, or by their inverse; a zero
    /// rotation is skipped, as ufbx skips it.
    fn rotate(&mut self, v: ufbx::Vec3, order: ufbx::RotationOrder, inverse: bool) {
        if v.x == 0.0 && v.y == 0.0 && v.z == 0.0 {
            return;
        }
        let mut q = ufbx::euler_to_quat(v, order);
        if inverse {
            (q.x, q.y, q.z) = (-q.x, -q.y, -q.z);
        }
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
        let sampled = import_posed(data, None, None, true).unwrap();
        let evaluated = import_posed(data, None, None, false).unwrap();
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
        let scene = load(data).unwrap();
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
}

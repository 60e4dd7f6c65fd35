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

    let mut world = vec![ufbx::Matrix::default(); scene.nodes.len()];
    let mut positions = Vec::with_capacity(frames * VALUES_PER_FRAME);
    for f in 0..frames {
        crate::interrupt::check_every(f);
        let t = begin + f as f64 / fps;
        for &j in &order {
            let node = &scene.nodes[j];
            world[j] = if node.is_root {
                // The root carries the conversion to metres and Y up, and is never animated.
                node.node_to_world
            } else {
                let local = ufbx::transform_to_matrix(&ufbx::evaluate_transform(anim, node, t));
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

//! SQL functions that import mocap files and resample joint arrays.

use pgrx::prelude::*;
use std::ffi::CStr;

use pgrx::AnyElement;

use super::arrays::RealArray;
use super::errors::{raise, OrRaise};
use super::feature_functions::{double_joints, real_arg, real_joints};
use crate::error::MotionError;
use crate::import::{amc, bvh, fbx, gltf, joint_map, resample::resample, Clip};
use crate::limits::Recorded;

/// An imported clip as a `motion_clip` value: the extension's own type, found beside the function
/// that returns it (never by its name on the caller's search path).
fn clip_record(
    clip: Clip,
    fcinfo: pg_sys::FunctionCallInfo,
) -> pgrx::composite_type!('static, "motion_clip") {
    // SAFETY: Postgres passes a valid fcinfo with the function's flinfo.
    let function = unsafe { (*(*fcinfo).flinfo).fn_oid };
    let oid = super::motion_features_type::extension_type(function, c"motion_clip");
    let mut record = PgHeapTuple::new_composite_type_by_oid(oid)
        .unwrap_or_else(|e| raise(MotionError::invalid(format!("type motion_clip: {e}"))));
    record
        .set_by_name("fps", clip.fps)
        .and_then(|_| record.set_by_name("joints", RealArray::joints(clip.positions)))
        .unwrap_or_else(|e| raise(MotionError::invalid(format!("type motion_clip: {e}"))));
    record
}

/// A `joint_map jsonb` argument as JSON. Read from its text form here rather than by pgrx's
/// `JsonB`, whose failure on a map nested past serde_json's depth limit would be an internal
/// error: any map that does not parse is the caller's mistake (22023).
fn joint_map_of(arg: Option<AnyElement>) -> Option<serde_json::Value> {
    let arg = arg?;
    if arg.oid() != pg_sys::JSONBOID {
        raise(MotionError::invalid("joint_map must be jsonb"));
    }
    let (mut output, mut is_varlena) = (pg_sys::InvalidOid, false);
    // SAFETY: jsonb has an output function; called on a jsonb datum it returns a palloc'd,
    // NUL-terminated string that lives until the function's memory context is reset.
    let text = unsafe {
        pg_sys::getTypeOutputInfo(pg_sys::JSONBOID, &mut output, &mut is_varlena);
        CStr::from_ptr(pg_sys::OidOutputFunctionCall(output, arg.datum()))
    };
    let text = text
        .to_str()
        .unwrap_or_else(|_| raise(MotionError::invalid("joint_map is not UTF-8")));
    Some(serde_json::from_str(text).unwrap_or_else(|e| {
        raise(MotionError::invalid(format!(
            "joint_map cannot be read ({e}); it is a flat object {{\"canonical joint\": \"rig joint\"}}"
        )))
    }))
}

#[pg_extern(sql = false)]
fn motion_joints_from_bvh(
    bvh: Option<&str>,
    joint_map: Option<AnyElement>,
    fcinfo: pg_sys::FunctionCallInfo,
) -> Option<pgrx::composite_type!('static, "motion_clip")> {
    let clip = bvh::import(bvh?, joint_map_of(joint_map).as_ref()).or_raise();
    Some(clip_record(clip, fcinfo))
}

#[pg_extern(sql = false)]
fn motion_joints_from_amc(
    asf: Option<&str>,
    amc: Option<&str>,
    fps: Option<f32>,
    joint_map: Option<AnyElement>,
    fcinfo: pg_sys::FunctionCallInfo,
) -> Option<pgrx::composite_type!('static, "motion_clip")> {
    let clip = amc::import(asf?, amc?, fps?, joint_map_of(joint_map).as_ref()).or_raise();
    Some(clip_record(clip, fcinfo))
}

/// `motion_joints_from_fbx(data, joint_map, animation)`: see sql/install/import_functions.sql.
#[pg_extern(sql = false)]
fn motion_joints_from_fbx(
    data: Option<&[u8]>,
    joint_map: Option<AnyElement>,
    animation: Option<&str>,
    fcinfo: pg_sys::FunctionCallInfo,
) -> Option<pgrx::composite_type!('static, "motion_clip")> {
    let clip = fbx::import(data?, joint_map_of(joint_map).as_ref(), animation).or_raise();
    Some(clip_record(clip, fcinfo))
}

/// `motion_joints_from_gltf(data, joint_map, animation, fps)`: see sql/install/import_functions.sql.
#[pg_extern(sql = false)]
fn motion_joints_from_gltf(
    data: Option<&[u8]>,
    joint_map: Option<AnyElement>,
    animation: Option<&str>,
    fps: Option<f64>,
    fcinfo: pg_sys::FunctionCallInfo,
) -> Option<pgrx::composite_type!('static, "motion_clip")> {
    // The rate in double precision, as client libraries send it, read as real.
    let fps = real_arg(fps, "fps");
    let clip = gltf::import(data?, joint_map_of(joint_map).as_ref(), animation, fps).or_raise();
    Some(clip_record(clip, fcinfo))
}

/// `motion_file_animations(data)`: the animations (FBX takes) an FBX or glTF file holds.
#[pg_extern(sql = false)]
fn motion_file_animations(
    data: &[u8],
) -> TableIterator<
    'static,
    (
        name!(animation, String),
        name!(start_seconds, f64),
        name!(end_seconds, f64),
    ),
> {
    TableIterator::new(crate::import::animations(data).or_raise())
}

/// `motion_rig_presets()`: the rigs the importers recognise by their joint names.
#[pg_extern(sql = false)]
fn motion_rig_presets() -> TableIterator<
    'static,
    (
        name!(preset, &'static str),
        name!(description, &'static str),
        name!(joint, &'static str),
        name!(names, Vec<String>),
    ),
> {
    let namespaced = |p: &joint_map::RigPreset, n: &str| match p.namespace {
        Some(ns) => format!("{ns}:{n}"),
        None => n.to_string(),
    };
    TableIterator::new(joint_map::PRESETS.iter().flat_map(move |p| {
        crate::method::coding::skeleton::JOINT_NAMES
            .iter()
            .zip(p.candidates)
            .map(move |(joint, names)| {
                (
                    p.name,
                    p.description,
                    *joint,
                    names.iter().map(|n| namespaced(p, n)).collect(),
                )
            })
    }))
}

#[pg_extern(sql = false)]
fn motion_resample(joints: Array<'_, f32>, from_fps: f32, to_fps: f32) -> RealArray {
    resampled(real_joints(joints, Recorded::Take), from_fps, to_fps)
}

/// `motion_resample` for `double precision` arguments, converted to `real` as Postgres' cast
/// converts them.
#[pg_extern(sql = false)]
fn motion_resample_double(joints: Array<'_, f64>, from_fps: f64, to_fps: f64) -> RealArray {
    let from_fps = real_arg(Some(from_fps), "from_fps").expect("not NULL");
    let to_fps = real_arg(Some(to_fps), "to_fps").expect("not NULL");
    resampled(double_joints(joints, Recorded::Take), from_fps, to_fps)
}

fn resampled((values, rank): (Vec<f32>, usize), from_fps: f32, to_fps: f32) -> RealArray {
    let width = crate::method::coding::skeleton::VALUES_PER_FRAME;
    joints_like(resample(&values, width, from_fps, to_fps).or_raise(), rank)
}

/// Joint values in the caller's layout: `[frames][17][3]` for rank 3, `[frames][51]` otherwise.
fn joints_like(values: Vec<f32>, rank: usize) -> RealArray {
    if rank == 3 {
        return RealArray::joints(values);
    }
    let width = crate::method::coding::skeleton::VALUES_PER_FRAME;
    let frames = (values.len() / width) as i32;
    RealArray {
        values,
        dims: vec![frames, width as i32],
    }
}

#[pg_extern(sql = false)]
fn motion_variation(joints: Array<'_, f32>, seed: i64, mirror: bool) -> RealArray {
    varied(real_joints(joints, Recorded::Take), seed, mirror)
}

/// `motion_variation` for a `double precision` joint array, converted to `real` as Postgres'
/// cast converts it.
#[pg_extern(sql = false)]
fn motion_variation_double(joints: Array<'_, f64>, seed: i64, mirror: bool) -> RealArray {
    varied(double_joints(joints, Recorded::Take), seed, mirror)
}

fn varied((values, rank): (Vec<f32>, usize), seed: i64, mirror: bool) -> RealArray {
    crate::method::value::recording::check_finite(&values).or_raise();
    joints_like(
        crate::import::augment::variation(&values, seed as u64, mirror),
        rank,
    )
}

//! SQL functions that import mocap files and resample joint arrays.

use pgrx::prelude::*;
use pgrx::JsonB;

use super::arrays::RealArray;
use super::errors::{raise, OrRaise};
use super::functions::joint_values;
use crate::error::MotionError;
use crate::import::{asf_amc, bvh, resample::resample, Clip};

fn clip_record(clip: Clip) -> pgrx::composite_type!('static, "motion_clip") {
    let mut record = PgHeapTuple::new_composite_type("motion_clip")
        .unwrap_or_else(|e| raise(MotionError::invalid(format!("type motion_clip: {e}"))));
    record
        .set_by_name("fps", clip.fps)
        .and_then(|_| record.set_by_name("joints", RealArray::joints(clip.positions)))
        .unwrap_or_else(|e| raise(MotionError::invalid(format!("type motion_clip: {e}"))));
    record
}

#[pg_extern(immutable, parallel_safe, sql = false)]
fn motion_joints_from_bvh(
    bvh: Option<&str>,
    joint_map: Option<JsonB>,
) -> Option<pgrx::composite_type!('static, "motion_clip")> {
    let clip = bvh::import(bvh?, joint_map.as_ref().map(|j| &j.0)).or_raise();
    Some(clip_record(clip))
}

#[pg_extern(immutable, parallel_safe, sql = false)]
fn motion_joints_from_amc(
    asf: Option<&str>,
    amc: Option<&str>,
    fps: Option<f32>,
    joint_map: Option<JsonB>,
) -> Option<pgrx::composite_type!('static, "motion_clip")> {
    let clip = asf_amc::import(asf?, amc?, fps?, joint_map.as_ref().map(|j| &j.0)).or_raise();
    Some(clip_record(clip))
}

#[pg_extern(immutable, strict, parallel_safe, sql = false)]
fn motion_resample(joints: Array<'_, f32>, from_fps: f32, to_fps: f32) -> RealArray {
    let (values, rank) = joint_values(joints);
    let width = crate::method::skeleton::VALUES_PER_FRAME;
    joints_like(resample(&values, width, from_fps, to_fps).or_raise(), rank)
}

/// Joint values in the caller's layout: `[frames][17][3]` for rank 3, `[frames][51]` otherwise.
fn joints_like(values: Vec<f32>, rank: usize) -> RealArray {
    if rank == 3 {
        return RealArray::joints(values);
    }
    let width = crate::method::skeleton::VALUES_PER_FRAME;
    let frames = (values.len() / width) as i32;
    RealArray {
        values,
        dims: vec![frames, width as i32],
    }
}

#[pg_extern(immutable, strict, parallel_safe, sql = false)]
fn motion_variation(joints: Array<'_, f32>, seed: i64, mirror: bool) -> RealArray {
    let (values, rank) = joint_values(joints);
    crate::method::features::check_finite(&values).or_raise();
    joints_like(
        crate::method::augment::variation(&values, seed as u64, mirror),
        rank,
    )
}

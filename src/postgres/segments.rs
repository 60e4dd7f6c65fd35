//! `motion_segments(...)`: a take's searchable pieces, row by row (the take is coded once, each
//! row's features are made when Postgres asks for the row).

use pgrx::iter::TableIterator;
use pgrx::prelude::*;

use super::errors::OrRaise;
use super::feature_functions::joint_values;
use crate::method::features::{FeatureParams, Recorded};
use crate::method::segments::{Segments, WindowParams};

/// NULL joints or fps give no rows; a NULL ladder parameter (the SQL default) takes
/// `WindowParams::default()`'s value.
#[pg_extern(sql = false)]
fn motion_segments(
    joints: Option<Array<'_, f32>>,
    fps: Option<f32>,
    shortest_seconds: Option<f32>,
    longest_seconds: Option<f32>,
    step: Option<f32>,
    hop: Option<f32>,
) -> TableIterator<
    'static,
    (
        name!(start_frame, i32),
        name!(end_frame, i32),
        name!(features, Vec<u8>),
    ),
> {
    let (Some(joints), Some(fps)) = (joints, fps) else {
        return TableIterator::new(Vec::new());
    };
    let (values, _) = joint_values(joints, Recorded::Take);
    let d = WindowParams::default();
    let ladder = WindowParams {
        shortest: shortest_seconds.unwrap_or(d.shortest),
        longest: longest_seconds.unwrap_or(d.longest),
        step: step.unwrap_or(d.step),
        hop: hop.unwrap_or(d.hop),
    };
    let segments = Segments::new(values, fps, FeatureParams::default(), ladder).or_raise();
    TableIterator::new(
        segments.map(|(window, bytes)| (window.start as i32, window.end as i32, bytes)),
    )
}

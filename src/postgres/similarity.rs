//! The similarity operator `<~>` and the functions around it: the per-joint distance, the
//! all-joint baseline, the explanation of a comparison, the tree's joint order and its Graphviz.

use pgrx::iter::TableIterator;
use pgrx::prelude::*;
use pgrx::JsonB;
use serde_json::json;

use super::errors::raise;
use super::errors::OrRaise;
use super::model_tables::{model_by_id, statement_model};
use crate::error::{ErrorKind, MotionError};
use crate::method::coding::skeleton::{coded_joint, CODED_JOINT_COUNT, JOINT_NAMES};
use crate::method::distance::cascade::{all_joint_distance, walk};
use crate::method::distance::joint::{joint_distance, joint_lower_bound};
use crate::method::parts::{pair_part, Part, NAMED};
use crate::method::value::format::with_part;
use crate::method::value::view::FeaturesView;

thread_local! {
    /// Exact `<~>` evaluations and index entries bounded by this backend since it started.
    static COUNTS: std::cell::Cell<(i64, i64)> = const { std::cell::Cell::new((0, 0)) };
}

/// Counts one index entry whose bound was computed.
pub fn count_index_entry() {
    COUNTS.with(|c| c.set((c.get().0, c.get().1 + 1)));
}

#[pg_extern(sql = false)]
fn motion_similarity_counters(
) -> TableIterator<'static, (name!(evaluations, i64), name!(index_entries, i64))> {
    TableIterator::once(COUNTS.with(|c| c.get()))
}

/// Counts one exact `<~>` evaluation.
pub fn count_evaluation() {
    COUNTS.with(|c| c.set((c.get().0 + 1, c.get().1)));
}

pub fn view(bytes: &[u8]) -> FeaturesView<'_> {
    FeaturesView::parse(bytes).or_raise()
}

/// The views of two values that `what` compares joint by joint, which a query from three tracked
/// points cannot be (it has no codes).
fn joint_views<'a>(a: &'a [u8], b: &'a [u8], what: &str) -> (FeaturesView<'a>, FeaturesView<'a>) {
    let (a, b) = (view(a), view(b));
    if [&a, &b]
        .iter()
        .any(|v| v.part.is_some_and(Part::is_tracked))
    {
        raise(
            MotionError::invalid(format!(
                "{what}: a query from three tracked points has no per-joint features"
            ))
            .with_hint("It compares by its head's and wrists' trajectory alone: use <~>."),
        );
    }
    (a, b)
}

/// The model the running statement compares `a` and `b` with: their part's.
pub fn pair_model(
    fcinfo: pg_sys::FunctionCallInfo,
    a: &FeaturesView,
    b: &FeaturesView,
) -> std::rc::Rc<super::model_tables::LoadedModel> {
    statement_model(fcinfo, pair_part(a.part, b.part).or_raise())
}

#[pg_extern(sql = false)]
fn motion_similarity(a: &[u8], b: &[u8], fcinfo: pg_sys::FunctionCallInfo) -> f64 {
    let (a, b) = (view(a), view(b));
    let model = pair_model(fcinfo, &a, &b);
    count_evaluation();
    crate::method::distance::cascade::score(&model.model, &a, &b).or_raise()
}

/// `motion_similar(a, b)` (sql/install/similarity.sql): whether the tree of the model the
/// statement compares the pair with calls it similar.
#[pg_extern(sql = false)]
fn motion_similar(a: &[u8], b: &[u8], fcinfo: pg_sys::FunctionCallInfo) -> bool {
    let (a, b) = (view(a), view(b));
    let model = pair_model(fcinfo, &a, &b);
    crate::method::distance::cascade::accepts(&model.model, &a, &b)
}

#[pg_extern(sql = false)]
fn motion_joint_distance(a: &[u8], b: &[u8], joint: &str) -> f64 {
    let slot = coded_joint(joint).or_raise();
    let (a, b) = joint_views(a, b, "motion_joint_distance");
    joint_distance(&a, &b, slot)
}

#[pg_extern(sql = false)]
fn motion_joint_lower_bound(a: &[u8], b: &[u8], joint: &str) -> f64 {
    let slot = coded_joint(joint).or_raise();
    let (a, b) = joint_views(a, b, "motion_joint_lower_bound");
    joint_lower_bound(&a, &b, slot)
}

#[pg_extern(sql = false)]
fn motion_distance_all(a: &[u8], b: &[u8], fcinfo: pg_sys::FunctionCallInfo) -> f64 {
    let (a, b) = joint_views(a, b, "motion_distance_all");
    let model = pair_model(fcinfo, &a, &b);
    all_joint_distance(&model.weights, &a, &b)
}

#[pg_extern(sql = false)]
fn motion_explain(a: &[u8], b: &[u8], fcinfo: pg_sys::FunctionCallInfo) -> JsonB {
    let (a, b) = (view(a), view(b));
    let model = pair_model(fcinfo, &a, &b);
    let w = walk(&model.model, &a, &b).or_raise();
    let visited: Vec<usize> = w.visits.iter().map(|v| v.joint).collect();
    let skipped: Vec<&str> = (0..CODED_JOINT_COUNT)
        .filter(|j| !visited.contains(j))
        .filter(|j| {
            model
                .model
                .part
                .is_none_or(|p| p.coded_bits() & (1 << j) != 0)
        })
        .map(|j| JOINT_NAMES[j + 1])
        .collect();
    let leaf = &model.model.nodes[w.leaf];
    JsonB(json!({
        "model_id": model.id,
        "part": model.model.part.map(|p| p.name()),
        "score": w.score,
        "similar": w.accepted,
        "nodes": w.visits.iter().map(|v| json!({
            "node": v.node,
            "joint": JOINT_NAMES[v.joint + 1],
            "distance": v.distance,
            "threshold": v.threshold,
            "branch": if v.similar { "similar" } else { "dissimilar" },
        })).collect::<Vec<_>>(),
        "leaf": {
            "node": w.leaf,
            "same_class_share": w.share,
            "pairs": leaf.pairs,
            "calls_similar": w.accepted,
        },
        "trajectory_distance": w.trajectory,
        "joints_compared": w.visits.len(),
        "joints_not_compared": skipped,
    }))
}

/// `motion_part(features, part)`: the value as a query of a named part.
#[pg_extern(sql = false)]
fn motion_part_named(features: &[u8], part: &str) -> Vec<u8> {
    with_part(features, Some(Part::named(part).or_raise())).or_raise()
}

/// `motion_part(features, joints)`: the value as a query of these joints.
#[pg_extern(sql = false)]
fn motion_part_joints(features: &[u8], joints: Array<'_, &str>) -> Vec<u8> {
    if joints.contains_nulls() {
        raise(MotionError::new(
            ErrorKind::NullValue,
            "motion_part: the joints hold a NULL",
        ));
    }
    let part = Part::of_names(joints.iter_deny_null()).or_raise();
    with_part(features, Some(part)).or_raise()
}

/// `motion.part_name(part)`: the name models store the part under.
#[pg_extern(sql = false)]
fn motion_part_name(part: &str) -> String {
    Part::parse(part).or_raise().name()
}

/// `motion_part_names()`: the named parts and their joints.
#[pg_extern(sql = false)]
fn motion_part_names(
) -> TableIterator<'static, (name!(part, &'static str), name!(joints, Vec<&'static str>))> {
    TableIterator::new(NAMED.iter().map(|(name, _)| {
        let part = Part::named(name).expect("a named part");
        (*name, part.joint_names().collect())
    }))
}

#[pg_extern(sql = false)]
fn motion_tree_dot(model_id: Option<i32>, fcinfo: pg_sys::FunctionCallInfo) -> String {
    let model = match model_id {
        Some(id) => model_by_id(id),
        None => statement_model(fcinfo, None),
    };
    model
        .model
        .to_dot(&format!("pg_motion model {}", model.id.unwrap_or(0)))
}

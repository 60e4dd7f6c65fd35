//! Learning a model from rows: the Rust half of `CALL motion_retrain(...)`, which reads the rows
//! and writes the model's tables in plpgsql (`sql/install/retrain.sql`).

use std::collections::BTreeMap;
use std::time::Instant;

use pgrx::prelude::*;
use pgrx::JsonB;
use serde_json::json;

use super::errors::{raise, OrRaise};
use crate::error::{ErrorKind, MotionError};
use crate::method::tree::{train, TrainOptions, TrainParams};
use crate::method::value::view::FeaturesView;

#[allow(clippy::too_many_arguments)]
#[pg_extern(sql = false)]
fn motion_train_model(
    features: Option<Array<'_, &[u8]>>,
    labels: Option<Array<'_, &str>>,
    r: Option<i32>,
    pairs: Option<i32>,
    min_leaf: Option<i32>,
    max_depth: Option<i32>,
    accept_share: Option<f64>,
    threshold_slack: Option<f64>,
    seed: Option<i64>,
) -> JsonB {
    let started = Instant::now();
    let (Some(features), Some(labels)) = (features, labels) else {
        raise(MotionError::new(
            ErrorKind::NullValue,
            "motion.train_model needs its features and labels",
        ));
    };
    if features.len() != labels.len() {
        raise(MotionError::invalid("features and labels differ in length"));
    }
    if features.contains_nulls() {
        raise(MotionError::new(
            ErrorKind::NullValue,
            "training rows have NULL features",
        ));
    }
    if labels.contains_nulls() {
        raise(MotionError::new(
            ErrorKind::NullValue,
            "training rows have NULL labels",
        ));
    }
    let params = TrainParams::from_options(&TrainOptions {
        r: r.map(i64::from),
        pairs: pairs.map(i64::from),
        min_leaf: min_leaf.map(i64::from),
        max_depth: max_depth.map(i64::from),
        accept_share,
        threshold_slack,
        seed,
    })
    .or_raise();
    let views: Vec<FeaturesView> = features
        .iter_deny_null()
        .map(|b| FeaturesView::parse(b).or_raise())
        .collect();
    let mut ids: BTreeMap<String, u32> = BTreeMap::new();
    let label_ids: Vec<u32> = labels
        .iter_deny_null()
        .map(|l| {
            let next = ids.len() as u32;
            *ids.entry(l.to_string()).or_insert(next)
        })
        .collect();
    let trained = train(&views, &label_ids, &params).or_raise();
    let model = &trained.model;
    JsonB(json!({
        "params": params.to_json(),
        "nodes": model.rows(),
        "tree_nodes": model.nodes.len(),
        "tree_leaves": model.leaves(),
        "joint_order": model.joint_order_names(),
        "joint_weights": model.joint_weights().to_vec(),
        "held_out_accuracy": if trained.held_out_accuracy.is_finite() { Some(trained.held_out_accuracy) } else { None },
        "pairs": trained.train_pairs,
        "held_out_pairs": trained.held_out_pairs,
        "motions": views.len(),
        "classes": ids.len(),
        "seconds": started.elapsed().as_secs_f64(),
    }))
}

//! Learning a model from rows: the Rust half of `CALL motion_retrain(...)`, which reads the rows
//! and writes the model's tables in plpgsql (`sql/retrain.sql`).

use std::collections::BTreeMap;
use std::time::Instant;

use pgrx::prelude::*;
use pgrx::JsonB;
use serde_json::json;

use super::errors::{raise, OrRaise};
use crate::error::{ErrorKind, MotionError};
use crate::method::features_view::FeaturesView;
use crate::method::skeleton::JOINT_NAMES;
use crate::method::tree::{train, GrowParams, TrainParams};

#[allow(clippy::too_many_arguments)]
#[pg_extern(volatile, parallel_safe, sql = false)]
fn motion_train_model(
    features: Array<'_, &[u8]>,
    labels: Array<'_, &str>,
    r: i32,
    pairs: i32,
    min_leaf: i32,
    max_depth: i32,
    accept_share: f64,
    threshold_slack: f64,
    seed: i64,
) -> JsonB {
    let started = Instant::now();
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
    let check = |ok: bool, what: &str| {
        if !ok {
            raise(MotionError::invalid(what.to_string()));
        }
    };
    check((0..=8).contains(&r), "r must be between 0 (ID3) and 8");
    check(
        (20..=1_000_000).contains(&pairs),
        "pairs must be between 20 and 1000000",
    );
    check(
        (1..=100_000).contains(&min_leaf),
        "min_leaf must be at least 1",
    );
    check(
        (1..=16).contains(&max_depth),
        "max_depth must be between 1 and 16",
    );
    check(
        (0.0..=1.0).contains(&accept_share),
        "accept_share must be between 0 and 1",
    );
    check(
        (0.5..=2.0).contains(&threshold_slack),
        "threshold_slack must be between 0.5 and 2",
    );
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
    let params = TrainParams {
        grow: GrowParams {
            r: r as usize,
            min_leaf: min_leaf as usize,
            max_depth: max_depth as usize,
            accept_share,
            threshold_slack,
            seed: seed as u64,
        },
        pairs: pairs as usize,
        held_out_share: 0.2,
    };
    let trained = train(&views, &label_ids, &params).or_raise();
    let model = &trained.model;
    let nodes: Vec<_> = model
        .nodes
        .iter()
        .enumerate()
        .map(|(i, n)| {
            json!({
                "node_id": i,
                "joint": n.joint.map(|j| JOINT_NAMES[j + 1]),
                "threshold": n.joint.map(|_| n.threshold),
                "similar_child": n.joint.map(|_| n.similar),
                "dissimilar_child": n.joint.map(|_| n.dissimilar),
                "same_class_share": n.share(),
                "pairs": n.pairs,
                "same_class_pairs": n.same_pairs,
                "calls_similar": if n.is_leaf() { Some(n.accepted) } else { None },
                "gain": n.joint.map(|_| n.gain),
            })
        })
        .collect();
    JsonB(json!({
        "nodes": nodes,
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

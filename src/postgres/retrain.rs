//! Learning a model from rows: the Rust half of `CALL motion_retrain(...)`, which reads the rows
//! and writes the model's tables in plpgsql (`sql/install/retrain.sql`).

use std::collections::BTreeMap;
use std::time::Instant;

use pgrx::prelude::*;
use pgrx::JsonB;
use serde_json::json;

use super::errors::{raise, OrRaise};
use super::model_tables::model_by_id;
use crate::error::{ErrorKind, MotionError};
use crate::method::fit::{check_sets, precision_at_10};
use crate::method::parts::Part;
use crate::method::tree::{train, Model, TrainOptions, TrainParams};
use crate::method::value::view::FeaturesView;
use crate::rng::Rng;

/// `motion.train_model` as releases before 0.7.0 declared it (nine arguments, no check): kept
/// for a database between installing this library and `ALTER EXTENSION pg_motion UPDATE`.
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
    train_model(
        features,
        labels,
        options(
            r,
            pairs,
            min_leaf,
            max_depth,
            accept_share,
            threshold_slack,
            seed,
        ),
        None,
    )
}

/// The training options of `motion.train_model`'s arguments (NULL = the default).
fn options(
    r: Option<i32>,
    pairs: Option<i32>,
    min_leaf: Option<i32>,
    max_depth: Option<i32>,
    accept_share: Option<f64>,
    threshold_slack: Option<f64>,
    seed: Option<i64>,
) -> TrainOptions {
    TrainOptions {
        r: r.map(i64::from),
        pairs: pairs.map(i64::from),
        min_leaf: min_leaf.map(i64::from),
        max_depth: max_depth.map(i64::from),
        accept_share,
        threshold_slack,
        seed,
        part: None,
    }
}

/// `motion.train_model(..., compare_with)`: the new tree, and the check a retrain decides by,
/// both models' precision at 10 on the same held-out queries (`compare_with` the model to
/// compare with, the active one in `motion_retrain`; NULL for none). The whole body's; what the
/// scripts of releases before parts call.
#[allow(clippy::too_many_arguments)]
#[pg_extern(sql = false)]
fn motion_train_model_checked(
    features: Option<Array<'_, &[u8]>>,
    labels: Option<Array<'_, &str>>,
    r: Option<i32>,
    pairs: Option<i32>,
    min_leaf: Option<i32>,
    max_depth: Option<i32>,
    accept_share: Option<f64>,
    threshold_slack: Option<f64>,
    seed: Option<i64>,
    compare_with: Option<i32>,
) -> JsonB {
    motion_train_model_part(
        features,
        labels,
        r,
        pairs,
        min_leaf,
        max_depth,
        accept_share,
        threshold_slack,
        seed,
        compare_with,
        None,
    )
}

/// `motion.default_part_models()`: the default models of the named parts, which
/// `motion.install_default_part_models()` reads as jsonb.
#[pg_extern(sql = false)]
fn motion_default_part_models() -> &'static str {
    crate::method::tree::defaults::DEFAULT_PART_MODELS
}

/// `motion.train_model(..., compare_with, part)`: as above, for the part of the body `part` names
/// (NULL: the whole body). Without a model to compare with, a part's new tree is compared with
/// the untrained model its queries use until it has one.
#[allow(clippy::too_many_arguments)]
#[pg_extern(sql = false)]
fn motion_train_model_part(
    features: Option<Array<'_, &[u8]>>,
    labels: Option<Array<'_, &str>>,
    r: Option<i32>,
    pairs: Option<i32>,
    min_leaf: Option<i32>,
    max_depth: Option<i32>,
    accept_share: Option<f64>,
    threshold_slack: Option<f64>,
    seed: Option<i64>,
    compare_with: Option<i32>,
    part: Option<&str>,
) -> JsonB {
    let part = part.map(|p| Part::parse(p).or_raise());
    train_model(
        features,
        labels,
        TrainOptions {
            part,
            ..options(
                r,
                pairs,
                min_leaf,
                max_depth,
                accept_share,
                threshold_slack,
                seed,
            )
        },
        Some(compare_with),
    )
}

/// Seeds the draw of a check's candidates apart from the training's own draws.
const CHECK_SEED: u64 = 0x636865636b;

fn train_model(
    features: Option<Array<'_, &[u8]>>,
    labels: Option<Array<'_, &str>>,
    options: TrainOptions,
    check: Option<Option<i32>>,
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
    let params = TrainParams::from_options(&options).or_raise();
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
    let check = check.map(|compare_with| {
        let mut rng = Rng::new(params.grow.seed ^ CHECK_SEED);
        let (queries, candidates) = check_sets(&trained.held_out, views.len(), &mut rng);
        let precision = |m: &crate::method::tree::Model| {
            let p = precision_at_10(m, &views, &label_ids, &queries, &candidates).or_raise();
            if p.is_finite() {
                Some(p)
            } else {
                None
            }
        };
        json!({
            "queries": queries.len(),
            "candidates": candidates.len(),
            "precision_at_10": precision(model),
            "compared_model_id": compare_with,
            "compared_precision_at_10": match (compare_with, params.part) {
                (Some(id), _) => precision(&model_by_id(id).model),
                (None, Some(part)) => precision(&Model::untrained_part(part)),
                (None, None) => None,
            },
        })
    });
    JsonB(json!({
        "check": check,
        "params": params.to_json(),
        "part": params.part.map(|p| p.name()),
        "nodes": model.rows(),
        "tree_nodes": model.nodes.len(),
        "tree_leaves": model.leaves(),
        "joint_order": model.joint_order_names(),
        "joint_weights": model.joint_weights().to_vec(),
        "coordinate_weights": model.coordinates.weights(),
        "held_out_accuracy": if trained.held_out_accuracy.is_finite() { Some(trained.held_out_accuracy) } else { None },
        "pairs": trained.train_pairs,
        "held_out_pairs": trained.held_out_pairs,
        "motions": views.len(),
        "classes": ids.len(),
        "seconds": started.elapsed().as_secs_f64(),
    }))
}

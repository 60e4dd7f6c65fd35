//! Cascaded retrieval (docs/method.md, "Cascade and score"): walk the tree for a pair, comparing
//! only the joints on the path, and fold the result into one score, lower = more similar.
//!
//! The score:
//! - a pair the tree calls similar (its leaf is accepted) pays for the trajectory DTW `T` (its
//!   coordinates weighted as the model learnt) and scores `R / (1 + R)`, in [0, 1), with
//!   `R = T + PATH_WEIGHT * mean(d_j)` over the joints on its path (already computed, so free);
//! - a pair the tree rejects never pays for it and scores `1 + (1 - p_leaf) + mean(d_j)` over the
//!   joints on its path, in [1, 3].
//!
//! So every candidate the tree accepts ranks before every one it rejects; the accepted are ranked
//! by the precise trajectory distance (the codes alone rank far worse than DTW on positions),
//! the rejected by how sure the tree is and how far their joints are.

use crate::error::Result;
use crate::method::distance::joint::joint_distance;
use crate::method::distance::trajectory::trajectory_distance_weighted;
use crate::method::tree::Model;
use crate::method::value::trajectory::QUANTUM;
use crate::method::value::view::FeaturesView;

/// Weight of the path's mean joint distance in the re-ranking distance of an accepted pair: 0, as
/// more traded Bandai-2 for HDM05 and loosened the index's bound (bench/results/tuning.md).
pub const PATH_WEIGHT: f64 = 0.0;

/// One node the walk visited.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Visit {
    pub node: usize,
    pub joint: usize,
    pub distance: f64,
    pub threshold: f64,
    pub similar: bool,
}

/// The whole walk of a pair, for `motion_explain`.
#[derive(Clone, Debug, PartialEq)]
pub struct Walk {
    pub visits: Vec<Visit>,
    pub leaf: usize,
    pub share: f64,
    pub accepted: bool,
    /// The trajectory distance, for accepted pairs only.
    pub trajectory: Option<f64>,
    pub score: f64,
}

/// Every pair the tree rejects scores at least this; every pair it accepts, less.
pub const REJECTED_FLOOR: f64 = 1.0;

/// The score of an accepted pair whose re-ranking distance is `r`: `r / (1 + r)`, in [0, 1).
fn accepted_score(r: f64) -> f64 {
    r / (1.0 + r)
}

/// The score of a rejected pair: how unsure its leaf is and how far its path's joints are.
fn rejected_score(leaf_share: f64, mean_path_distance: f64) -> f64 {
    REJECTED_FLOOR + (1.0 - leaf_share) + mean_path_distance
}

/// A lower bound of the score of any pair whose trajectory distance is at least `t`, under any
/// model: an accepted pair scores `accepted_score(t + PATH_WEIGHT * mean d_j)`, which grows with
/// both terms (and the path term is never negative), and a rejected pair at least
/// `REJECTED_FLOOR`. The index's bound is this of its trajectory bound, so the score's shape
/// lives here alone.
pub fn score_lower_bound(t: f64) -> f64 {
    accepted_score(t).min(REJECTED_FLOOR)
}

/// Whether the tree could accept a pair whose joint distances are known only roughly:
/// `sides(joint, threshold)` tells whether that joint's distance could be at most `threshold`
/// (the similar branch) and whether it could be above it (the dissimilar one). Every branch the
/// distances could take is followed, and the answer is whether any of the leaves reached
/// accepts; when it is `false`, the pair scores at least `REJECTED_FLOOR`, whatever the
/// distances really are.
pub fn may_accept(model: &Model, mut sides: impl FnMut(usize, f64) -> (bool, bool)) -> bool {
    // Children come after their parent (`Model::check`), so one pass in order of the nodes
    // marks every node the distances could reach, each node once.
    let mut small = [false; 128];
    let mut large = Vec::new();
    let reached: &mut [bool] = if model.nodes.len() <= small.len() {
        &mut small[..model.nodes.len()]
    } else {
        large.resize(model.nodes.len(), false);
        &mut large
    };
    reached[0] = true;
    for (at, node) in model.nodes.iter().enumerate() {
        if !reached[at] {
            continue;
        }
        let Some(joint) = node.joint else {
            if node.accepted {
                return true;
            }
            continue;
        };
        // As `walk_with` decides: similar when the distance is at most the threshold.
        let (similar, dissimilar) = sides(joint, node.threshold);
        if similar {
            reached[node.similar as usize] = true;
        }
        if dissimilar {
            reached[node.dissimilar as usize] = true;
        }
    }
    false
}

/// The one walk behind `walk` and `score`: from the root to a leaf, computing each node's joint
/// distance once and handing every visit to `visit`; then the leaf's score. Returns the leaf,
/// the trajectory distance where it was paid, and the score.
fn walk_with(
    model: &Model,
    a: &FeaturesView,
    b: &FeaturesView,
    mut visit: impl FnMut(Visit),
) -> Result<(usize, Option<f64>, f64)> {
    let (mut at, mut sum, mut count) = (0usize, 0.0f64, 0usize);
    while let Some(joint) = model.nodes[at].joint {
        let node = &model.nodes[at];
        let distance = joint_distance(a, b, joint);
        let similar = distance <= node.threshold;
        visit(Visit {
            node: at,
            joint,
            distance,
            threshold: node.threshold,
            similar,
        });
        sum += distance;
        count += 1;
        at = if similar {
            node.similar
        } else {
            node.dissimilar
        } as usize;
    }
    let leaf = &model.nodes[at];
    let mean = if count > 0 { sum / count as f64 } else { 0.0 };
    Ok(if leaf.accepted {
        let w = &model.coordinates;
        let t = match crate::method::tracked::tracked_row(a, b) {
            Some((row, true)) => trajectory_distance_weighted(&row, b.trajectory(), QUANTUM, w),
            Some((row, false)) => trajectory_distance_weighted(a.trajectory(), &row, QUANTUM, w),
            None => trajectory_distance_weighted(a.trajectory(), b.trajectory(), QUANTUM, w),
        };
        (at, Some(t), accepted_score(t + PATH_WEIGHT * mean))
    } else {
        (at, None, rejected_score(leaf.share(), mean))
    })
}

/// Walks the tree for a pair and scores it, keeping every visit (for `motion_explain`).
pub fn walk(model: &Model, a: &FeaturesView, b: &FeaturesView) -> Result<Walk> {
    let mut visits = Vec::new();
    let (leaf, trajectory, score) = walk_with(model, a, b, |v| visits.push(v))?;
    let node = &model.nodes[leaf];
    Ok(Walk {
        visits,
        leaf,
        share: node.share(),
        accepted: node.accepted,
        trajectory,
        score,
    })
}

/// The score alone (what `<~>` returns): the same walk, keeping nothing.
pub fn score(model: &Model, a: &FeaturesView, b: &FeaturesView) -> Result<f64> {
    walk_with(model, a, b, |_| {}).map(|(_, _, score)| score)
}

/// The weighted all-joint baseline: `sum_j w_j d_j / sum_j w_j` over all 16 joints.
pub fn all_joint_distance(weights: &[f64; 16], a: &FeaturesView, b: &FeaturesView) -> f64 {
    let mut num = 0.0;
    let mut den = 0.0;
    for (slot, &w) in weights.iter().enumerate() {
        num += w * joint_distance(a, b, slot);
        den += w;
    }
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

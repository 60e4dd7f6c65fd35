//! Cascaded retrieval (docs/method.md, "Cascade and score"): walk the tree for a pair, comparing
//! only the joints on the path, and fold the result into one score, lower = more similar.
//!
//! The score: every pair pays for the trajectory DTW `T` (its coordinates weighted as the model
//! learnt), `R = T + PATH_WEIGHT * mean(d_j)` over the joints on its path (already computed, so
//! free), and
//! - a pair the tree calls similar (its leaf is accepted) scores `R / (1 + R)`, in [0, 1);
//! - a pair the tree rejects scores `R / (1 + R) + REJECTED_PENALTY * (1 - p_leaf)`: the same,
//!   raised by how sure its leaf is that the pair differs.
//!
//! So the tree decides how far a pair's trajectory distance counts against it, not whether it
//! ranks at all: a clip of another performer that the tree wrongly rejects still ranks above
//! pairs it accepts whose trajectories differ more (the codes alone rank far worse than DTW on
//! positions, the trajectory alone a little worse than with the tree's penalty).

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
    /// The weighted trajectory distance.
    pub trajectory: f64,
    pub score: f64,
}

/// How much a rejected pair's score rises, times how sure its leaf is that the pair differs
/// (`1 - p_leaf`): 0.02 to 0.05 ranked new performers' HDM05 clips best (0 ranks by the
/// trajectory alone, 0.2 nearer a rejection that ranks every accepted pair first), Bandai-2 alike
/// at every value (bench/results/coordinate_weights.md, "Rejected pairs ranked by their
/// trajectory too").
pub const REJECTED_PENALTY: f64 = 0.05;

/// The score of an accepted pair whose re-ranking distance is `r`: `r / (1 + r)`, in [0, 1).
fn accepted_score(r: f64) -> f64 {
    r / (1.0 + r)
}

/// What a pair that reaches `leaf` adds to its accepted score: nothing where the leaf accepts,
/// `REJECTED_PENALTY * (1 - p_leaf)` where it rejects.
fn leaf_penalty(leaf: &crate::method::tree::Node) -> f64 {
    if leaf.accepted {
        0.0
    } else {
        REJECTED_PENALTY * (1.0 - leaf.share())
    }
}

/// A lower bound of the score of any pair whose trajectory distance is at least `t`, under any
/// model: every pair scores `accepted_score(t + PATH_WEIGHT * mean d_j)`, which grows with both
/// terms (and the path term is never negative), plus a penalty that is never negative. The
/// index's bound is this of its trajectory bound, so the score's shape lives here alone.
pub fn score_lower_bound(t: f64) -> f64 {
    accepted_score(t)
}

/// The least penalty the tree could give a pair whose joint distances are known only roughly:
/// `sides(joint, threshold)` tells whether that joint's distance could be at most `threshold`
/// (the similar branch) and whether it could be above it (the dissimilar one). Every branch the
/// distances could take is followed, and the answer is the least `leaf_penalty` of the leaves
/// reached: 0 where one of them accepts; otherwise the pair scores at least its accepted score
/// plus that, whatever the distances really are.
pub fn least_penalty(model: &Model, mut sides: impl FnMut(usize, f64) -> (bool, bool)) -> f64 {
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
    let mut least = f64::INFINITY;
    for (at, node) in model.nodes.iter().enumerate() {
        if !reached[at] {
            continue;
        }
        let Some(joint) = node.joint else {
            least = least.min(leaf_penalty(node));
            if least == 0.0 {
                break;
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
    // A tree reaches at least one leaf whatever its distances (`Model::check`); were it not
    // to, nothing is known.
    if least.is_finite() {
        least
    } else {
        0.0
    }
}

/// The tree's descent for a pair: from the root to a leaf, computing each node's joint distance
/// once and handing every visit to `visit`. Returns the leaf and the mean distance of the joints
/// on its path (0 at a root leaf).
fn descend(
    model: &Model,
    a: &FeaturesView,
    b: &FeaturesView,
    mut visit: impl FnMut(Visit),
) -> (usize, f64) {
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
    (at, if count > 0 { sum / count as f64 } else { 0.0 })
}

/// The one walk behind `walk` and `score`: the descent, then the pair's score. Returns the leaf,
/// the trajectory distance and the score.
fn walk_with(
    model: &Model,
    a: &FeaturesView,
    b: &FeaturesView,
    visit: impl FnMut(Visit),
) -> Result<(usize, f64, f64)> {
    let (at, mean) = descend(model, a, b, visit);
    let w = &model.coordinates;
    let t = match crate::method::tracked::tracked_row(a, b) {
        Some((row, true)) => trajectory_distance_weighted(&row, b.trajectory(), QUANTUM, w),
        Some((row, false)) => trajectory_distance_weighted(a.trajectory(), &row, QUANTUM, w),
        None => trajectory_distance_weighted(a.trajectory(), b.trajectory(), QUANTUM, w),
    };
    let score = accepted_score(t + PATH_WEIGHT * mean) + leaf_penalty(&model.nodes[at]);
    Ok((at, t, score))
}

/// Whether the tree calls a pair similar (the leaf it reaches accepts): its decision alone, from
/// the joints on its path, without the trajectory DTW the score pays for.
pub fn accepts(model: &Model, a: &FeaturesView, b: &FeaturesView) -> bool {
    model.nodes[descend(model, a, b, |_| {}).0].accepted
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

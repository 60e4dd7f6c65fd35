//! How well a model ranks labelled motions: the measure a retrain checks itself with
//! (docs/reference.md, "Retraining"). `motion_model_fit` reports the same measure computed in SQL
//! (`sql/install/retrain.sql`), so that a distributed table answers it on its shards.
//!
//! Precision at 10: for each query motion, the share of the 10 motions nearest to it under `<~>`
//! (the query itself left out) that have its label, averaged over the queries.

use crate::error::Result;
use crate::method::distance::cascade::score;
use crate::method::tree::Model;
use crate::method::value::view::FeaturesView;
use crate::rng::Rng;

/// The answers a query's precision counts: the top 10, as users ask for.
pub const TOP: usize = 10;
/// Held-out queries a retrain scores both models with: `motion_model_fit`'s default, and enough
/// that the two models' difference on the same queries is far less noisy than either figure.
pub const CHECK_QUERIES: usize = 200;
/// Motions each check query is ranked against (all of them in smaller libraries): a bounded share
/// of a retrain, at most 200 x 5,000 x 2 scores (the main job's whole retrain of 3,090 clips,
/// check included, takes 6.8 s).
pub const CHECK_CANDIDATES: usize = 5_000;

/// The queries and candidates of a retrain's check: up to `CHECK_QUERIES` of the held-out motions
/// (given spread over the classes), ranked against every motion, or against the queries and a
/// sample of the rest where there are more than `CHECK_CANDIDATES`.
pub fn check_sets(held_out: &[usize], motions: usize, rng: &mut Rng) -> (Vec<usize>, Vec<usize>) {
    let queries: Vec<usize> = held_out.iter().copied().take(CHECK_QUERIES).collect();
    if motions <= CHECK_CANDIDATES {
        return (queries, (0..motions).collect());
    }
    let mut chosen = vec![false; motions];
    for &q in &queries {
        chosen[q] = true;
    }
    let mut candidates = queries.clone();
    while candidates.len() < CHECK_CANDIDATES {
        let m = rng.below(motions);
        if !chosen[m] {
            chosen[m] = true;
            candidates.push(m);
        }
    }
    candidates.sort_unstable();
    (queries, candidates)
}

/// Mean precision at `TOP` of `model` over `queries`, each ranked against `candidates` (indices
/// into `motions`; a query is never its own answer). Ties keep the candidates' order. NaN without
/// queries.
pub fn precision_at_10(
    model: &Model,
    motions: &[FeaturesView],
    labels: &[u32],
    queries: &[usize],
    candidates: &[usize],
) -> Result<f64> {
    let mut total = 0.0;
    let mut scored = 0usize;
    let mut best: Vec<(f64, usize)> = Vec::with_capacity(TOP + 1);
    for &q in queries {
        best.clear();
        for &c in candidates {
            if c == q {
                continue;
            }
            crate::interrupt::check();
            let s = score(model, &motions[q], &motions[c])?;
            if best.len() == TOP && s >= best[TOP - 1].0 {
                continue;
            }
            let at = best.partition_point(|&(b, _)| b <= s);
            best.insert(at, (s, c));
            best.truncate(TOP);
        }
        if !best.is_empty() {
            let hits = best
                .iter()
                .filter(|&&(_, c)| labels[c] == labels[q])
                .count();
            total += hits as f64 / best.len() as f64;
            scored += 1;
        }
    }
    Ok(if scored == 0 {
        f64::NAN
    } else {
        total / scored as f64
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::test_poses::walk_clip;
    use crate::method::tree::{Model, Node};
    use crate::method::value::features::MotionFeatures;

    fn leaf(accepted: bool) -> Node {
        Node {
            joint: None,
            threshold: 0.0,
            similar: 0,
            dissimilar: 0,
            pairs: 10,
            same_pairs: if accepted { 9 } else { 1 },
            accepted,
            gain: 0.0,
        }
    }

    #[test]
    fn the_check_sets_hold_the_queries_and_at_most_the_cap() {
        let mut rng = Rng::new(3);
        let held: Vec<usize> = (0..500).map(|i| i * 7).collect();
        let (q, c) = check_sets(&held, 4000, &mut rng);
        assert_eq!(q.len(), CHECK_QUERIES);
        assert_eq!(c, (0..4000).collect::<Vec<_>>());
        let (q, c) = check_sets(&held, 20_000, &mut rng);
        assert_eq!(c.len(), CHECK_CANDIDATES);
        assert!(q.iter().all(|x| c.binary_search(x).is_ok()));
        assert!(c.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn precision_counts_the_ten_nearest_others() {
        // An accept-everything model ranks by the trajectory distance alone.
        let model = Model::new(vec![leaf(true)]);
        let views: Vec<FeaturesView> = (0..24)
            .map(|i| {
                let clip = walk_clip(40 + i, 30.0, i as u64);
                FeaturesView::owned(
                    MotionFeatures::compute(&clip, 30.0, Default::default()).unwrap(),
                )
            })
            .collect();
        let labels: Vec<u32> = (0..24).map(|i| (i % 3) as u32).collect();
        let all: Vec<usize> = (0..views.len()).collect();
        let p = precision_at_10(&model, &views, &labels, &all, &all).unwrap();
        assert!((0.0..=1.0).contains(&p));
        // With every label the same, every answer is a hit; with all different, none is.
        let same = vec![0u32; views.len()];
        assert_eq!(
            precision_at_10(&model, &views, &same, &all, &all).unwrap(),
            1.0
        );
        let different: Vec<u32> = (0..views.len() as u32).collect();
        assert_eq!(
            precision_at_10(&model, &views, &different, &all, &all).unwrap(),
            0.0
        );
        assert!(precision_at_10(&model, &views, &labels, &[], &all)
            .unwrap()
            .is_nan());
    }
}

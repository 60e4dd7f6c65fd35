//! What a model learns for ranking pairs by their trajectories (docs/method.md, "Re-ranking"): a
//! weight for each of the trajectory's 51 coordinates, by how much more the coordinate differs
//! between motions of different classes than between motions of one class over the training
//! pairs. A coordinate that tells classes apart (a wrist in a wave, a foot in a kick) counts more
//! in the trajectory DTW; one that differs as much within a class (how a performer holds the
//! head) counts less.

use super::Model;
use crate::error::Result;
use crate::method::distance::cascade::accepts;
use crate::method::distance::trajectory::{
    CoordinateWeights, COORDINATE_WEIGHT_TOTAL, MAX_COORDINATE_WEIGHT, MEAN_COORDINATE_WEIGHT,
};
use crate::method::value::trajectory::SAMPLE_WIDTH;
use crate::method::value::view::FeaturesView;
use crate::rng::Rng;

/// How sharply the weights follow the ratio of a coordinate's different-class to same-class
/// differences: 2 ranked the three development protocols best on average of 0.5 to 2
/// (bench/results/coordinate_weights.md).
pub const WEIGHT_POWER: f64 = 2.0;

/// Added to both mean squared differences (in quantum steps squared) so that a coordinate that
/// never moves gets the mean weight, not a ratio of two zeros: a sixteenth of a step squared
/// ranked Bandai-2 better than one step squared, HDM05 alike (bench/results/coordinate_weights.md).
const RATIO_FLOOR: f64 = 0.0625;

/// The most a learnt weight of the whole body's may take: 6 times the mean (48), under the 8 times
/// a stored weight may: at 48 the default-like model ranked above DTW with velocities on all four
/// development protocols with Bandai-2's first answers kept (64 left HDM05 under it, 32 and 40
/// cost Bandai-2 its first answers), the index's new-clip median alike
/// (bench/results/coordinate_weights.md, "the weights' cap"). A part's weights, over fewer
/// coordinates, keep the stored cap.
pub const LEARNT_WEIGHT_CAP: u16 = 6 * MEAN_COORDINATE_WEIGHT;

/// Pairs of training motions drawn for the weights, half of one class and half of two (of which
/// those the tree accepts count): 20,000, five times the tree's, since a pair costs the few joint
/// distances of its walk and a pass over two trajectories.
pub const RANKING_PAIRS: usize = 20_000;

/// Coordinate weights for `model` from the training motions (`members` indexes `motions` and
/// `labels`): over the pairs the tree accepts, those the weights must order among themselves (a
/// pair it rejects ranks behind a penalty), each coordinate's mean squared difference over pairs of
/// different classes against the same over pairs of one class (samples compared at the same time,
/// the trajectories being resampled to one length); raised to `power` (`WEIGHT_POWER` unless the
/// benchmark varies it), scaled to sum to `COORDINATE_WEIGHT_TOTAL` and capped at
/// `LEARNT_WEIGHT_CAP` (a part's at `MAX_COORDINATE_WEIGHT`). The pairs are drawn as the tree's
/// are, from classes chosen uniformly (`pairs::balanced_pairs`). Counting every pair instead, a
/// model learnt on Bandai-2 and HDM05 together weighed what tells the two sources apart, pairs the
/// tree rejects anyway, and ranked HDM05 below uniform weights; counting every pair of one class
/// too changed nothing under the rejection's penalty (bench/results/coordinate_weights.md).
/// Uniform without accepted pairs of both kinds. A model of a part weighs its part's coordinates
/// alone.
pub fn learn_coordinate_weights(
    model: &Model,
    motions: &[FeaturesView],
    labels: &[u32],
    members: &[usize],
    power: f64,
    rng: &mut Rng,
) -> Result<CoordinateWeights> {
    let mut by_class: std::collections::BTreeMap<u32, Vec<usize>> = Default::default();
    for &m in members {
        by_class.entry(labels[m]).or_default().push(m);
    }
    let inside = model.part.map_or([true; SAMPLE_WIDTH], |p| p.coordinates());
    let uniform = CoordinateWeights::within(&inside);
    let classes: Vec<&Vec<usize>> = by_class.values().collect();
    let pairable: Vec<&Vec<usize>> = by_class.values().filter(|v| v.len() >= 2).collect();
    if classes.len() < 2 || pairable.is_empty() {
        return Ok(uniform);
    }
    // Squared differences summed over the accepted pairs of two classes (kind 0) and of one
    // (kind 1), and the samples they summed over.
    let mut sums = [[0f64; SAMPLE_WIDTH]; 2];
    let mut samples = [0f64; 2];
    for k in 0..RANKING_PAIRS {
        crate::interrupt::check();
        let same = k % 2 == 0;
        let (a, b) = if same {
            let class = pairable[rng.below(pairable.len())];
            let a = rng.below(class.len());
            let b = (a + 1 + rng.below(class.len() - 1)) % class.len();
            (class[a], class[b])
        } else {
            let ca = rng.below(classes.len());
            let cb = (ca + 1 + rng.below(classes.len() - 1)) % classes.len();
            (
                classes[ca][rng.below(classes[ca].len())],
                classes[cb][rng.below(classes[cb].len())],
            )
        };
        // The pairs the cascade's walk accepts (its one definition).
        if !accepts(model, &motions[a], &motions[b]) {
            continue;
        }
        let kind = usize::from(same);
        let (ta, tb) = (motions[a].trajectory(), motions[b].trajectory());
        samples[kind] += (ta.len() / SAMPLE_WIDTH) as f64;
        for (k, (x, y)) in ta.iter().zip(tb).enumerate() {
            let d = *x as f64 - *y as f64;
            sums[kind][k % SAMPLE_WIDTH] += d * d;
        }
    }
    if samples[0] == 0.0 || samples[1] == 0.0 {
        return Ok(uniform);
    }
    let ratio: Vec<f64> = (0..SAMPLE_WIDTH)
        .map(|k| {
            let other = sums[0][k] / samples[0] + RATIO_FLOOR;
            let same = sums[1][k] / samples[1] + RATIO_FLOOR;
            if inside[k] {
                (other / same).powf(power)
            } else {
                0.0
            }
        })
        .collect();
    let cap = if model.part.is_none() {
        LEARNT_WEIGHT_CAP
    } else {
        MAX_COORDINATE_WEIGHT
    };
    Ok(CoordinateWeights::new(&apportion_capped(&ratio, cap))
        .expect("apportioned weights are in range"))
}

/// Integer weights in proportion to `shares` (non-negative, not all zero), each at most
/// `MAX_COORDINATE_WEIGHT`: `apportion_capped` at that cap.
pub fn apportion(shares: &[f64]) -> Vec<i64> {
    apportion_capped(shares, MAX_COORDINATE_WEIGHT)
}

/// Integer weights in proportion to `shares` (non-negative, not all zero), each at most `cap`
/// (at most `MAX_COORDINATE_WEIGHT`), summing to `COORDINATE_WEIGHT_TOTAL` exactly (or, where too
/// few shares are positive to reach it, each positive one at the cap): a capped weight's excess
/// goes to the others in proportion, then the largest remainders take the units rounding left. A
/// zero share gets zero (a part's coordinates outside it).
pub fn apportion_capped(shares: &[f64], cap: u16) -> Vec<i64> {
    let cap_units = cap.min(MAX_COORDINATE_WEIGHT) as i64;
    let cap = cap_units as f64;
    let positive = shares.iter().filter(|&&s| s > 0.0).count() as i64;
    let total_units = (COORDINATE_WEIGHT_TOTAL as i64).min(positive * cap_units);
    let total = total_units as f64;
    let mut capped = vec![false; shares.len()];
    let mut exact = vec![0f64; shares.len()];
    // At most one pass per coordinate: each pass caps at least one more, or ends.
    for _ in 0..=shares.len() {
        let free: f64 = shares
            .iter()
            .zip(&capped)
            .filter(|(_, c)| !**c)
            .map(|(s, _)| s)
            .sum();
        let left = total - cap * capped.iter().filter(|c| **c).count() as f64;
        let mut more = false;
        for k in 0..shares.len() {
            exact[k] = if capped[k] {
                cap
            } else if free > 0.0 {
                shares[k] / free * left
            } else {
                left / capped.iter().filter(|c| !**c).count().max(1) as f64
            };
            if !capped[k] && exact[k] > cap {
                capped[k] = true;
                more = true;
            }
        }
        if !more {
            break;
        }
    }
    let mut out: Vec<i64> = exact.iter().map(|e| e.floor() as i64).collect();
    let mut short = total_units - out.iter().sum::<i64>();
    let mut order: Vec<usize> = (0..shares.len()).collect();
    order.sort_by(|&a, &b| {
        (exact[b] - exact[b].floor())
            .total_cmp(&(exact[a] - exact[a].floor()))
            .then(a.cmp(&b))
    });
    for &k in order.iter().cycle() {
        if short == 0 {
            break;
        }
        if out[k] < cap_units && shares[k] > 0.0 {
            out[k] += 1;
            short -= 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apportioned_weights_sum_to_the_total_within_the_cap() {
        for shares in [
            vec![1.0; SAMPLE_WIDTH],
            (0..SAMPLE_WIDTH).map(|k| (k as f64).powi(3)).collect(),
            (0..SAMPLE_WIDTH)
                .map(|k| if k == 7 { 1e9 } else { 1.0 })
                .collect::<Vec<_>>(),
            (0..SAMPLE_WIDTH)
                .map(|k| if k < 3 { 1.0 } else { 0.0 })
                .collect::<Vec<_>>(),
        ] {
            for cap in [MAX_COORDINATE_WEIGHT, LEARNT_WEIGHT_CAP] {
                let w = apportion_capped(&shares, cap);
                // The total, or every positive share at the cap where too few are positive to reach
                // it (a small part's coordinates); a zero share stays zero.
                let positive = shares.iter().filter(|&&s| s > 0.0).count() as i64;
                let total = (COORDINATE_WEIGHT_TOTAL as i64).min(positive * cap as i64);
                assert_eq!(w.iter().sum::<i64>(), total);
                assert!(w.iter().all(|&x| (0..=cap as i64).contains(&x)), "{w:?}");
                // A share far above the rest takes the cap exactly.
                if shares.iter().any(|&s| s > 1e8) {
                    assert_eq!(w.iter().max(), Some(&(cap as i64)), "{w:?}");
                }
                assert!(
                    w.iter().zip(&shares).all(|(&x, &s)| s > 0.0 || x == 0),
                    "{w:?}"
                );
                CoordinateWeights::new(&w).unwrap();
            }
        }
        assert_eq!(
            apportion(&[2.0; 3]),
            apportion_capped(&[2.0; 3], MAX_COORDINATE_WEIGHT)
        );
        assert!(apportion(&[1.0; SAMPLE_WIDTH])
            .iter()
            .all(|&w| w == MEAN_COORDINATE_WEIGHT as i64));
        let rising = apportion(&(0..SAMPLE_WIDTH).map(|k| k as f64).collect::<Vec<_>>());
        assert!(rising.windows(2).all(|p| p[0] <= p[1]), "{rising:?}");
    }
}

//! GiST's page split over decoded keys.

use super::keys::{union_spread, IndexKey};

/// Splits keys into two groups for a GiST page split: the two keys that would waste most space
/// together seed the groups (Guttman's quadratic pick), then the others are ordered by how much
/// more they widen one seed than the other and cut in the middle, so both halves are even (a
/// greedy "join the group you widen least" lets one group swallow everything, which left GiST
/// with pages of one entry).
pub fn pick_split(keys: &[IndexKey]) -> (Vec<usize>, Vec<usize>) {
    let n = keys.len();
    if n < 2 {
        return ((0..n).collect(), Vec::new());
    }
    // Keys of one page compare at one resolution: pairs of samples, where any of them is.
    if keys.iter().any(|k| k.stride != 1) && keys.iter().any(|k| k.stride == 1) {
        let paired: Vec<IndexKey> = keys.iter().map(IndexKey::paired).collect();
        return pick_split(&paired);
    }
    // Keys of one layout are compared cell by cell without allocating (a page split compares every
    // pair); a key that covers everything, or one of another layout, widens anything infinitely.
    let comparable = |a: &IndexKey, b: &IndexKey| {
        !a.covers_everything()
            && !b.covers_everything()
            && a.samples == b.samples
            && a.stride == b.stride
    };
    let spread: Vec<f64> = keys.iter().map(IndexKey::spread).collect();
    let union_spread_of = |a: usize, b: usize| -> f64 {
        if comparable(&keys[a], &keys[b]) {
            union_spread(&keys[a].min, &keys[a].max, &keys[b].min, &keys[b].max) as f64
                * keys[a].stride as f64
        } else {
            f64::INFINITY
        }
    };
    let (mut seed_a, mut seed_b, mut worst) = (0, 1, f64::NEG_INFINITY);
    for a in 0..n {
        for b in a + 1..n {
            let waste = union_spread_of(a, b) - spread[a] - spread[b];
            let waste = if waste.is_nan() { f64::INFINITY } else { waste };
            if waste > worst {
                (seed_a, seed_b, worst) = (a, b, waste);
            }
        }
    }
    let growth = |seed: usize, i: usize| -> f64 {
        if keys[seed].covers_everything() {
            0.0
        } else {
            union_spread_of(seed, i) - spread[seed]
        }
    };
    let mut rest: Vec<(f64, usize)> = (0..n)
        .filter(|&i| i != seed_a && i != seed_b)
        .map(|i| {
            let d = growth(seed_a, i) - growth(seed_b, i);
            (if d.is_nan() { 0.0 } else { d }, i)
        })
        .collect();
    rest.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    let half = n / 2;
    let mut left = vec![seed_a];
    let mut right = vec![seed_b];
    for (_, i) in rest {
        if left.len() < half {
            left.push(i);
        } else {
            right.push(i);
        }
    }
    (left, right)
}

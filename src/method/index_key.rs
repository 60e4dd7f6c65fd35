//! The key of the GiST index over `motion_features`: a box around the trajectories below an index
//! entry, per trajectory sample and coordinate (min and max), and the lower bound of `<~>` that
//! the box gives.
//!
//! The key depends on no model, so a retrain never invalidates an index. Its bound holds under
//! every tree: a pair the tree accepts scores `T / (1 + T)` with `T` the trajectory DTW, a pair it
//! rejects scores at least 1 (see `cascade`), so `min(f(LB_T), 1)` is a lower bound of the score
//! for every value inside the box, where `LB_T` bounds `T` from below: along any warping path each
//! query sample `i` meets some sample `j` of the candidate with `|i - j| <= band`, at a cost of at
//! least the squared distance from the query sample to the box of `j`'s pool. And a path that
//! strays `|i - j|` from the diagonal has taken at least that many horizontal and as many vertical
//! steps, each paying the warping penalty `P`: with `h` such steps each way, every row strays at
//! most `h`, so charging each row `2P |i - j| / n` never charges more than the `2hP` paid. Per row
//! the bound takes the cheapest pool within the band, gap plus charge.
//!
//! Time is pooled: each box covers `POOL` consecutive trajectory samples, which keeps a key under
//! the 512 bytes past which Postgres compresses index tuples (a key decompressed at every visit
//! cost more than the looser bound).
//!
//! Layout (little-endian): u16 key version (1), u16 pooled samples S, u16 coordinates W, u16
//! samples per pool P, then S x W minima (i8) and S x W maxima (i8). A key with S = 0 covers
//! everything.

use super::features_view::FeaturesView;
use super::joint_distance::{trajectory_band, warp_step_penalty};
use super::trajectory::{QUANTUM, SAMPLE_WIDTH};

pub const KEY_VERSION: u16 = 1;
const HEADER: usize = 8;
/// Trajectory samples a box covers: 16 samples pool into 4 boxes, 416 bytes a key.
pub const POOL: usize = 4;

/// A decoded key.
#[derive(Clone, Debug, PartialEq)]
pub struct IndexKey {
    pub samples: usize,
    pub min: Vec<i8>,
    pub max: Vec<i8>,
}

impl IndexKey {
    /// The key that covers everything.
    pub fn everything() -> Self {
        IndexKey {
            samples: 0,
            min: Vec::new(),
            max: Vec::new(),
        }
    }

    /// The key of one value: a box of zero size around its trajectory.
    pub fn of(value: &FeaturesView) -> Self {
        let t = value.trajectory();
        let n = t.len() / SAMPLE_WIDTH;
        let pooled = n.div_ceil(POOL);
        let mut min = vec![i8::MAX; pooled * SAMPLE_WIDTH];
        let mut max = vec![i8::MIN; pooled * SAMPLE_WIDTH];
        for i in 0..n {
            for k in 0..SAMPLE_WIDTH {
                let (p, v) = ((i / POOL) * SAMPLE_WIDTH + k, t[i * SAMPLE_WIDTH + k]);
                min[p] = min[p].min(v);
                max[p] = max[p].max(v);
            }
        }
        IndexKey {
            samples: pooled,
            min,
            max,
        }
    }

    pub fn covers_everything(&self) -> bool {
        self.samples == 0
    }

    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(HEADER + 2 * self.min.len());
        out.extend_from_slice(&KEY_VERSION.to_le_bytes());
        out.extend_from_slice(&(self.samples as u16).to_le_bytes());
        out.extend_from_slice(&(SAMPLE_WIDTH as u16).to_le_bytes());
        out.extend_from_slice(&(POOL as u16).to_le_bytes());
        out.extend(self.min.iter().map(|&v| v as u8));
        out.extend(self.max.iter().map(|&v| v as u8));
        out
    }

    /// Decodes a key; anything malformed reads as the key that covers everything, which keeps
    /// every answer correct (only slower).
    pub fn decode(bytes: &[u8]) -> Self {
        let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]) as usize;
        if bytes.len() < HEADER
            || u16_at(0) != KEY_VERSION as usize
            || u16_at(4) != SAMPLE_WIDTH
            || u16_at(6) != POOL
        {
            return Self::everything();
        }
        let samples = u16_at(2);
        let n = samples * SAMPLE_WIDTH;
        if samples == 0 || bytes.len() != HEADER + 2 * n {
            return Self::everything();
        }
        let as_i8 = |s: &[u8]| s.iter().map(|&b| b as i8).collect::<Vec<i8>>();
        IndexKey {
            samples,
            min: as_i8(&bytes[HEADER..HEADER + n]),
            max: as_i8(&bytes[HEADER + n..]),
        }
    }

    /// The smallest key covering both.
    pub fn union(&self, other: &IndexKey) -> IndexKey {
        if self.covers_everything() || other.covers_everything() || self.samples != other.samples {
            return Self::everything();
        }
        IndexKey {
            samples: self.samples,
            min: self
                .min
                .iter()
                .zip(&other.min)
                .map(|(a, b)| *a.min(b))
                .collect(),
            max: self
                .max
                .iter()
                .zip(&other.max)
                .map(|(a, b)| *a.max(b))
                .collect(),
        }
    }

    /// Sum of the box's widths: how much the key spreads.
    pub fn spread(&self) -> f64 {
        if self.covers_everything() {
            return f64::INFINITY;
        }
        self.min
            .iter()
            .zip(&self.max)
            .map(|(a, b)| (*b as i32 - *a as i32) as f64)
            .sum()
    }

    /// How much covering `other` too would widen this key (GiST's penalty).
    pub fn growth(&self, other: &IndexKey) -> f64 {
        if self.covers_everything() {
            return 0.0;
        }
        let grown = self.union(other);
        if grown.covers_everything() {
            return f64::INFINITY;
        }
        grown.spread() - self.spread()
    }

    /// A lower bound of the (penalised, banded) trajectory DTW between `query` and any value
    /// inside the key, in body scales (0 where nothing can be bounded).
    pub fn trajectory_lower_bound(&self, query: &FeaturesView) -> f64 {
        let t = query.trajectory();
        let n = t.len() / SAMPLE_WIDTH;
        if self.covers_everything() || n == 0 || n.div_ceil(POOL) != self.samples {
            return 0.0;
        }
        let (w, penalty) = (trajectory_band(n), warp_step_penalty(QUANTUM) as u64);
        let mut total = 0u64;
        for i in 0..n {
            let sample = &t[i * SAMPLE_WIDTH..(i + 1) * SAMPLE_WIDTH];
            let (lo, hi) = (i.saturating_sub(w), (i + w).min(n - 1));
            let mut row_best = u64::MAX;
            for pool in lo / POOL..=hi / POOL {
                // The pool's samples within the band, and how far the nearest strays from i.
                let (first, last) = ((pool * POOL).max(lo), (pool * POOL + POOL - 1).min(hi));
                let stray = first.saturating_sub(i) + i.saturating_sub(last);
                // Rounded down, so the charge never exceeds the exact 2P * stray / n.
                let mut cost = 2 * penalty * stray as u64 / n as u64;
                let (mn, mx) = (
                    &self.min[pool * SAMPLE_WIDTH..(pool + 1) * SAMPLE_WIDTH],
                    &self.max[pool * SAMPLE_WIDTH..(pool + 1) * SAMPLE_WIDTH],
                );
                for k in 0..SAMPLE_WIDTH {
                    let q = sample[k] as i32;
                    let gap = (mn[k] as i32 - q).max(q - mx[k] as i32).max(0);
                    cost += (gap * gap) as u64;
                }
                row_best = row_best.min(cost);
            }
            total += row_best;
        }
        (total as f64 / n as f64).sqrt() * QUANTUM as f64
    }

    /// A lower bound of `query <~> v` for every value `v` inside the key, under any model: the
    /// cascade's own bound of its score, of this key's trajectory bound.
    pub fn score_lower_bound(&self, query: &FeaturesView) -> f64 {
        super::cascade::score_lower_bound(self.trajectory_lower_bound(query))
    }
}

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
    let (mut seed_a, mut seed_b, mut worst) = (0, 1, f64::NEG_INFINITY);
    for a in 0..n {
        for b in a + 1..n {
            let waste = keys[a].union(&keys[b]).spread() - keys[a].spread() - keys[b].spread();
            let waste = if waste.is_nan() { f64::INFINITY } else { waste };
            if waste > worst {
                (seed_a, seed_b, worst) = (a, b, waste);
            }
        }
    }
    let mut rest: Vec<(f64, usize)> = (0..n)
        .filter(|&i| i != seed_a && i != seed_b)
        .map(|i| {
            let d = keys[seed_a].growth(&keys[i]) - keys[seed_b].growth(&keys[i]);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::features::MotionFeatures;
    use crate::method::joint_distance::trajectory_distance;
    use crate::method::test_poses::walk_clip;

    fn view(seed: u64, frames: usize) -> FeaturesView<'static> {
        FeaturesView::owned(
            MotionFeatures::compute(&walk_clip(frames, 30.0, seed), 30.0, Default::default())
                .unwrap(),
        )
    }

    #[test]
    fn the_bound_never_exceeds_the_trajectory_distance() {
        let values: Vec<_> = (0..12).map(|s| view(s, 40 + 5 * s as usize)).collect();
        let keys: Vec<IndexKey> = values.iter().map(IndexKey::of).collect();
        let all = keys
            .iter()
            .skip(1)
            .fold(keys[0].clone(), |acc, k| acc.union(k));
        for q in &values {
            for (v, k) in values.iter().zip(&keys) {
                let t = trajectory_distance(q.trajectory(), v.trajectory(), QUANTUM);
                assert!(k.trajectory_lower_bound(q) <= t + 1e-9);
                assert!(all.trajectory_lower_bound(q) <= t + 1e-9);
            }
            // A value's own key bounds its distance to itself by 0.
            assert_eq!(IndexKey::of(q).trajectory_lower_bound(q), 0.0);
        }
        // And the bound is worth having: it separates walks of different lengths and seeds.
        let positive = values
            .iter()
            .flat_map(|q| keys.iter().map(move |k| k.trajectory_lower_bound(q)))
            .filter(|&lb| lb > 0.0)
            .count();
        assert!(positive > values.len() * values.len() / 2, "{positive}");
        assert_eq!(keys[0].samples, 16usize.div_ceil(POOL));
        assert!(
            keys[0].encode().len() < 512,
            "keys stay under Postgres' index compression threshold"
        );
    }

    #[test]
    fn keys_round_trip_and_damage_covers_everything() {
        let k = IndexKey::of(&view(1, 50));
        assert_eq!(IndexKey::decode(&k.encode()), k);
        assert!(IndexKey::decode(&[1, 2, 3]).covers_everything());
        let mut bytes = k.encode();
        bytes.pop();
        assert!(IndexKey::decode(&bytes).covers_everything());
    }

    #[test]
    fn a_split_separates_distinct_groups() {
        let near: Vec<IndexKey> = (0..3).map(|s| IndexKey::of(&view(s, 60))).collect();
        let mut far = view(7, 60);
        // A second group: the same walk scaled up in the trajectory by hand.
        let shifted: Vec<i8> = far
            .trajectory()
            .iter()
            .map(|v| v.saturating_add(60))
            .collect();
        far = FeaturesView::owned(MotionFeatures {
            trajectory: shifted,
            ..MotionFeatures::compute(&walk_clip(60, 30.0, 7), 30.0, Default::default()).unwrap()
        });
        let mut keys = near.clone();
        keys.push(IndexKey::of(&far));
        keys.push(IndexKey::of(&far).union(&IndexKey::of(&far)));
        keys.push(IndexKey::of(&far));
        let (l, r) = pick_split(&keys);
        assert!(!l.is_empty() && !r.is_empty());
        let group_of = |i: usize| l.contains(&i);
        assert_eq!(group_of(0), group_of(1));
        assert_eq!(group_of(1), group_of(2));
        assert_ne!(group_of(0), group_of(3));
    }
}

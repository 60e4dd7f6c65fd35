//! The keys of the GiST index over `motion_features`, and the lower bound of `<~>` each gives.
//!
//! A leaf entry keeps its value's own trajectory, so its bound is the exact trajectory DTW `T`
//! the score would pay. An inner entry keeps a box around the trajectories below it, per
//! trajectory sample and coordinate (min and max), and its bound is the same DTW with each cell's
//! cost the least any value in the box could pay (`joint_distance::box_distance_widened`).
//!
//! Keys depend on no model, so a retrain never invalidates an index. Their bound holds under
//! every tree: a pair the tree accepts scores `T / (1 + T)`, a pair it rejects scores at least 1
//! (see `cascade`), so `min(f(LB_T), 1)` is a lower bound of the score for every value below an
//! entry, where `LB_T <= T` is the key's trajectory bound.
//!
//! Layout (little-endian): u16 key version (2), u16 samples S, u16 coordinates W, u16 kind; a
//! leaf key (kind 0) then holds S x W trajectory bytes (i8), a box (kind 1) S x W minima and
//! S x W maxima (i8). A key with S = 0 covers everything. Keys are stored uncompressed (the key
//! type's storage is `plain`): a key decompressed at every visit would cost more than its bound
//! saves.

use super::features_view::FeaturesView;
use super::format::TRAJECTORY_SAMPLES;
use super::joint_distance::{
    box_distance_widened, trajectory_distance_widened, widen, widen_sample, WideSample, LANES,
};
use super::trajectory::{QUANTUM, SAMPLE_WIDTH};

pub const KEY_VERSION: u16 = 2;
const HEADER: usize = 8;
/// The kind field of a leaf key (one value's trajectory) and of a box.
const LEAF: usize = 0;
const BOX: usize = 1;

/// A key's header fields, read without copying its body.
struct Header {
    samples: usize,
    kind: usize,
}

impl Header {
    /// The header of a well-formed key of this build, or `None` (a key that covers everything).
    fn read(bytes: &[u8]) -> Option<Header> {
        if bytes.len() < HEADER {
            return None;
        }
        let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]) as usize;
        let (samples, width, kind) = (u16_at(2), u16_at(4), u16_at(6));
        let body = samples * SAMPLE_WIDTH * if kind == LEAF { 1 } else { 2 };
        (u16_at(0) == KEY_VERSION as usize
            && width == SAMPLE_WIDTH
            && (kind == LEAF || kind == BOX)
            && (1..=TRAJECTORY_SAMPLES).contains(&samples)
            && bytes.len() == HEADER + body)
            .then_some(Header { samples, kind })
    }
}

fn header(samples: usize, kind: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER + 2 * samples * SAMPLE_WIDTH);
    out.extend_from_slice(&KEY_VERSION.to_le_bytes());
    out.extend_from_slice(&(samples as u16).to_le_bytes());
    out.extend_from_slice(&(SAMPLE_WIDTH as u16).to_le_bytes());
    out.extend_from_slice(&(kind as u16).to_le_bytes());
    out
}

/// Bytes read as the i8 they store.
fn as_i8(bytes: &[u8]) -> &[i8] {
    // SAFETY: i8 and u8 have the same size and alignment, and every bit pattern is valid.
    unsafe { std::slice::from_raw_parts(bytes.as_ptr() as *const i8, bytes.len()) }
}

/// The key a leaf entry keeps for one value: its trajectory.
pub fn leaf_key(value: &FeaturesView) -> Vec<u8> {
    let t = value.trajectory();
    let mut out = header(t.len() / SAMPLE_WIDTH, LEAF);
    out.extend(t.iter().map(|&v| v as u8));
    out
}

/// A box key, decoded: what union, penalty and picksplit work on (a leaf key reads as the box of
/// zero size around its trajectory).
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

    /// The box of zero size around one value's trajectory.
    pub fn of(value: &FeaturesView) -> Self {
        let t = value.trajectory();
        IndexKey {
            samples: t.len() / SAMPLE_WIDTH,
            min: t.to_vec(),
            max: t.to_vec(),
        }
    }

    pub fn covers_everything(&self) -> bool {
        self.samples == 0
    }

    pub fn encode(&self) -> Vec<u8> {
        let mut out = header(self.samples, BOX);
        out.extend(self.min.iter().map(|&v| v as u8));
        out.extend(self.max.iter().map(|&v| v as u8));
        out
    }

    /// Decodes a key (a leaf key as its box); anything malformed reads as the key that covers
    /// everything, which keeps every answer correct (only slower).
    pub fn decode(bytes: &[u8]) -> Self {
        let Some(h) = Header::read(bytes) else {
            return Self::everything();
        };
        let body = as_i8(&bytes[HEADER..]);
        let n = h.samples * SAMPLE_WIDTH;
        let (min, max) = if h.kind == LEAF {
            (body, body)
        } else {
            (&body[..n], &body[n..])
        };
        IndexKey {
            samples: h.samples,
            min: min.to_vec(),
            max: max.to_vec(),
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
}

/// A query made ready for bounding many keys: its trajectory widened once (an index scan bounds
/// thousands of entries with the same query).
#[derive(Clone, Debug)]
pub struct PreparedQuery {
    samples: Vec<WideSample>,
}

impl PreparedQuery {
    pub fn new(query: &FeaturesView) -> Self {
        PreparedQuery {
            samples: widen(query.trajectory()),
        }
    }

    /// A lower bound of the (penalised, banded) trajectory DTW between the query and any value
    /// below the key, in body scales: that DTW itself for a leaf key, 0 where nothing can be
    /// bounded (a damaged key, or one of another layout).
    pub fn trajectory_lower_bound(&self, key: &[u8]) -> f64 {
        let n = self.samples.len();
        let Some(h) = Header::read(key).filter(|h| h.samples == n) else {
            return 0.0;
        };
        let body = as_i8(&key[HEADER..]);
        if h.kind == LEAF {
            return trajectory_distance_widened(&self.samples, body, QUANTUM);
        }
        let mut min = [[0i16; LANES]; TRAJECTORY_SAMPLES];
        let mut max = [[0i16; LANES]; TRAJECTORY_SAMPLES];
        let (lows, highs) = body.split_at(n * SAMPLE_WIDTH);
        for (j, (lo, hi)) in lows
            .chunks_exact(SAMPLE_WIDTH)
            .zip(highs.chunks_exact(SAMPLE_WIDTH))
            .enumerate()
        {
            min[j] = widen_sample(lo);
            max[j] = widen_sample(hi);
        }
        box_distance_widened(&self.samples, &min[..n], &max[..n], QUANTUM)
    }

    /// A lower bound of `query <~> v` for every value `v` below the key, under any model: the
    /// cascade's own bound of its score, of this key's trajectory bound.
    pub fn score_lower_bound(&self, key: &[u8]) -> f64 {
        super::cascade::score_lower_bound(self.trajectory_lower_bound(key))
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
                let prepared = PreparedQuery::new(q);
                assert!(prepared.trajectory_lower_bound(&k.encode()) <= t + 1e-9);
                assert!(prepared.trajectory_lower_bound(&all.encode()) <= t + 1e-9);
                // A leaf's bound is the distance itself, to the last bit, and so is that of a box
                // of zero size.
                assert_eq!(prepared.trajectory_lower_bound(&leaf_key(v)), t);
                assert_eq!(prepared.trajectory_lower_bound(&k.encode()), t);
            }
            // A value's own key bounds its distance to itself by 0.
            assert_eq!(
                PreparedQuery::new(q).trajectory_lower_bound(&IndexKey::of(q).encode()),
                0.0
            );
        }
        // And the bound is worth having: it separates walks of different lengths and seeds.
        let positive = values
            .iter()
            .flat_map(|q| {
                let prepared = PreparedQuery::new(q);
                keys.iter()
                    .map(move |k| prepared.trajectory_lower_bound(&k.encode()))
            })
            .filter(|&lb| lb > 0.0)
            .count();
        assert!(positive > values.len() * values.len() / 2, "{positive}");
        assert_eq!(keys[0].samples, 16);
        assert_eq!(keys[0].encode().len(), 8 + 2 * 16 * SAMPLE_WIDTH);
        assert_eq!(leaf_key(&values[0]).len(), 8 + 16 * SAMPLE_WIDTH);
    }

    #[test]
    fn keys_round_trip_and_damage_covers_everything() {
        let v = view(1, 50);
        let k = IndexKey::of(&v);
        assert_eq!(IndexKey::decode(&k.encode()), k);
        // A leaf key reads as its value's box where boxes are needed.
        assert_eq!(IndexKey::decode(&leaf_key(&v)), k);
        assert!(IndexKey::decode(&[1, 2, 3]).covers_everything());
        let prepared = PreparedQuery::new(&view(2, 70));
        for mut bytes in [k.encode(), leaf_key(&v)] {
            bytes.pop();
            assert!(IndexKey::decode(&bytes).covers_everything());
            assert_eq!(prepared.trajectory_lower_bound(&bytes), 0.0);
        }
        // Keys of another layout version bound nothing (an index to rebuild, never a wrong answer).
        let mut old = leaf_key(&v);
        old[0] = 1;
        assert_eq!(prepared.trajectory_lower_bound(&old), 0.0);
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

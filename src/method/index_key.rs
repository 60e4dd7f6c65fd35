//! The keys of the GiST index over `motion_features`, and the lower bound of `<~>` each gives.
//!
//! A leaf entry keeps its value's own trajectory, so its bound is the exact trajectory DTW `T`
//! the score would pay. An inner entry keeps a box around the trajectories below it, per
//! trajectory sample and coordinate (min and max), and its bound is the same DTW with each cell's
//! cost the least any value in the box could pay (`joint_distance::box_distance_widened`).
//!
//! A wide box, as the boxes high in the tree are, is kept at half the time resolution: one row of
//! minima and maxima for each pair of consecutive samples (sample `j` of every value below lies
//! in row `j / STRIDE`, so the bound still holds). That halves its size where merging the pairs
//! widens the box by little (`COARSE_SLACK`), so an upper page holds twice the entries: the tree
//! is shallower, an insert touches fewer pages and keys, and a scan descends through fewer boxes,
//! while the boxes near the leaves, which decide which rows a scan reads, stay sharp.
//!
//! Keys depend on no model, so a retrain never invalidates an index. Their bound holds under
//! every tree: a pair the tree accepts scores `T / (1 + T)`, a pair it rejects scores at least 1
//! (see `cascade`), so `min(f(LB_T), 1)` is a lower bound of the score for every value below an
//! entry, where `LB_T <= T` is the key's trajectory bound.
//!
//! Layout (little-endian): u16 key version (3), u16 samples S, u16 coordinates W, u16 kind; a
//! leaf key (kind 0) then holds S x W trajectory bytes (i8), a box (kind 1) S x W minima and
//! S x W maxima, a box of sample pairs (kind 2) S/STRIDE x W minima and maxima. A key with S = 0
//! covers everything. Keys are stored uncompressed (the key type's storage is `plain`): a key
//! decompressed at every visit would cost more than its bound saves.

use super::features_view::FeaturesView;
use super::format::TRAJECTORY_SAMPLES;
use super::joint_distance::{
    box_distance_widened, trajectory_distance_widened, widen, widen_sample, WideSample, LANES,
};
use super::trajectory::{QUANTUM, SAMPLE_WIDTH};

pub const KEY_VERSION: u16 = 3;
const HEADER: usize = 8;
/// The kind field of a leaf key (one value's trajectory), of a box, and of a box of sample pairs.
const LEAF: usize = 0;
const BOX: usize = 1;
const PAIRS: usize = 2;
/// Trajectory samples a row of a box of sample pairs covers.
pub const STRIDE: usize = 2;
/// A box is stored as a box of sample pairs when that widens it by at most this share of its
/// spread: 0.1 kept the boxes a scan bounds near the leaves sharp and halved the upper ones
/// (bench/results/index_tuning.md, "Boxes of sample pairs").
pub const COARSE_SLACK: f64 = 0.25;
/// Cells of a box's minima (or maxima) at the stored trajectory's sample count.
const CELLS: usize = TRAJECTORY_SAMPLES * SAMPLE_WIDTH;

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
        let body = match kind {
            LEAF => samples * SAMPLE_WIDTH,
            BOX => 2 * samples * SAMPLE_WIDTH,
            _ => 2 * samples / STRIDE * SAMPLE_WIDTH,
        };
        (u16_at(0) == KEY_VERSION as usize
            && width == SAMPLE_WIDTH
            && kind <= PAIRS
            && (1..=TRAJECTORY_SAMPLES).contains(&samples)
            && (kind != PAIRS || samples.is_multiple_of(STRIDE))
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

/// A box on the stack: its rows (one a sample, or one a pair of samples when `stride` is 2) of
/// minima and maxima, in the first `cells()` cells.
#[derive(Clone)]
struct Rows {
    samples: usize,
    stride: usize,
    min: [i8; CELLS],
    max: [i8; CELLS],
}

impl Rows {
    fn cells(&self) -> usize {
        self.samples / self.stride * SAMPLE_WIDTH
    }

    /// The same box at half the time resolution (itself when it already is).
    fn paired(&self) -> Rows {
        if self.stride == STRIDE {
            return self.clone();
        }
        let mut out = Rows {
            samples: self.samples,
            stride: STRIDE,
            min: [0; CELLS],
            max: [0; CELLS],
        };
        let cells = out.cells();
        let pairs = (self.min[..self.cells()].chunks_exact(STRIDE * SAMPLE_WIDTH))
            .zip(self.max[..self.cells()].chunks_exact(STRIDE * SAMPLE_WIDTH));
        for (row, (lo, hi)) in pairs.enumerate() {
            let at = row * SAMPLE_WIDTH;
            for c in 0..SAMPLE_WIDTH {
                out.min[at + c] = lo[c].min(lo[SAMPLE_WIDTH + c]);
                out.max[at + c] = hi[c].max(hi[SAMPLE_WIDTH + c]);
            }
        }
        debug_assert!(cells <= CELLS);
        out
    }

    /// Sum of the widths over the samples the box covers (a row of pairs counts for each).
    fn spread(&self) -> i64 {
        let c = self.cells();
        union_spread(
            &self.min[..c],
            &self.max[..c],
            &self.min[..c],
            &self.max[..c],
        ) as i64
            * self.stride as i64
    }

    /// Widens this box to cover `other` too (a box of the same resolution).
    fn cover(&mut self, other: &Rows) {
        let c = self.cells();
        let lows = self.min[..c].iter_mut().zip(&other.min[..c]);
        lows.for_each(|(x, &y)| *x = (*x).min(y));
        let highs = self.max[..c].iter_mut().zip(&other.max[..c]);
        highs.for_each(|(x, &y)| *x = (*x).max(y));
    }

    /// This box and `other` at one resolution (pairs where either is).
    fn common(self, other: Rows) -> (Rows, Rows) {
        if self.stride == other.stride {
            (self, other)
        } else {
            (self.paired(), other.paired())
        }
    }

    /// The box as it is stored: as a box of sample pairs where that widens it by at most
    /// `COARSE_SLACK` of its spread.
    fn encode(&self) -> Vec<u8> {
        let kept = if self.stride == 1 {
            let paired = self.paired();
            let fine = self.spread();
            if fine > 0 && paired.spread() as f64 <= fine as f64 * (1.0 + COARSE_SLACK) {
                paired
            } else {
                self.clone()
            }
        } else {
            self.clone()
        };
        let mut out = header(kept.samples, if kept.stride == 1 { BOX } else { PAIRS });
        let c = kept.cells();
        out.extend(kept.min[..c].iter().map(|&v| v as u8));
        out.extend(kept.max[..c].iter().map(|&v| v as u8));
        out
    }
}

/// The box of a key (a leaf key as the box of zero size around its trajectory), or `None` for a
/// key that covers everything.
fn rows_of(bytes: &[u8]) -> Option<Rows> {
    let h = Header::read(bytes)?;
    let body = as_i8(&bytes[HEADER..]);
    let mut rows = Rows {
        samples: h.samples,
        stride: if h.kind == PAIRS { STRIDE } else { 1 },
        min: [0; CELLS],
        max: [0; CELLS],
    };
    let cells = rows.cells();
    if h.kind == LEAF {
        rows.min[..cells].copy_from_slice(body);
        rows.max[..cells].copy_from_slice(body);
    } else {
        rows.min[..cells].copy_from_slice(&body[..cells]);
        rows.max[..cells].copy_from_slice(&body[cells..]);
    }
    Some(rows)
}

/// A box key, decoded: what picksplit works on (a leaf key reads as the box of zero size around
/// its trajectory).
#[derive(Clone, Debug, PartialEq)]
pub struct IndexKey {
    /// Trajectory samples of the values below.
    pub samples: usize,
    /// Samples a row covers: 1, or `STRIDE` for a box of sample pairs.
    pub stride: usize,
    pub min: Vec<i8>,
    pub max: Vec<i8>,
}

impl IndexKey {
    /// The key that covers everything.
    pub fn everything() -> Self {
        IndexKey {
            samples: 0,
            stride: 1,
            min: Vec::new(),
            max: Vec::new(),
        }
    }

    /// The box of zero size around one value's trajectory.
    pub fn of(value: &FeaturesView) -> Self {
        IndexKey::decode(&leaf_key(value))
    }

    pub fn covers_everything(&self) -> bool {
        self.samples == 0
    }

    fn rows(&self) -> Rows {
        let mut r = Rows {
            samples: self.samples,
            stride: self.stride,
            min: [0; CELLS],
            max: [0; CELLS],
        };
        r.min[..self.min.len()].copy_from_slice(&self.min);
        r.max[..self.max.len()].copy_from_slice(&self.max);
        r
    }

    fn from_rows(r: &Rows) -> Self {
        IndexKey {
            samples: r.samples,
            stride: r.stride,
            min: r.min[..r.cells()].to_vec(),
            max: r.max[..r.cells()].to_vec(),
        }
    }

    /// The same box at half the time resolution.
    pub fn paired(&self) -> Self {
        if self.covers_everything() {
            return self.clone();
        }
        Self::from_rows(&self.rows().paired())
    }

    /// The box as it is stored (at half the time resolution where that costs it little).
    pub fn encode(&self) -> Vec<u8> {
        if self.covers_everything() {
            return header(0, BOX);
        }
        self.rows().encode()
    }

    /// Decodes a key (a leaf key as its box); anything malformed reads as the key that covers
    /// everything, which keeps every answer correct (only slower).
    pub fn decode(bytes: &[u8]) -> Self {
        rows_of(bytes).map_or_else(Self::everything, |r| Self::from_rows(&r))
    }

    /// The smallest key covering both (at the coarser of their resolutions).
    pub fn union(&self, other: &IndexKey) -> IndexKey {
        if self.covers_everything() || other.covers_everything() || self.samples != other.samples {
            return Self::everything();
        }
        let (mut u, b) = self.rows().common(other.rows());
        u.cover(&b);
        Self::from_rows(&u)
    }

    /// Sum of the box's widths over the samples it covers: how much the key spreads.
    pub fn spread(&self) -> f64 {
        if self.covers_everything() {
            return f64::INFINITY;
        }
        self.rows().spread() as f64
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
        grown.spread() - self.paired_like(&grown).spread()
    }

    /// This key at the resolution of `like`.
    fn paired_like(&self, like: &IndexKey) -> IndexKey {
        if like.stride == self.stride {
            self.clone()
        } else {
            self.paired()
        }
    }
}

/// `IndexKey::decode(original).growth(&IndexKey::decode(new))`, read straight from the keys'
/// bytes: GiST asks it of every entry on every page an insert passes, so it allocates nothing.
/// The growth of a box is how far the new key reaches below its minima and above its maxima,
/// over the samples they cover.
pub fn growth_of(original: &[u8], new: &[u8]) -> f64 {
    let Some(o) = rows_of(original) else {
        return 0.0;
    };
    let Some(n) = rows_of(new).filter(|n| n.samples == o.samples) else {
        return f64::INFINITY;
    };
    let (o, n) = o.common(n);
    let c = o.cells();
    ((excess(&o.min[..c], &n.min[..c]) + excess(&n.max[..c], &o.max[..c])) as i64 * o.stride as i64)
        as f64
}

/// `sum(max(0, a - b))` over two byte rows of one key layout (at most 1,632 cells of at most
/// 255 each, so an i32 holds it).
fn excess(a: &[i8], b: &[i8]) -> i32 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above (the check is cached after the first).
        return unsafe { excess_avx2(a, b) };
    }
    excess_portable(a, b)
}

/// The same code compiled for AVX2: GiST's penalty, which an insert asks of every entry of every
/// page it passes, is most of this sum (perf over one-hour takes cut with the index present).
///
/// # Safety
/// The CPU must have AVX2 (`is_x86_feature_detected!("avx2")`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn excess_avx2(a: &[i8], b: &[i8]) -> i32 {
    excess_portable(a, b)
}

#[inline(always)]
fn excess_portable(a: &[i8], b: &[i8]) -> i32 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (x as i16 - y as i16).max(0) as i32)
        .sum()
}

/// `sum(max(a, b) - min(c, d))` over four byte rows: the spread of the union of two boxes.
fn union_spread(amin: &[i8], amax: &[i8], bmin: &[i8], bmax: &[i8]) -> i32 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { union_spread_avx2(amin, amax, bmin, bmax) };
    }
    union_spread_portable(amin, amax, bmin, bmax)
}

/// The same code compiled for AVX2 (a page split compares every pair of its keys).
///
/// # Safety
/// The CPU must have AVX2 (`is_x86_feature_detected!("avx2")`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn union_spread_avx2(amin: &[i8], amax: &[i8], bmin: &[i8], bmax: &[i8]) -> i32 {
    union_spread_portable(amin, amax, bmin, bmax)
}

#[inline(always)]
fn union_spread_portable(amin: &[i8], amax: &[i8], bmin: &[i8], bmax: &[i8]) -> i32 {
    amin.iter()
        .zip(bmin)
        .zip(amax.iter().zip(bmax))
        .map(|((&lo1, &lo2), (&hi1, &hi2))| (hi1.max(hi2) as i16 - lo1.min(lo2) as i16) as i32)
        .sum()
}

/// The encoded box covering every key of `keys` (as `IndexKey::union` of their decodings, folded,
/// and stored as `IndexKey::encode` stores it), made in one pass over their bytes.
pub fn union_of<'a>(keys: impl IntoIterator<Item = &'a [u8]>) -> Vec<u8> {
    let mut keys = keys.into_iter();
    let Some(mut acc) = keys.next().and_then(rows_of) else {
        return IndexKey::everything().encode();
    };
    for key in keys {
        let Some(k) = rows_of(key).filter(|k| k.samples == acc.samples) else {
            return IndexKey::everything().encode();
        };
        let (a, k) = acc.common(k);
        acc = a;
        acc.cover(&k);
    }
    acc.encode()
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
        // Sample j reads row j / stride.
        let stride = if h.kind == PAIRS { STRIDE } else { 1 };
        let mut min = [[0i16; LANES]; TRAJECTORY_SAMPLES];
        let mut max = [[0i16; LANES]; TRAJECTORY_SAMPLES];
        let (lows, highs) = body.split_at(n / stride * SAMPLE_WIDTH);
        for (row, (lo, hi)) in lows
            .chunks_exact(SAMPLE_WIDTH)
            .zip(highs.chunks_exact(SAMPLE_WIDTH))
            .enumerate()
        {
            let (lo, hi) = (widen_sample(lo), widen_sample(hi));
            for j in row * stride..(row + 1) * stride {
                min[j] = lo;
                max[j] = hi;
            }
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
                // A leaf's bound is the distance itself, to the last bit.
                assert_eq!(prepared.trajectory_lower_bound(&leaf_key(v)), t);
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
        // A box of one value stays at full resolution; a box that pairing its samples widens by
        // at most COARSE_SLACK is stored as sample pairs, half a full box's size (a leaf key's).
        assert_eq!(keys[0].encode().len(), 8 + 2 * 16 * SAMPLE_WIDTH);
        let paired_costs = all.paired().spread() / all.spread() - 1.0;
        let stored = if paired_costs <= COARSE_SLACK {
            8 + 2 * 16 / STRIDE * SAMPLE_WIDTH
        } else {
            8 + 2 * 16 * SAMPLE_WIDTH
        };
        assert_eq!(
            all.encode().len(),
            stored,
            "pairing widens it by {paired_costs}"
        );
        let wide = IndexKey {
            min: vec![-100; 16 * SAMPLE_WIDTH],
            max: vec![100; 16 * SAMPLE_WIDTH],
            ..all.clone()
        }
        .union(&all);
        assert_eq!(wide.encode().len(), 8 + 2 * 16 / STRIDE * SAMPLE_WIDTH);
        assert_eq!(leaf_key(&values[0]).len(), 8 + 16 * SAMPLE_WIDTH);
        for q in &values {
            let t_all = PreparedQuery::new(q).trajectory_lower_bound(&all.encode());
            let t_fine = PreparedQuery::new(q).trajectory_lower_bound(&{
                let mut fine = header(16, BOX);
                fine.extend(all.min.iter().chain(&all.max).map(|&v| v as u8));
                fine
            });
            assert!(t_all <= t_fine + 1e-9);
        }
    }

    #[test]
    fn the_split_is_the_one_the_decoded_keys_give() {
        // The split as it was written first, over decoded keys and their allocated unions.
        fn reference(keys: &[IndexKey]) -> (Vec<usize>, Vec<usize>) {
            let n = keys.len();
            let (mut seed_a, mut seed_b, mut worst) = (0, 1, f64::NEG_INFINITY);
            for a in 0..n {
                for b in a + 1..n {
                    let waste =
                        keys[a].union(&keys[b]).spread() - keys[a].spread() - keys[b].spread();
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
            let (mut left, mut right) = (vec![seed_a], vec![seed_b]);
            for (_, i) in rest {
                if left.len() < n / 2 {
                    left.push(i)
                } else {
                    right.push(i)
                }
            }
            (left, right)
        }
        let values: Vec<_> = (0..14).map(|s| view(s, 30 + 9 * s as usize)).collect();
        let mut keys: Vec<IndexKey> = values.iter().map(IndexKey::of).collect();
        keys.push(keys[2].union(&keys[9]));
        for n in [2, 3, 7, keys.len()] {
            assert_eq!(pick_split(&keys[..n]), reference(&keys[..n]), "{n} keys");
        }
        keys.push(IndexKey::everything());
        assert_eq!(pick_split(&keys), reference(&keys));
    }

    #[test]
    fn growth_and_union_from_bytes_are_those_of_the_decoded_keys() {
        let values: Vec<_> = (0..6).map(|s| view(s, 40 + 7 * s as usize)).collect();
        let mut keys: Vec<Vec<u8>> = values.iter().map(leaf_key).collect();
        keys.push(
            IndexKey::of(&values[0])
                .union(&IndexKey::of(&values[3]))
                .encode(),
        );
        keys.push(vec![1, 2, 3]);
        for a in &keys {
            for b in &keys {
                let decoded = IndexKey::decode(a).growth(&IndexKey::decode(b));
                assert_eq!(growth_of(a, b), decoded);
            }
        }
        let slices: Vec<&[u8]> = keys[..7].iter().map(|k| k.as_slice()).collect();
        let folded = slices[1..]
            .iter()
            .fold(IndexKey::decode(slices[0]), |acc, k| {
                acc.union(&IndexKey::decode(k))
            });
        assert_eq!(union_of(slices.iter().copied()), folded.encode());
        assert!(IndexKey::decode(&union_of(keys.iter().map(|k| k.as_slice()))).covers_everything());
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

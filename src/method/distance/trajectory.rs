//! The trajectory distance that re-ranks the candidates the tree calls similar (docs/method.md,
//! "Re-ranking"), and its bound for a box of trajectories, which the index computes
//! ("Index"): penalised banded DTW over the compact body-normalised trajectories.

use super::dtw::{banded_dtw, OUTSIDE_BAND};
use crate::method::value::format::TRAJECTORY_SAMPLES;
use crate::method::value::trajectory::SAMPLE_WIDTH;

/// Lanes of a widened trajectory sample: 51 coordinates padded to 64, so the squared distance is
/// four 16-lane integer multiply-adds.
pub const LANES: usize = 64;

/// The bytes a trajectory (or a box's rows) read in place needs after its last sample: the lanes
/// past that sample's coordinates that a window of up to `LANES` lanes from within it reaches.
/// Those lanes weigh 0, so whatever they hold costs nothing.
pub const PADDING: usize = LANES - SAMPLE_WIDTH;

/// One trajectory sample widened to `LANES` i16 lanes (the padding lanes zero).
pub type WideSample = [i16; LANES];

/// A trajectory's samples widened to `LANES` i16 lanes each, for comparing one trajectory with
/// many: the index keeps its query's this way.
#[inline(always)]
pub fn widen(t: &[i8]) -> Vec<WideSample> {
    t.chunks_exact(SAMPLE_WIDTH).map(widen_sample).collect()
}

#[inline(always)]
pub fn widen_sample(sample: &[i8]) -> WideSample {
    let mut row = [0i16; LANES];
    for (lane, v) in row.iter_mut().zip(sample) {
        *lane = *v as i16;
    }
    row
}

/// Mean weight of a coordinate in the re-ranking DTW: the unit of `CoordinateWeights`. Eight
/// gives the learnt weights steps of an eighth of the mean and keeps every sum within the DTW's
/// range (the assertion below).
pub const MEAN_COORDINATE_WEIGHT: u16 = 8;
/// The most weight one coordinate may have: eight times the mean ranked Bandai-2 across styles
/// better than four, HDM05 alike (bench/results/coordinate_weights.md).
pub const MAX_COORDINATE_WEIGHT: u16 = 8 * MEAN_COORDINATE_WEIGHT;
/// What a model's coordinate weights sum to, always: so the distance's unit never changes.
pub const COORDINATE_WEIGHT_TOTAL: u32 = SAMPLE_WIDTH as u32 * MEAN_COORDINATE_WEIGHT as u32;

// The weighted DTW's sums fit below the cells outside its band: a cell costs at most the total
// weight times the largest squared difference of two i8 coordinates, a path has at most
// 2 x 16 - 1 cells and as many warping steps (a step costs `warp_step_penalty` times the mean
// weight, 400 at the stored quantum, well below the 4,096 counted here).
const _: () = assert!(
    (2 * TRAJECTORY_SAMPLES as u64 - 1)
        * (COORDINATE_WEIGHT_TOTAL as u64 * 255 * 255 + 4096 * MEAN_COORDINATE_WEIGHT as u64)
        < OUTSIDE_BAND as u64
);
// And a weighted difference fits an i16 lane (the multiply-add below).
const _: () = assert!(255 * MAX_COORDINATE_WEIGHT as i32 <= i16::MAX as i32);

/// The weights of the re-ranking DTW's 51 coordinates, which a model learns from its training
/// pairs (docs/method.md, "Re-ranking"): the local cost of two samples is
/// `sum_k w_k (a_k - b_k)^2 / MEAN_COORDINATE_WEIGHT`, so equal weights give the unweighted
/// distance to the last bit. Non-negative, each at most `MAX_COORDINATE_WEIGHT`, summing to
/// `COORDINATE_WEIGHT_TOTAL` for the whole body; a part's are zero outside its joints and sum to
/// the total or, for a part too small to reach it, to less (never to zero).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CoordinateWeights {
    /// The weights widened to `LANES` lanes, the padding lanes zero.
    lanes: WideSample,
    /// The lanes the weights use: `width` lanes (16, 32, 48 or 64) from `start`, every lane
    /// outside them weighing 0 (`window`), so the DTWs cost those alone. A part's joints lie in
    /// few neighbouring rows: the legs' and the head and hands' in 32 lanes, an arm's in 16.
    start: u8,
    width: u8,
}

impl CoordinateWeights {
    /// Every coordinate at the mean weight: the unweighted distance.
    pub const UNIFORM: CoordinateWeights = {
        let mut lanes = [0i16; LANES];
        let mut k = 0;
        while k < SAMPLE_WIDTH {
            lanes[k] = MEAN_COORDINATE_WEIGHT as i16;
            k += 1;
        }
        CoordinateWeights {
            lanes,
            start: 0,
            width: LANES as u8,
        }
    };

    /// Checked weights: 51 of them, each in `0..=MAX_COORDINATE_WEIGHT`, summing to at least 1
    /// and at most `COORDINATE_WEIGHT_TOTAL`.
    pub fn new(weights: &[i64]) -> Result<Self, String> {
        if weights.len() != SAMPLE_WIDTH {
            return Err(format!(
                "{} coordinate weights, a model has {SAMPLE_WIDTH}",
                weights.len()
            ));
        }
        if let Some(w) = weights
            .iter()
            .find(|w| !(0..=MAX_COORDINATE_WEIGHT as i64).contains(*w))
        {
            return Err(format!(
                "a coordinate weight of {w}, they lie in 0..{MAX_COORDINATE_WEIGHT}"
            ));
        }
        let total: i64 = weights.iter().sum();
        if !(1..=COORDINATE_WEIGHT_TOTAL as i64).contains(&total) {
            return Err(format!(
                "coordinate weights summing to {total}, they sum to 1 to {COORDINATE_WEIGHT_TOTAL}"
            ));
        }
        let mut lanes = [0i16; LANES];
        for (lane, &w) in lanes.iter_mut().zip(weights) {
            *lane = w as i16;
        }
        let (start, width) = window(&lanes);
        Ok(CoordinateWeights {
            lanes,
            start: start as u8,
            width: width as u8,
        })
    }

    /// Equal weights on the coordinates `inside` sets (at least one), zero elsewhere, as near the
    /// mean as the cap lets them sum to the total.
    pub fn within(inside: &[bool; SAMPLE_WIDTH]) -> Self {
        let n = inside.iter().filter(|&&i| i).count().max(1) as u32;
        let total = COORDINATE_WEIGHT_TOTAL.min(n * MAX_COORDINATE_WEIGHT as u32);
        // The units left by dividing go one each to the first coordinates inside.
        let (each, left) = (total / n, total % n);
        let mut weights = [0i64; SAMPLE_WIDTH];
        for (rank, k) in (0..SAMPLE_WIDTH).filter(|&k| inside[k]).enumerate() {
            weights[k] = i64::from(each + u32::from((rank as u32) < left));
        }
        CoordinateWeights::new(&weights).expect("equal weights within range")
    }

    /// Which of the 51 coordinates weigh anything.
    pub fn weighed(&self) -> [bool; SAMPLE_WIDTH] {
        std::array::from_fn(|k| self.lanes[k] != 0)
    }

    /// The 51 weights.
    pub fn weights(&self) -> Vec<i64> {
        self.lanes[..SAMPLE_WIDTH]
            .iter()
            .map(|&w| w as i64)
            .collect()
    }
}

/// The fewest lanes, a whole number of 16-lane vectors, that hold every weight that is not 0:
/// `(start, width)`, starting at the first such weight (earlier where the window would end past
/// the last lane).
fn window(weights: &WideSample) -> (usize, usize) {
    lanes_holding(&std::array::from_fn(|k| weights[k] != 0))
}

/// The fewest lanes, a whole number of 16-lane vectors, that hold every lane `needed` sets:
/// `(start, width)`, starting at the first such lane (earlier where the window would end past the
/// last lane); every lane where none is set.
pub fn lanes_holding(needed: &[bool; LANES]) -> (usize, usize) {
    let Some(first) = needed.iter().position(|&n| n) else {
        return (0, LANES);
    };
    let last = needed.iter().rposition(|&n| n).unwrap_or(first);
    let width = (last + 1 - first).next_multiple_of(16);
    (first.min(LANES - width), width)
}

/// `$body` with `$L` a constant of the window's width `$width` (16, 32, 48 or 64 lanes, as
/// `window` gives it), so that the lane loops inside have fixed counts the compiler unrolls into
/// vector operations.
macro_rules! with_window {
    ($width:expr, $L:ident => $body:expr) => {
        match $width {
            16 => {
                const $L: usize = 16;
                $body
            }
            32 => {
                const $L: usize = 32;
                $body
            }
            48 => {
                const $L: usize = 48;
                $body
            }
            _ => {
                const $L: usize = LANES;
                $body
            }
        }
    };
}

/// Weighted squared distance between a widened sample `a` and a sample `b` read as stored, over
/// `L` lanes from `start` (`b` holding at least `L` coordinates from there; every other lane
/// weighs 0, whatever it reads), in `MEAN_COORDINATE_WEIGHT`ths: each lane's difference times its
/// weighted difference, which the compiler makes a widening load, a 16-bit multiply and a
/// multiply-add.
#[inline(always)]
fn sample_cost<const L: usize>(a: &WideSample, b: &[i8], w: &WideSample, start: usize) -> u32 {
    let (a, b, w) = (&a[start..start + L], &b[..L], &w[start..start + L]);
    let mut sum = 0i32;
    for k in 0..L {
        let d = a[k] - b[k] as i16;
        sum += d as i32 * d.wrapping_mul(w[k]) as i32;
    }
    sum as u32
}

/// What each warping step of the re-ranking trajectory DTW costs, in squared body scales (the
/// unit of a sample's local cost), so that a step holding one clip still must buy its way: 0.25
/// kept most of HDM05's gain from warping and all of Bandai-2's (bench/results/tuning.md).
pub const WARP_STEP_PENALTY: f64 = 0.25;

/// Band of the re-ranking trajectory DTW as a share of its samples: 10% (two of 16) ranked as
/// 15% did and compares a fifth fewer sample pairs (bench/results/tuning.md).
pub const TRAJECTORY_BAND_FRACTION: f64 = 0.1;

/// The re-ranking band for trajectories of `n` samples.
#[inline]
pub fn trajectory_band(n: usize) -> usize {
    (TRAJECTORY_BAND_FRACTION * n as f64).ceil() as usize
}

/// The warping step penalty in the units of a trajectory's local cost (quantum steps squared).
#[inline]
pub fn warp_step_penalty(quantum: f32) -> u32 {
    (WARP_STEP_PENALTY / (quantum as f64 * quantum as f64)).round() as u32
}

/// A weighted DTW's sum (in `MEAN_COORDINATE_WEIGHT`ths of quantum steps squared) as a distance
/// in body scales: the root mean over the samples.
#[inline]
fn root_mean(sum: u32, n: usize, quantum: f32) -> f64 {
    (sum as f64 / (n as f64 * MEAN_COORDINATE_WEIGHT as f64)).sqrt() * quantum as f64
}

/// Penalised banded DTW between two trajectories (`samples x 51` i8 each, equal sample counts,
/// at most `TRAJECTORY_SAMPLES`), local cost the squared Euclidean distance over every
/// coordinate, band 10%, each warping step costing `WARP_STEP_PENALTY`; returns the root mean
/// squared distance along the best path, in body scales: `sqrt(sum / samples) * quantum`.
pub fn trajectory_distance(a: &[i8], b: &[i8], quantum: f32) -> f64 {
    trajectory_distance_weighted(a, b, quantum, &CoordinateWeights::UNIFORM)
}

/// `trajectory_distance` with each coordinate's squared difference weighted (`CoordinateWeights`).
pub fn trajectory_distance_weighted(
    a: &[i8],
    b: &[i8],
    quantum: f32,
    weights: &CoordinateWeights,
) -> f64 {
    // The first trajectory widened on the stack too: no allocation per pair.
    let n = a.len() / SAMPLE_WIDTH;
    assert!(n <= TRAJECTORY_SAMPLES, "trajectories of a value's samples");
    let mut wa = [[0i16; LANES]; TRAJECTORY_SAMPLES];
    for (row, sample) in wa.iter_mut().zip(a.chunks_exact(SAMPLE_WIDTH)) {
        *row = widen_sample(sample);
    }
    trajectory_distance_widened(&wa[..n], b, quantum, weights)
}

/// `trajectory_distance_weighted` with the first trajectory already widened (`widen`): the same
/// sums in the same order, so the same value to the last bit.
pub fn trajectory_distance_widened(
    a: &[WideSample],
    b: &[i8],
    quantum: f32,
    weights: &CoordinateWeights,
) -> f64 {
    assert!(
        a.len() <= TRAJECTORY_SAMPLES && a.len() * SAMPLE_WIDTH == b.len(),
        "trajectories of a value's samples"
    );
    let mut rows = [0i8; TRAJECTORY_SAMPLES * SAMPLE_WIDTH + PADDING];
    rows[..b.len()].copy_from_slice(b);
    trajectory_distance_padded(a, &rows[..b.len() + PADDING], quantum, weights)
}

/// `trajectory_distance_widened` of the trajectory that `b` holds before its last `PADDING`
/// bytes, read where it lies (an index scan's unpacked leaf, which has that room after it): no
/// copy, and the same value to the last bit.
pub fn trajectory_distance_padded(
    a: &[WideSample],
    b: &[i8],
    quantum: f32,
    weights: &CoordinateWeights,
) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above (the check is cached after the first).
        return unsafe { trajectory_distance_avx2(a, b, quantum, weights) };
    }
    trajectory_distance_portable(a, b, quantum, weights)
}

/// The same code compiled for AVX2: the re-ranking DTW is the cascade's largest cost per accepted
/// candidate, and AVX2 takes a third off it (bench/results/tuning.md).
///
/// # Safety
/// The CPU must have AVX2 (`is_x86_feature_detected!("avx2")`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn trajectory_distance_avx2(
    a: &[WideSample],
    b: &[i8],
    quantum: f32,
    weights: &CoordinateWeights,
) -> f64 {
    trajectory_distance_portable(a, b, quantum, weights)
}

#[inline(always)]
fn trajectory_distance_portable(
    a: &[WideSample],
    b: &[i8],
    quantum: f32,
    weights: &CoordinateWeights,
) -> f64 {
    let n = a.len();
    assert!(
        n <= TRAJECTORY_SAMPLES && n * SAMPLE_WIDTH + PADDING == b.len(),
        "trajectories of a value's samples, with their padding"
    );
    // Each sample's lanes read from its first coordinate: the lanes past its 51 coordinates (the
    // next sample's, or the padding after the last) weigh 0, so no copy widened to i16.
    let (w, start) = (&weights.lanes, weights.start as usize);
    let at = |j: usize| &b[j * SAMPLE_WIDTH + start..];
    let step = warp_step_penalty(quantum) * MEAN_COORDINATE_WEIGHT as u32;
    let (band, cut) = (trajectory_band(n), u32::MAX);
    let sum = with_window!(weights.width, L => banded_dtw(n, band, step, cut, |i, j| {
        sample_cost::<L>(&a[i], at(j), w, start)
    }));
    root_mean(sum, n, quantum)
}

/// A lower bound of `trajectory_distance_weighted(query, c, quantum, weights)` for every
/// trajectory `c` inside a box (per sample `j` and coordinate, `min[j] <= c[j] <= max[j]`), for
/// any weights: the same banded, penalised DTW with each cell's cost the least any value in the
/// box could pay there, the weighted squared distance from the query's sample to the box (each
/// coordinate's gap is at most its difference to any value in the box, and the weights are never
/// negative). Every path costs at least as much for `c` as for the box, so the best path does too.
///
/// The box as an index key stores it: `lows` and `highs` hold its rows (`SAMPLE_WIDTH`
/// coordinates each, as many as the query's samples over `stride`), sample `j` bounded by row
/// `j / stride`, each followed by `PADDING` bytes more (whatever they hold: the lanes they fill
/// weigh 0). They are read where they lie, as the re-ranking DTW reads its second trajectory
/// (a key's lows, which its highs follow, and a copy of its highs): widening them into copies
/// first cost an index scan a twelfth of its time (bench/results/index_tuning.md, "Reading the
/// boxes as stored"), and copying them a few percent ("What an entry costs beside its bound").
pub fn box_distance(
    query: &[WideSample],
    lows: &[i8],
    highs: &[i8],
    stride: usize,
    quantum: f32,
    weights: &CoordinateWeights,
) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { box_distance_avx2(query, lows, highs, stride, quantum, weights) };
    }
    box_distance_portable(query, lows, highs, stride, quantum, weights)
}

/// The same code compiled for AVX2 (the box bound is what an index scan computes most).
///
/// # Safety
/// The CPU must have AVX2 (`is_x86_feature_detected!("avx2")`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn box_distance_avx2(
    query: &[WideSample],
    lows: &[i8],
    highs: &[i8],
    stride: usize,
    quantum: f32,
    weights: &CoordinateWeights,
) -> f64 {
    box_distance_portable(query, lows, highs, stride, quantum, weights)
}

#[inline(always)]
fn box_distance_portable(
    query: &[WideSample],
    lows: &[i8],
    highs: &[i8],
    stride: usize,
    quantum: f32,
    weights: &CoordinateWeights,
) -> f64 {
    let n = query.len();
    assert!(
        n <= TRAJECTORY_SAMPLES
            && stride >= 1
            && n.is_multiple_of(stride)
            && lows.len() == n / stride * SAMPLE_WIDTH + PADDING
            && highs.len() == n / stride * SAMPLE_WIDTH + PADDING,
        "boxes of a value's samples, with their padding"
    );
    // Each row's lanes read from its first coordinate, as the re-ranking DTW reads its second
    // trajectory: the lanes past its 51 coordinates weigh 0.
    let (w, start) = (&weights.lanes, weights.start as usize);
    let row = |j: usize| j / stride * SAMPLE_WIDTH + start;
    let step = warp_step_penalty(quantum) * MEAN_COORDINATE_WEIGHT as u32;
    let (band, cut) = (trajectory_band(n), u32::MAX);
    let sum = with_window!(weights.width, L => banded_dtw(n, band, step, cut, |i, j| {
        let at = row(j);
        box_cost::<L>(&query[i], &lows[at..], &highs[at..], w, start)
    }));
    root_mean(sum, n, quantum)
}

/// Weighted squared distance from a widened sample to a box row read as stored (`min` and `max`
/// holding at least `L` coordinates from the window's start; the lanes that weigh 0 cost nothing
/// whatever they read), in the units of `sample_cost`, over the same lanes.
#[inline(always)]
fn box_cost<const L: usize>(
    q: &WideSample,
    min: &[i8],
    max: &[i8],
    w: &WideSample,
    start: usize,
) -> u32 {
    let (q, min, max, w) = (
        &q[start..start + L],
        &min[..L],
        &max[..L],
        &w[start..start + L],
    );
    let mut sum = 0i32;
    for k in 0..L {
        let gap = (min[k] as i16 - q[k]).max(q[k] - max[k] as i16).max(0);
        sum += gap as i32 * gap.wrapping_mul(w[k]) as i32;
    }
    sum as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::value::trajectory::QUANTUM;

    /// The re-ranking DTW written plainly, in f64: band, penalty and weights by their definitions.
    fn reference(a: &[i8], b: &[i8], w: &[i64]) -> f64 {
        reference_dtw(a.len() / SAMPLE_WIDTH, w, |i, j, k| {
            a[i * SAMPLE_WIDTH + k] as f64 - b[j * SAMPLE_WIDTH + k] as f64
        })
    }

    /// The box bound written plainly: the same DTW, a coordinate's difference its gap to the box
    /// row that bounds sample `j` (row `j / stride`).
    fn box_reference(q: &[i8], lows: &[i8], highs: &[i8], stride: usize, w: &[i64]) -> f64 {
        reference_dtw(q.len() / SAMPLE_WIDTH, w, |i, j, k| {
            let at = j / stride * SAMPLE_WIDTH + k;
            let v = q[i * SAMPLE_WIDTH + k] as f64;
            (lows[at] as f64 - v).max(v - highs[at] as f64).max(0.0)
        })
    }

    /// Penalised banded DTW over `n` samples a side whose cell `(i, j)` costs the weighted sum of
    /// `difference(i, j, k)` squared over the coordinates `k`, in f64.
    fn reference_dtw(n: usize, w: &[i64], difference: impl Fn(usize, usize, usize) -> f64) -> f64 {
        let band = trajectory_band(n) as isize;
        // In quantum steps squared, as the stored values are; the penalty is 0.25 body scales
        // squared in those units.
        let step = (WARP_STEP_PENALTY / (QUANTUM as f64 * QUANTUM as f64)).round();
        let cost = |i: usize, j: usize| -> f64 {
            (0..SAMPLE_WIDTH)
                .map(|k| {
                    let d = difference(i, j, k);
                    w[k] as f64 / MEAN_COORDINATE_WEIGHT as f64 * d * d
                })
                .sum()
        };
        let mut d = vec![vec![f64::INFINITY; n]; n];
        for i in 0..n {
            for j in 0..n {
                if (i as isize - j as isize).abs() > band {
                    continue;
                }
                let before = if i == 0 && j == 0 {
                    0.0
                } else {
                    let diag = if i > 0 && j > 0 {
                        d[i - 1][j - 1]
                    } else {
                        f64::INFINITY
                    };
                    let up = if i > 0 {
                        d[i - 1][j] + step
                    } else {
                        f64::INFINITY
                    };
                    let left = if j > 0 {
                        d[i][j - 1] + step
                    } else {
                        f64::INFINITY
                    };
                    diag.min(up).min(left)
                };
                d[i][j] = before + cost(i, j);
            }
        }
        (d[n - 1][n - 1] / n as f64).sqrt() * QUANTUM as f64
    }

    #[test]
    fn the_weighted_distance_is_its_definition() {
        let mut rng = crate::rng::Rng::new(5);
        let trajectory = |rng: &mut crate::rng::Rng| -> Vec<i8> {
            (0..16 * SAMPLE_WIDTH)
                .map(|_| (rng.unit() * 120.0 - 60.0) as i8)
                .collect()
        };
        // 0, 8, 16, 8, ...: a mean of 8 over the 51, some coordinates left out.
        let skewed: Vec<i64> = (0..SAMPLE_WIDTH).map(|k| [0, 8, 16, 8][k % 4]).collect();
        let skewed = CoordinateWeights::new(&skewed).unwrap();
        // Weights on a few neighbouring lanes, which the DTWs cost alone: every named part's,
        // and a single coordinate at either end.
        let mut sets = vec![CoordinateWeights::UNIFORM, skewed];
        for (name, _) in crate::method::parts::NAMED {
            let part = crate::method::parts::Part::named(name).unwrap();
            sets.push(CoordinateWeights::within(&part.coordinates()));
        }
        for k in [0, SAMPLE_WIDTH - 1] {
            let mut one = [false; SAMPLE_WIDTH];
            one[k] = true;
            sets.push(CoordinateWeights::within(&one));
        }
        // They do use fewer lanes (an arm 16, the legs 32), and hold every weight.
        let widths: Vec<u8> = sets.iter().map(|w| w.width).collect();
        assert_eq!(&widths[..4], &[64, 64, 32, 32], "{widths:?}");
        assert!(widths.contains(&16), "{widths:?}");
        for w in &sets {
            let (start, width) = (w.start as usize, w.width as usize);
            assert!(start + width <= LANES);
            assert!(w
                .lanes
                .iter()
                .enumerate()
                .all(|(k, &v)| v == 0 || (start..start + width).contains(&k)));
        }
        for _ in 0..20 {
            let (a, b) = (trajectory(&mut rng), trajectory(&mut rng));
            for &w in &sets {
                let got = trajectory_distance_weighted(&a, &b, QUANTUM, &w);
                let want = reference(&a, &b, &w.weights());
                assert!(
                    (got - want).abs() <= 1e-9 * want.max(1.0),
                    "{got} against {want}"
                );
            }
            assert_eq!(
                trajectory_distance(&a, &b, QUANTUM),
                trajectory_distance_weighted(&a, &b, QUANTUM, &CoordinateWeights::UNIFORM)
            );
        }
    }

    #[test]
    fn the_box_bound_is_its_definition_and_bounds_every_trajectory_inside() {
        let mut rng = crate::rng::Rng::new(9);
        let mut byte = move || (rng.unit() * 255.0 - 127.5).round().clamp(-128.0, 127.0) as i8;
        let mut sets = vec![CoordinateWeights::UNIFORM];
        for (name, _) in crate::method::parts::NAMED {
            let part = crate::method::parts::Part::named(name).unwrap();
            sets.push(CoordinateWeights::within(&part.coordinates()));
        }
        for round in 0..40 {
            let query: Vec<i8> = (0..16 * SAMPLE_WIDTH).map(|_| byte()).collect();
            let q = widen(&query);
            // A box a sample (stride 1) and one a pair of samples (stride 2), any coordinates,
            // some of them a single trajectory (each minimum its maximum).
            for stride in [1, 2] {
                let rows = 16 / stride;
                let (mut lows, mut highs) = (Vec::new(), Vec::new());
                for _ in 0..rows * SAMPLE_WIDTH {
                    let (a, b) = (byte(), byte());
                    lows.push(a.min(b));
                    highs.push(if round % 5 == 0 { a.min(b) } else { a.max(b) });
                }
                // A trajectory inside the box: each coordinate its row's minimum or maximum.
                let inside: Vec<i8> = (0..16 * SAMPLE_WIDTH)
                    .map(|c| {
                        let at = c / SAMPLE_WIDTH / stride * SAMPLE_WIDTH + c % SAMPLE_WIDTH;
                        if c % 3 == 0 {
                            lows[at]
                        } else {
                            highs[at]
                        }
                    })
                    .collect();
                // Each read in place with its padding after it, of any bytes (the lanes they
                // fill weigh nothing).
                let (mut lows_in, mut highs_in, mut inside_in) =
                    (lows.clone(), highs.clone(), inside.clone());
                for _ in 0..PADDING {
                    lows_in.push(byte());
                    highs_in.push(byte());
                    inside_in.push(byte());
                }
                for w in &sets {
                    let got = box_distance(&q, &lows_in, &highs_in, stride, QUANTUM, w);
                    let want = box_reference(&query, &lows, &highs, stride, &w.weights());
                    assert!(
                        (got - want).abs() <= 1e-9 * want.max(1.0),
                        "stride {stride}: {got} against {want}"
                    );
                    let t = trajectory_distance_weighted(&query, &inside, QUANTUM, w);
                    assert!(got <= t + 1e-12, "{got} above {t}");
                    assert_eq!(trajectory_distance_padded(&q, &inside_in, QUANTUM, w), t);
                }
            }
        }
    }

    #[test]
    fn weights_out_of_range_or_off_the_total_are_refused() {
        let uniform = CoordinateWeights::UNIFORM.weights();
        assert_eq!(
            CoordinateWeights::new(&uniform),
            Ok(CoordinateWeights::UNIFORM)
        );
        assert!(CoordinateWeights::new(&uniform[1..]).is_err());
        let mut w = uniform.clone();
        w[0] += 1;
        assert!(CoordinateWeights::new(&w)
            .unwrap_err()
            .contains("summing to"));
        w[1] -= 1;
        assert!(CoordinateWeights::new(&w).is_ok());
        w[0] = -1;
        w[1] = 17;
        assert!(CoordinateWeights::new(&w).is_err());
        let mut big = vec![0i64; SAMPLE_WIDTH];
        big[0] = MAX_COORDINATE_WEIGHT as i64 + 1;
        big[1] = COORDINATE_WEIGHT_TOTAL as i64 - big[0];
        assert!(CoordinateWeights::new(&big).is_err());
    }

    #[test]
    fn identical_trajectories_are_at_distance_zero() {
        let t: Vec<i8> = (0..16 * SAMPLE_WIDTH).map(|i| (i % 50) as i8).collect();
        assert_eq!(trajectory_distance(&t, &t, 0.025), 0.0);
    }

    #[test]
    fn a_penalised_warp_lies_between_no_cost_and_the_rigid_match() {
        // A joint that rises at sample 6 in one clip and at sample 8 in the other.
        let rise = |at: usize| -> Vec<i8> {
            (0..16 * SAMPLE_WIDTH)
                .map(|k| if k / SAMPLE_WIDTH >= at { 40 } else { 0 })
                .collect()
        };
        let (a, b) = (rise(6), rise(8));
        let q = 0.025f32;
        let rigid: f64 = (0..16 * SAMPLE_WIDTH)
            .map(|k| ((a[k] as f64 - b[k] as f64) * q as f64).powi(2))
            .sum::<f64>();
        let rigid = (rigid / 16.0).sqrt();
        let warped = trajectory_distance(&a, &b, q);
        // Two horizontal and two vertical steps at the penalty each, and no other cost.
        let expected = (4.0 * WARP_STEP_PENALTY / 16.0).sqrt();
        assert!(
            (warped - expected).abs() < 1e-3,
            "{warped} against {expected}"
        );
        assert!(
            warped > 0.0 && warped < rigid,
            "{warped} against rigid {rigid}"
        );
        assert_eq!(
            trajectory_distance(&a, &b, q),
            trajectory_distance(&b, &a, q)
        );
    }
}

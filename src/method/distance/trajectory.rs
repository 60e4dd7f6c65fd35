//! The trajectory distance that re-ranks the candidates the tree calls similar (docs/method.md,
//! "Re-ranking"), and its bound for a box of trajectories, which the index computes
//! ("Index"): penalised banded DTW over the compact body-normalised trajectories.

use super::dtw::banded_dtw;
use crate::method::value::format::TRAJECTORY_SAMPLES;
use crate::method::value::trajectory::SAMPLE_WIDTH;

/// Lanes of a widened trajectory sample: 51 coordinates padded to 64, so the squared distance is
/// four 16-lane integer multiply-adds.
pub const LANES: usize = 64;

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

/// Squared Euclidean distance between two widened samples.
#[inline(always)]
fn sample_cost(a: &WideSample, b: &WideSample) -> u32 {
    let mut sum = 0i32;
    for k in 0..LANES {
        let d = (a[k] - b[k]) as i32;
        sum += d * d;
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

/// Penalised banded DTW between two trajectories (`samples x 51` i8 each, equal sample counts),
/// local cost the squared Euclidean distance over every coordinate, band 10%, each warping step
/// costing `WARP_STEP_PENALTY`; returns the root mean squared distance along the best path, in
/// body scales: `sqrt(sum / samples) * quantum`.
pub fn trajectory_distance(a: &[i8], b: &[i8], quantum: f32) -> f64 {
    trajectory_distance_widened(&widen(a), b, quantum)
}

/// `trajectory_distance` with the first trajectory already widened (`widen`): the same sums in
/// the same order, so the same value to the last bit.
pub fn trajectory_distance_widened(a: &[WideSample], b: &[i8], quantum: f32) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above (the check is cached after the first).
        return unsafe { trajectory_distance_avx2(a, b, quantum) };
    }
    trajectory_distance_portable(a, b, quantum)
}

/// The same code compiled for AVX2: the re-ranking DTW is the cascade's largest cost per accepted
/// candidate, and AVX2 takes a third off it (bench/results/tuning.md).
///
/// # Safety
/// The CPU must have AVX2 (`is_x86_feature_detected!("avx2")`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn trajectory_distance_avx2(a: &[WideSample], b: &[i8], quantum: f32) -> f64 {
    trajectory_distance_portable(a, b, quantum)
}

#[inline(always)]
fn trajectory_distance_portable(a: &[WideSample], b: &[i8], quantum: f32) -> f64 {
    let n = a.len();
    debug_assert_eq!(n * SAMPLE_WIDTH, b.len());
    // The second trajectory widened on the stack when it has a stored value's length: no
    // allocation per comparison.
    let mut stack = [[0i16; LANES]; TRAJECTORY_SAMPLES];
    let heap: Vec<WideSample>;
    let wb: &[WideSample] = if n <= TRAJECTORY_SAMPLES {
        for (row, sample) in stack.iter_mut().zip(b.chunks_exact(SAMPLE_WIDTH)) {
            *row = widen_sample(sample);
        }
        &stack[..n]
    } else {
        heap = widen(b);
        &heap
    };
    let sum = banded_dtw(
        n,
        trajectory_band(n),
        warp_step_penalty(quantum),
        u32::MAX,
        |i, j| sample_cost(&a[i], &wb[j]),
    );
    (sum as f64 / n as f64).sqrt() * quantum as f64
}

/// A lower bound of `trajectory_distance(query, c)` for every trajectory `c` inside a box (per
/// sample `j` and coordinate, `min[j] <= c[j] <= max[j]`): the same banded, penalised DTW with
/// each cell's cost the least any value in the box could pay there, the squared distance from
/// the query's sample to the box. Every path costs at least as much for `c` as for the box, so
/// the best path does too.
pub fn box_distance_widened(
    query: &[WideSample],
    min: &[WideSample],
    max: &[WideSample],
    quantum: f32,
) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { box_distance_avx2(query, min, max, quantum) };
    }
    box_distance_portable(query, min, max, quantum)
}

/// The same code compiled for AVX2 (the box bound is what an index scan computes most).
///
/// # Safety
/// The CPU must have AVX2 (`is_x86_feature_detected!("avx2")`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn box_distance_avx2(
    query: &[WideSample],
    min: &[WideSample],
    max: &[WideSample],
    quantum: f32,
) -> f64 {
    box_distance_portable(query, min, max, quantum)
}

#[inline(always)]
fn box_distance_portable(
    query: &[WideSample],
    min: &[WideSample],
    max: &[WideSample],
    quantum: f32,
) -> f64 {
    let n = query.len();
    debug_assert!(min.len() == n && max.len() == n);
    let sum = banded_dtw(
        n,
        trajectory_band(n),
        warp_step_penalty(quantum),
        u32::MAX,
        |i, j| box_cost(&query[i], &min[j], &max[j]),
    );
    (sum as f64 / n as f64).sqrt() * quantum as f64
}

/// Squared distance from a widened sample to a widened box (0 on the padding lanes).
#[inline(always)]
fn box_cost(q: &WideSample, min: &WideSample, max: &WideSample) -> u32 {
    let mut sum = 0i32;
    for k in 0..LANES {
        let gap = (min[k] - q[k]).max(q[k] - max[k]).max(0) as i32;
        sum += gap * gap;
    }
    sum as u32
}

#[cfg(test)]
mod tests {
    use super::*;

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

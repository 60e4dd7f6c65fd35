//! Comparing one joint of two motions (docs/method.md, "Per-joint distance"), and the trajectory
//! distance that re-ranks the candidates the tree calls similar ("Re-ranking").
//!
//! `d_j` in [0, 1] blends two parts, half each:
//! - the paper's: `ALPHA * DTW(codes) + (1 - ALPHA) * |v_a - v_b| / max(v_a, v_b)`, DTW over the
//!   joint's cleaned codes resampled over normalised time, local cost = Hamming distance between
//!   codes / 5 bits, Sakoe-Chiba band of 15%, normalised by the sample count (the diagonal path
//!   costs at most that, so the value stays in [0, 1], and the LB_Keogh-style bound below, where
//!   every sample of one side is matched at least once, is then exact); `v` is the joint's space
//!   transformation speed;
//! - the joint's own body-normalised trajectory: banded DTW `T_j` (body scales), as
//!   `T_j / (T_j + TRAJECTORY_HALF)`.
//!
//! The measurements behind the constants are in bench/results/tuning.md.

use super::features_view::FeaturesView;
use super::format::TRAJECTORY_SAMPLES;
use super::relations::CODE_BITS;
use super::skeleton::CODED_JOINT_COUNT;
use super::trajectory::{QUANTUM, SAMPLE_WIDTH};

/// Weight of the code DTW against the speed term: 0.9 ranked better than 0.8 (bench/results/tuning.md).
pub const ALPHA: f64 = 0.9;
/// Sakoe-Chiba band as a share of the sequence length: wider bands than 15% hurt (bench/results/tuning.md).
pub const BAND_FRACTION: f64 = 0.15;
/// Weight of the joint's own trajectory in `d_j`: half lifted HDM05 from 0.81-0.85 to 0.92-0.93
/// (bench/results/tuning.md); 0 would be the paper's codes alone.
pub const TRAJECTORY_WEIGHT: f64 = 0.5;
/// The joint trajectory distance (body scales) that maps to 0.5 in `d_j`'s trajectory part.
pub const TRAJECTORY_HALF: f64 = 0.3;

/// The band half-width for sequences of `n` samples.
#[inline]
pub fn band(n: usize) -> usize {
    (BAND_FRACTION * n as f64).ceil() as usize
}

/// Banded DTW over two sequences of `n` samples (n <= 64): the smallest sum of `cost(i, j)`
/// along a warping path within `|i - j| <= w`, each step that holds one side still (a
/// horizontal or vertical step) adding `step_penalty`. Two rows padded by one cell on each side
/// and used in turn, the left neighbour kept in a register: the inner loop has no branches and
/// one serial dependency (a min and an add). Stops early, returning `u32::MAX`, once every cell
/// of a row exceeds `cutoff`.
#[inline(always)]
fn banded_dtw(
    n: usize,
    w: usize,
    step_penalty: u32,
    cutoff: u32,
    mut cost: impl FnMut(usize, usize) -> u32,
) -> u32 {
    const INF: u32 = u32::MAX / 4;
    debug_assert!((1..=64).contains(&n));
    // rows[i % 2][j + 1] holds D(i, j); index 0 stands for column -1.
    let mut rows = [[INF; 66]; 2];
    rows[1][0] = 0; // D(-1, -1): where every path starts
    for i in 0..n {
        let lo = i.saturating_sub(w);
        let hi = (i + w).min(n - 1);
        let (first, second) = rows.split_at_mut(1);
        let (prev, curr) = if i % 2 == 0 {
            (&mut second[0], &mut first[0])
        } else {
            (&mut first[0], &mut second[0])
        };
        curr[lo] = INF; // D(i, lo - 1): outside the band
        let mut row_min = INF;
        let mut left = INF;
        for j in lo..=hi {
            let v = (prev[j + 1].min(left) + step_penalty).min(prev[j]) + cost(i, j);
            curr[j + 1] = v;
            left = v;
            row_min = row_min.min(v);
        }
        curr[hi + 2] = INF; // D(i, hi + 1): read as "above" by the next row
        if i == 0 {
            prev[0] = INF; // only D(0, 0) starts from D(-1, -1)
        }
        if row_min > cutoff {
            return u32::MAX;
        }
    }
    rows[(n - 1) % 2][n]
}

/// Two banded DTWs over the same `n x n` band at once, `cost(i, j)` giving both local costs:
/// the two serial chains interleave, so the pair costs about as much as one.
#[inline(always)]
fn banded_dtw_pair(
    n: usize,
    w: usize,
    mut cost: impl FnMut(usize, usize) -> (u32, u32),
) -> (u32, u32) {
    const INF: u32 = u32::MAX / 4;
    debug_assert!((1..=64).contains(&n));
    let mut rows = [[[INF; 66]; 2]; 2]; // [chain][row parity][column + 1]
    rows[0][1][0] = 0;
    rows[1][1][0] = 0;
    for i in 0..n {
        let lo = i.saturating_sub(w);
        let hi = (i + w).min(n - 1);
        let (p, c) = (1 - i % 2, i % 2);
        rows[0][c][lo] = INF;
        rows[1][c][lo] = INF;
        let (mut left0, mut left1) = (INF, INF);
        for j in lo..=hi {
            let (c0, c1) = cost(i, j);
            let v0 = rows[0][p][j + 1].min(left0).min(rows[0][p][j]) + c0;
            let v1 = rows[1][p][j + 1].min(left1).min(rows[1][p][j]) + c1;
            rows[0][c][j + 1] = v0;
            rows[1][c][j + 1] = v1;
            left0 = v0;
            left1 = v1;
        }
        rows[0][c][hi + 2] = INF;
        rows[1][c][hi + 2] = INF;
        if i == 0 {
            rows[0][p][0] = INF;
            rows[1][p][0] = INF;
        }
    }
    let last = (n - 1) % 2;
    (rows[0][last][n], rows[1][last][n])
}

/// Bits set in each 5-bit value: a table, since x86-64's baseline has no popcount instruction
/// and two codes XOR into 0..31.
const POPCOUNT: [u32; 32] = {
    let mut t = [0u32; 32];
    let mut i = 0;
    while i < 32 {
        t[i] = (i as u32).count_ones();
        i += 1;
    }
    t
};

/// Hamming distance between two space codes.
#[inline(always)]
pub fn hamming(a: u8, b: u8) -> u32 {
    POPCOUNT[((a ^ b) & 31) as usize]
}

/// Minimal summed Hamming cost of a warping path between two code sequences of equal length
/// within the band. Stops early, returning `u32::MAX`, once every cell of a row exceeds `cutoff`.
pub fn code_dtw(a: &[u8], b: &[u8], w: usize, cutoff: u32) -> u32 {
    debug_assert_eq!(a.len(), b.len());
    banded_dtw(a.len(), w, 0, cutoff, |i, j| hamming(a[i], b[j]))
}

/// A lower bound of `code_dtw(a, b)`: for each sample of `a`, the Hamming cost to the nearest
/// code any sample of `b` in its band could be, from the OR / AND envelopes of `b` (bits set in
/// `a` but in no code of the window, plus bits clear in `a` but set in every code of it).
pub fn code_lower_bound(a: &[u8], b: &[u8], w: usize) -> u32 {
    let n = a.len();
    let mut total = 0;
    for i in 0..n {
        let lo = i.saturating_sub(w);
        let hi = (i + w).min(n - 1);
        let (mut any, mut all) = (0u8, 0x1fu8);
        for &c in &b[lo..=hi] {
            any |= c;
            all &= c;
        }
        total += POPCOUNT[(((a[i] & !any) | (!a[i] & all)) & 0x1f) as usize];
    }
    total
}

#[inline]
fn speed_term(va: f32, vb: f32) -> f64 {
    let hi = va.max(vb) as f64;
    if hi <= 0.0 {
        0.0
    } else {
        (va as f64 - vb as f64).abs() / hi
    }
}

#[inline]
fn normalise(sum: u32, samples: usize) -> f64 {
    sum as f64 / (CODE_BITS as usize * samples) as f64
}

#[inline]
fn trajectory_part(t: f64) -> f64 {
    t / (t + TRAJECTORY_HALF)
}

/// The paper's part of `d_j`: codes and speed.
#[inline]
fn code_part(a: &FeaturesView, b: &FeaturesView, slot: usize, dtw: u32) -> f64 {
    ALPHA * normalise(dtw, a.codes(slot).len())
        + (1.0 - ALPHA) * speed_term(a.speed[slot], b.speed[slot])
}

/// `d_j(a, b)` for a coded joint slot, in [0, 1]: half the codes' part (docs/method.md,
/// "Per-joint distance"), half the joint's own trajectory.
pub fn joint_distance(a: &FeaturesView, b: &FeaturesView, slot: usize) -> f64 {
    let (ca, cb) = (a.codes(slot), b.codes(slot));
    let n = ca.len();
    debug_assert_eq!(a.trajectory().len(), n * SAMPLE_WIDTH);
    // Both DTWs (codes, and the joint's trajectory at the same sample count) in one pass, each
    // side's samples gathered once so the band's cells read two small arrays (a third faster).
    let gather = |t: &[i8], codes: &[u8]| {
        let mut out = [[0i16; 4]; 64];
        for (i, row) in out.iter_mut().enumerate().take(n) {
            let o = i * SAMPLE_WIDTH + 3 * slot;
            *row = [
                t[o] as i16,
                t[o + 1] as i16,
                t[o + 2] as i16,
                codes[i] as i16,
            ];
        }
        out
    };
    let (pa, pb) = (gather(a.trajectory(), ca), gather(b.trajectory(), cb));
    let (codes_sum, track_sum) = banded_dtw_pair(n, band(n), |i, j| {
        let (x, y) = (&pa[i], &pb[j]);
        let d = |k: usize| (x[k] - y[k]) as i32;
        let (dx, dy, dz) = (d(0), d(1), d(2));
        (
            hamming(x[3] as u8, y[3] as u8),
            (dx * dx + dy * dy + dz * dz) as u32,
        )
    });
    let t = (track_sum as f64 / n as f64).sqrt() * QUANTUM as f64;
    (1.0 - TRAJECTORY_WEIGHT) * code_part(a, b, slot, codes_sum)
        + TRAJECTORY_WEIGHT * trajectory_part(t)
}

/// An exact lower bound of `joint_distance(a, b, slot)`: the code envelope bound in place of the
/// code DTW, the exact speed term, and no credit for the trajectory part.
pub fn joint_lower_bound(a: &FeaturesView, b: &FeaturesView, slot: usize) -> f64 {
    let (ca, cb) = (a.codes(slot), b.codes(slot));
    let w = band(ca.len());
    let lb = code_lower_bound(ca, cb, w).max(code_lower_bound(cb, ca, w));
    (1.0 - TRAJECTORY_WEIGHT) * code_part(a, b, slot, lb)
}

/// All 16 joint distances.
pub fn all_joint_distances(a: &FeaturesView, b: &FeaturesView) -> [f64; CODED_JOINT_COUNT] {
    let mut d = [0.0; CODED_JOINT_COUNT];
    for (slot, v) in d.iter_mut().enumerate() {
        *v = joint_distance(a, b, slot);
    }
    d
}

/// Banded DTW over one joint's 3-D trajectory: root mean squared distance along the best path,
/// in body scales.
pub fn joint_trajectory_distance(a: &[i8], b: &[i8], slot: usize, quantum: f32) -> f64 {
    let n = a.len() / SAMPLE_WIDTH;
    let at = |t: &[i8], i: usize| {
        let o = i * SAMPLE_WIDTH + 3 * slot;
        (t[o] as i32, t[o + 1] as i32, t[o + 2] as i32)
    };
    let sum = banded_dtw(n, band(n), 0, u32::MAX, |i, j| {
        let (x, y) = (at(a, i), at(b, j));
        ((x.0 - y.0).pow(2) + (x.1 - y.1).pow(2) + (x.2 - y.2).pow(2)) as u32
    });
    (sum as f64 / n as f64).sqrt() * quantum as f64
}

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

    /// Plain full DTW, for checking the banded one.
    fn reference_dtw(a: &[u8], b: &[u8], w: usize) -> u32 {
        let n = a.len();
        let mut d = vec![vec![u32::MAX / 2; n]; n];
        for i in 0..n {
            for j in 0..n {
                if i.abs_diff(j) > w {
                    continue;
                }
                let c = (a[i] ^ b[j]).count_ones();
                let best = if i == 0 && j == 0 {
                    0
                } else {
                    let mut m = u32::MAX / 2;
                    if i > 0 {
                        m = m.min(d[i - 1][j]);
                    }
                    if j > 0 {
                        m = m.min(d[i][j - 1]);
                    }
                    if i > 0 && j > 0 {
                        m = m.min(d[i - 1][j - 1]);
                    }
                    m
                };
                d[i][j] = best + c;
            }
        }
        d[n - 1][n - 1]
    }

    fn codes(seed: u64) -> Vec<u8> {
        let mut j = crate::method::test_poses::Jitter::new(seed);
        let mut v = Vec::new();
        let mut c = 0u8;
        for _ in 0..32 {
            if j.next() > 0.6 {
                c = ((j.next() + 1.0) * 15.9) as u8 & 31;
            }
            v.push(c);
        }
        v
    }

    #[test]
    fn banded_dtw_matches_a_reference_and_its_lower_bound_holds() {
        for seed in 0..200 {
            let (a, b) = (codes(seed), codes(seed + 1000));
            let w = band(32);
            let d = code_dtw(&a, &b, w, u32::MAX);
            assert_eq!(d, reference_dtw(&a, &b, w), "seed {seed}");
            assert_eq!(d, code_dtw(&b, &a, w, u32::MAX), "symmetric");
            assert!(code_lower_bound(&a, &b, w) <= d);
            assert!(code_lower_bound(&b, &a, w) <= d);
            assert!(d <= 5 * 32);
            // Early abandoning only ever gives up above the cutoff.
            let abandoned = code_dtw(&a, &b, w, d.saturating_sub(1));
            assert!(abandoned == u32::MAX || abandoned == d);
            assert_eq!(code_dtw(&a, &b, w, d), d);
        }
    }

    #[test]
    fn identical_sequences_are_at_distance_zero() {
        let a = codes(3);
        assert_eq!(code_dtw(&a, &a, band(32), u32::MAX), 0);
        let t: Vec<i8> = (0..32 * SAMPLE_WIDTH).map(|i| (i % 50) as i8).collect();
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

    #[test]
    fn a_time_shift_costs_little_under_warping() {
        let a: Vec<u8> = (0..32).map(|i| if i < 16 { 0 } else { 31 }).collect();
        let b: Vec<u8> = (0..32).map(|i| if i < 19 { 0 } else { 31 }).collect();
        let c: Vec<u8> = (0..32).map(|i| if i < 16 { 31 } else { 0 }).collect();
        let w = band(32);
        assert_eq!(code_dtw(&a, &b, w, u32::MAX), 0);
        assert!(code_dtw(&a, &c, w, u32::MAX) > 50);
    }
}

//! Comparing one joint of two motions (docs/method.md, "Per-joint distance").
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

use super::dtw::{banded_dtw, OUTSIDE_BAND};
use crate::method::coding::relations::CODE_BITS;
use crate::method::coding::skeleton::CODED_JOINT_COUNT;
use crate::method::value::format::CODE_SAMPLES;
use crate::method::value::trajectory::{QUANTUM, SAMPLE_WIDTH};
use crate::method::value::view::FeaturesView;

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
pub const fn band(n: usize) -> usize {
    (BAND_FRACTION * n as f64).ceil() as usize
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

/// The paper's part of `d_j`: codes (their DTW summed over `samples`) and speed (its term).
#[inline]
fn code_part(dtw: u32, samples: usize, speed: f64) -> f64 {
    ALPHA * normalise(dtw, samples) + (1.0 - ALPHA) * speed
}

/// `d_j` from its parts: the codes' DTW over `samples`, the speed term, and the joint's own
/// trajectory distance `t`.
#[inline]
fn blend(dtw: u32, samples: usize, speed: f64, t: f64) -> f64 {
    (1.0 - TRAJECTORY_WEIGHT) * code_part(dtw, samples, speed)
        + TRAJECTORY_WEIGHT * trajectory_part(t)
}

/// The first `L` items of `items` as an array, so that loops over a joint's samples index within
/// lengths the compiler knows (one check here instead of one an item); panics (an internal
/// error, never a crash) when `items` is shorter.
#[inline(always)]
fn fixed<T, const L: usize>(items: &[T]) -> &[T; L] {
    items[..L].try_into().expect("a joint's samples")
}

/// A value's trajectory, every sample of it, as `fixed` gives it.
type Samples = [i8; CODE_SAMPLES * SAMPLE_WIDTH];

/// The band of the per-joint DTWs: `band(CODE_SAMPLES)`, every value having that many samples.
const JOINT_BAND: usize = band(CODE_SAMPLES);
/// The band's diagonals, `j - i` from `-JOINT_BAND` to `JOINT_BAND`.
const DIAGONALS: usize = 2 * JOINT_BAND + 1;

/// Both DTWs of one joint slot of two motions, given by their trajectories and that joint's
/// codes (`CODE_SAMPLES` each): the codes' summed Hamming cost and the joint's own trajectory
/// distance (body scales). Each side's coordinates and codes are gathered once into a column
/// each (the second side's padded by the band on both ends), every cell of the band is costed
/// along its diagonal in passes the compiler makes vector operations, and the two DTWs then run
/// together over the costed band (`dtws_over_diagonals`): the same integer sums as costing each
/// cell in the DTW, so the same values, in a fifth of the time (bench/results/tuning.md,
/// "Per-joint distance").
#[inline]
fn joint_dtws(ta: &[i8], ca: &[u8], tb: &[i8], cb: &[u8], slot: usize) -> (u32, f64) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above (the check is cached after the first).
        return unsafe { joint_dtws_avx2(ta, ca, tb, cb, slot) };
    }
    joint_dtws_portable(ta, ca, tb, cb, slot)
}

/// The same code compiled for AVX2, whose eight 32-bit lanes and 32-bit multiplies cost the
/// band faster than baseline x86-64's four lanes can (265 -> 197 ns a joint before the DTWs ran
/// in band coordinates, bench/results/tuning.md).
///
/// # Safety
/// The CPU must have AVX2 (`is_x86_feature_detected!("avx2")`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn joint_dtws_avx2(ta: &[i8], ca: &[u8], tb: &[i8], cb: &[u8], slot: usize) -> (u32, f64) {
    joint_dtws_portable(ta, ca, tb, cb, slot)
}

#[inline(always)]
fn joint_dtws_portable(ta: &[i8], ca: &[u8], tb: &[i8], cb: &[u8], slot: usize) -> (u32, f64) {
    const N: usize = CODE_SAMPLES;
    const W: usize = JOINT_BAND;
    debug_assert!(ca.len() == N && cb.len() == N);
    debug_assert!(ta.len() == N * SAMPLE_WIDTH && tb.len() == N * SAMPLE_WIDTH);
    // Columns x, y, z, code; b's sample j at j + W.
    let mut a = [[0i32; N]; 4];
    let mut b = [[0i32; N + 2 * W]; 4];
    // Fixed lengths and a slot known to be in range, so the loop below indexes unchecked.
    let (ta, tb): (&Samples, &Samples) = (fixed(ta), fixed(tb));
    let (ca, cb): (&[u8; N], &[u8; N]) = (fixed(ca), fixed(cb));
    assert!(slot < CODED_JOINT_COUNT);
    for i in 0..N {
        let o = i * SAMPLE_WIDTH + 3 * slot;
        for k in 0..3 {
            a[k][i] = ta[o + k] as i32;
            b[k][i + W] = tb[o + k] as i32;
        }
        a[3][i] = ca[i] as i32;
        b[3][i + W] = cb[i] as i32;
    }
    // Cell (i, i + d - W) of the band costs codes[d][i] and track[d][i]; cells beyond the
    // sequences' ends are costed from the padding and never read.
    let mut codes = [[0u32; N]; DIAGONALS];
    let mut track = [[0u32; N]; DIAGONALS];
    for d in 0..DIAGONALS {
        for i in 0..N {
            let j = i + d;
            let (dx, dy, dz) = (a[0][i] - b[0][j], a[1][i] - b[1][j], a[2][i] - b[2][j]);
            track[d][i] = (dx * dx + dy * dy + dz * dz) as u32;
            // The Hamming distance of two 5-bit codes, bit by bit (no table, so it vectorises).
            let x = ((a[3][i] ^ b[3][j]) & 31) as u32;
            codes[d][i] =
                (x & 1) + ((x >> 1) & 1) + ((x >> 2) & 1) + ((x >> 3) & 1) + ((x >> 4) & 1);
        }
    }
    let (codes_sum, track_sum) = dtws_over_diagonals(&codes, &track);
    (
        codes_sum,
        (track_sum as f64 / N as f64).sqrt() * QUANTUM as f64,
    )
}

/// The two unpenalised DTWs over a band costed by diagonals (`joint_dtws_portable`'s `codes`
/// and `track`), in the band's own coordinates: row `i` holds the cells `k = j - i + W`, so a
/// cell's neighbours above, on the diagonal and to the left are the previous row's `k + 1` and
/// `k` and this row's `k - 1`, and every loop runs a fixed count the compiler unrolls, without
/// the band's ends worked out per row. Cells beyond the sequences' ends hold `OUTSIDE_BAND`, as
/// `banded_dtw`'s outside cells do, so the sums are `banded_dtw`'s; only the first and last `W`
/// rows have such cells, and only they check for them (the other rows' checks, a select on
/// every cell's chain, cost a sixth of the per-joint distance: bench/results/tuning.md).
#[inline(always)]
fn dtws_over_diagonals(
    codes: &[[u32; CODE_SAMPLES]; DIAGONALS],
    track: &[[u32; CODE_SAMPLES]; DIAGONALS],
) -> (u32, u32) {
    const N: usize = CODE_SAMPLES;
    const W: usize = JOINT_BAND;
    const INF: u32 = OUTSIDE_BAND;
    // rows[chain][k + 1] is the cell k of the row last computed; 0 and DIAGONALS + 1 stay
    // outside. Before row 0 stands row -1, where only D(-1, -1) (its k = W) is a path's start.
    let mut prev = [[INF; DIAGONALS + 2]; 2];
    prev[0][W + 1] = 0;
    prev[1][W + 1] = 0;
    for i in 0..W {
        prev = band_row::<true>(i, &prev, codes, track);
    }
    for i in W..N - W {
        prev = band_row::<false>(i, &prev, codes, track);
    }
    for i in N - W..N {
        prev = band_row::<true>(i, &prev, codes, track);
    }
    (prev[0][W + 1], prev[1][W + 1])
}

/// Row `i` of `dtws_over_diagonals`' two DTWs from the row before; `ENDS` when some of the row's
/// cells may lie beyond a sequence's end (those hold `OUTSIDE_BAND`).
#[inline(always)]
fn band_row<const ENDS: bool>(
    i: usize,
    prev: &[[u32; DIAGONALS + 2]; 2],
    codes: &[[u32; CODE_SAMPLES]; DIAGONALS],
    track: &[[u32; CODE_SAMPLES]; DIAGONALS],
) -> [[u32; DIAGONALS + 2]; 2] {
    const N: usize = CODE_SAMPLES;
    const W: usize = JOINT_BAND;
    let mut curr = [[OUTSIDE_BAND; DIAGONALS + 2]; 2];
    for k in 0..DIAGONALS {
        let c0 = prev[0][k + 2].min(prev[0][k + 1]).min(curr[0][k]) + codes[k][i];
        let c1 = prev[1][k + 2].min(prev[1][k + 1]).min(curr[1][k]) + track[k][i];
        // Column j = i + k - W, inside the sequences when W <= i + k < N + W.
        let inside = !ENDS || (i + k >= W && i + k < N + W);
        curr[0][k + 1] = if inside { c0 } else { OUTSIDE_BAND };
        curr[1][k + 1] = if inside { c1 } else { OUTSIDE_BAND };
    }
    curr
}

/// `d_j(a, b)` for a coded joint slot, in [0, 1]: half the codes' part (docs/method.md,
/// "Per-joint distance"), half the joint's own trajectory.
pub fn joint_distance(a: &FeaturesView, b: &FeaturesView, slot: usize) -> f64 {
    let (ca, cb) = (a.codes(slot), b.codes(slot));
    let (dtw, t) = joint_dtws(a.trajectory(), ca, b.trajectory(), cb, slot);
    blend(dtw, ca.len(), speed_term(a.speed[slot], b.speed[slot]), t)
}

/// A query made ready for `JointRanges`: its trajectory and codes, and for every joint and
/// sample the envelope of what the samples within the band hold (the OR and AND of the codes,
/// the least and most of each coordinate), from which any row's DTWs are bounded below in one
/// pass over its samples.
#[derive(Clone, Debug)]
pub struct QueryJoints {
    trajectory: Vec<i8>,
    codes: [[u8; CODE_SAMPLES]; CODED_JOINT_COUNT],
    any: [[u8; CODE_SAMPLES]; CODED_JOINT_COUNT],
    all: [[u8; CODE_SAMPLES]; CODED_JOINT_COUNT],
    low: [[[i8; 3]; CODE_SAMPLES]; CODED_JOINT_COUNT],
    high: [[[i8; 3]; CODE_SAMPLES]; CODED_JOINT_COUNT],
}

impl QueryJoints {
    /// `query`'s joints; its trajectory must hold `CODE_SAMPLES` samples, as every value's does.
    pub fn new(query: &FeaturesView) -> Self {
        let n = CODE_SAMPLES;
        let w = band(n);
        let t = query.trajectory();
        debug_assert_eq!(t.len(), n * SAMPLE_WIDTH);
        let mut out = QueryJoints {
            trajectory: t.to_vec(),
            codes: [[0; CODE_SAMPLES]; CODED_JOINT_COUNT],
            any: [[0; CODE_SAMPLES]; CODED_JOINT_COUNT],
            all: [[0; CODE_SAMPLES]; CODED_JOINT_COUNT],
            low: [[[0; 3]; CODE_SAMPLES]; CODED_JOINT_COUNT],
            high: [[[0; 3]; CODE_SAMPLES]; CODED_JOINT_COUNT],
        };
        for slot in 0..CODED_JOINT_COUNT {
            let codes = query.codes(slot);
            out.codes[slot].copy_from_slice(codes);
            for i in 0..n {
                let (from, to) = (i.saturating_sub(w), (i + w).min(n - 1));
                let (mut any, mut all) = (0u8, 0x1fu8);
                let (mut low, mut high) = ([i8::MAX; 3], [i8::MIN; 3]);
                for j in from..=to {
                    any |= codes[j];
                    all &= codes[j];
                    for k in 0..3 {
                        let v = t[j * SAMPLE_WIDTH + 3 * slot + k];
                        low[k] = low[k].min(v);
                        high[k] = high[k].max(v);
                    }
                }
                (out.any[slot][i], out.all[slot][i]) = (any, all);
                (out.low[slot][i], out.high[slot][i]) = (low, high);
            }
        }
        out
    }

    /// Lower bounds of both DTWs of joint `slot` against a row of this trajectory and codes:
    /// every sample of the row is matched to at least one of the query's within the band, which
    /// costs at least the distance to their envelope (`code_lower_bound`'s argument, for the
    /// trajectory too).
    fn envelope_bounds(&self, row: &[i8], codes: &[u8; CODE_SAMPLES], slot: usize) -> (u32, f64) {
        let row: &Samples = fixed(row);
        assert!(slot < CODED_JOINT_COUNT);
        let (mut code_sum, mut track) = (0u32, 0u32);
        for (i, &c) in codes.iter().enumerate() {
            let (any, all) = (self.any[slot][i], self.all[slot][i]);
            code_sum += POPCOUNT[(((c & !any) | (!c & all)) & 0x1f) as usize];
            for k in 0..3 {
                let v = row[i * SAMPLE_WIDTH + 3 * slot + k] as i32;
                let (lo, hi) = (self.low[slot][i][k] as i32, self.high[slot][i][k] as i32);
                let gap = (lo - v).max(v - hi).max(0);
                track += (gap * gap) as u32;
            }
        }
        let n = codes.len();
        (code_sum, (track as f64 / n as f64).sqrt() * QUANTUM as f64)
    }
}

/// What is known of the joint distances of a pair whose speeds are not known (an index entry
/// keeps a row's trajectory and codes but not its speeds): for each joint, where its distance
/// could fall against a threshold, learnt as cheaply as the threshold allows and kept.
pub struct JointRanges<'a, C: FnMut(usize) -> [u8; CODE_SAMPLES]> {
    /// The row's trajectory and its codes, joint by joint (`<~>`'s left side).
    row: &'a [i8],
    row_codes: C,
    query: &'a QueryJoints,
    known: [Known; CODED_JOINT_COUNT],
}

/// What `JointRanges` knows of one joint's distance (each with the speed term at its least for
/// the lower end and at its most, 1, for the upper one).
#[derive(Clone, Copy)]
enum Known {
    Nothing,
    /// From the envelopes' bound to the diagonal path's distance, the codes kept.
    Roughly(f64, f64, [u8; CODE_SAMPLES]),
    /// From the first to the second, the DTWs computed.
    Between(f64, f64),
}

impl<'a, C: FnMut(usize) -> [u8; CODE_SAMPLES]> JointRanges<'a, C> {
    pub fn new(row: &'a [i8], row_codes: C, query: &'a QueryJoints) -> Self {
        JointRanges {
            row,
            row_codes,
            query,
            known: [Known::Nothing; CODED_JOINT_COUNT],
        }
    }

    /// Whether joint `slot`'s distance could be at most `threshold`, and whether it could be
    /// above it (`cascade::least_penalty`'s question). Each DTW lies between its envelope bound
    /// and its diagonal path's cost, and the distance grows with each of its parts (every
    /// operation rounds monotonically), so these two, one pass over the samples each, settle
    /// most thresholds; otherwise the DTWs are computed, and the speed term alone, from 0 to 1,
    /// is left unknown.
    pub fn sides(&mut self, slot: usize, threshold: f64) -> (bool, bool) {
        loop {
            match self.known[slot] {
                Known::Between(low, high) => return (low <= threshold, high > threshold),
                Known::Roughly(_, high, _) if high <= threshold => return (true, false),
                Known::Roughly(low, _, _) if low > threshold => return (false, true),
                Known::Roughly(_, _, codes) => {
                    let q = self.query;
                    let (dtw, t) =
                        joint_dtws(self.row, &codes, &q.trajectory, &q.codes[slot], slot);
                    let n = codes.len();
                    self.known[slot] = Known::Between(blend(dtw, n, 0.0, t), blend(dtw, n, 1.0, t));
                }
                Known::Nothing => {
                    let codes = (self.row_codes)(slot);
                    let q = self.query;
                    let n = codes.len();
                    let (most, t_most) =
                        joint_diagonal(self.row, &codes, &q.trajectory, &q.codes[slot], slot);
                    let (least, t_least) = q.envelope_bounds(self.row, &codes, slot);
                    self.known[slot] = Known::Roughly(
                        blend(least, n, 0.0, t_least),
                        blend(most, n, 1.0, t_most),
                        codes,
                    );
                }
            }
        }
    }
}

/// `joint_dtws` along the diagonal path alone (sample `i` against sample `i`): at least what
/// each DTW finds, the diagonal being one of the paths it chooses from.
fn joint_diagonal(ta: &[i8], ca: &[u8], tb: &[i8], cb: &[u8], slot: usize) -> (u32, f64) {
    let (ta, tb): (&Samples, &Samples) = (fixed(ta), fixed(tb));
    let (ca, cb): (&[u8; CODE_SAMPLES], &[u8; CODE_SAMPLES]) = (fixed(ca), fixed(cb));
    assert!(slot < CODED_JOINT_COUNT);
    let n = ca.len();
    let (mut codes, mut track) = (0u32, 0u32);
    for i in 0..n {
        let o = i * SAMPLE_WIDTH + 3 * slot;
        codes += hamming(ca[i], cb[i]);
        for k in 0..3 {
            let d = ta[o + k] as i32 - tb[o + k] as i32;
            track += (d * d) as u32;
        }
    }
    (codes, (track as f64 / n as f64).sqrt() * QUANTUM as f64)
}

/// An exact lower bound of `joint_distance(a, b, slot)`: the code envelope bound in place of the
/// code DTW, the exact speed term, and no credit for the trajectory part.
pub fn joint_lower_bound(a: &FeaturesView, b: &FeaturesView, slot: usize) -> f64 {
    let (ca, cb) = (a.codes(slot), b.codes(slot));
    let w = band(ca.len());
    let lb = code_lower_bound(ca, cb, w).max(code_lower_bound(cb, ca, w));
    (1.0 - TRAJECTORY_WEIGHT) * code_part(lb, ca.len(), speed_term(a.speed[slot], b.speed[slot]))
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
            if j.draw() > 0.6 {
                c = ((j.draw() + 1.0) * 15.9) as u8 & 31;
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
    fn both_joint_dtws_are_the_two_banded_dtws_cell_by_cell() {
        let mut j = crate::method::test_poses::Jitter::new(11);
        let mut byte = move || (j.draw() * 128.0).clamp(-128.0, 127.0) as i8;
        for round in 0..300 {
            // Any coordinates (the extremes included) and any code bytes.
            let (mut ta, mut tb) = (
                vec![0i8; CODE_SAMPLES * SAMPLE_WIDTH],
                vec![0i8; CODE_SAMPLES * SAMPLE_WIDTH],
            );
            for v in ta.iter_mut().chain(tb.iter_mut()) {
                *v = if round % 10 == 0 {
                    [i8::MIN, i8::MAX][byte() as usize & 1]
                } else {
                    byte()
                };
            }
            let (ca, cb): (Vec<u8>, Vec<u8>) = (0..CODE_SAMPLES)
                .map(|_| (byte() as u8, byte() as u8))
                .unzip();
            for slot in 0..CODED_JOINT_COUNT {
                // The vector unit's code and the portable one alike.
                let (codes, track) = joint_dtws(&ta, &ca, &tb, &cb, slot);
                assert_eq!(
                    (codes, track),
                    joint_dtws_portable(&ta, &ca, &tb, &cb, slot)
                );
                let w = band(CODE_SAMPLES);
                assert_eq!(
                    codes,
                    banded_dtw(CODE_SAMPLES, w, 0, u32::MAX, |i, j| hamming(ca[i], cb[j]))
                );
                let sum = banded_dtw(CODE_SAMPLES, w, 0, u32::MAX, |i, j| {
                    (0..3)
                        .map(|k| {
                            let d = ta[i * SAMPLE_WIDTH + 3 * slot + k] as i32
                                - tb[j * SAMPLE_WIDTH + 3 * slot + k] as i32;
                            (d * d) as u32
                        })
                        .sum()
                });
                assert_eq!(
                    track,
                    (sum as f64 / CODE_SAMPLES as f64).sqrt() * QUANTUM as f64
                );
            }
        }
    }

    #[test]
    fn identical_sequences_are_at_distance_zero() {
        let a = codes(3);
        assert_eq!(code_dtw(&a, &a, band(32), u32::MAX), 0);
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

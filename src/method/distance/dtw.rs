//! Banded dynamic time warping, the engine of the method's sequence distances (the per-joint
//! distance runs its two over a band it costs first, `joint::dtws_over_diagonals`, to the same
//! sums).

/// What `banded_dtw` holds in the cells outside the band: every sum it compares must stay below.
pub const OUTSIDE_BAND: u32 = u32::MAX / 4;

/// Banded DTW over two sequences of `n` samples (n <= 64): the smallest sum of `cost(i, j)`
/// along a warping path within `|i - j| <= w`, each step that holds one side still (a
/// horizontal or vertical step) adding `step_penalty`. Two rows padded by one cell on each side
/// and used in turn, the left neighbour kept in a register: the inner loop has no branches and
/// one serial dependency (a min and an add). Stops early, returning `u32::MAX`, once every cell
/// of a row exceeds `cutoff`.
#[inline(always)]
pub fn banded_dtw(
    n: usize,
    w: usize,
    step_penalty: u32,
    cutoff: u32,
    mut cost: impl FnMut(usize, usize) -> u32,
) -> u32 {
    const INF: u32 = OUTSIDE_BAND;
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

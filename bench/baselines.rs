//! The comparison methods of the retrieval benchmark, in the benchmark rather than the shipped
//! library, and in Rust so that every method is measured in the same language and process:
//! - multivariate DTW on body-normalised joint positions (full length, Sakoe-Chiba band 15%), what
//!   a DTW script would do, and the same over positions with their velocities;
//! - a fixed-length embedding of the same positions (resampled to 32 frames, flattened), compared
//!   by L2, what a pgvector user would do.

use pg_motion::method::coding::body_frame::{body_frames, body_scale, Positions};
use pg_motion::method::distance::joint::BAND_FRACTION;
use pg_motion::method::value::trajectory::{normalised_positions, resample_rows, SAMPLE_WIDTH};

/// Frames of the embedding.
pub const EMBEDDING_FRAMES: usize = 32;

/// Body-normalised positions of a clip, `frames x 51` (16 joints and the root).
pub fn positions_for_dtw(values: &[f32]) -> Vec<f32> {
    let p = Positions::new(values);
    let scale = body_scale(&p);
    normalised_positions(&p, &body_frames(&p, scale), scale)
}

/// The fixed-length embedding: 32 frames x 51 coordinates.
pub fn embedding(values: &[f32]) -> Vec<f32> {
    resample_rows(&positions_for_dtw(values), SAMPLE_WIDTH, EMBEDDING_FRAMES)
}

/// Seconds of motion a velocity is expressed over beside the positions (a joint's displacement in
/// that time, in body scales): 0.1 s ranked HDM05 best of 0.05, 0.1 and 0.2 s
/// (bench/results/retrieval.md, "Anchors").
pub const VELOCITY_SECONDS: f32 = 0.1;

/// Positions and velocities of a clip at `fps`, `frames x 102`: each frame's 51 body-normalised
/// coordinates, then their central-difference velocity over `seconds` (`VELOCITY_SECONDS`).
pub fn positions_and_velocities(positions: &[f32], fps: f32, seconds: f32) -> Vec<f32> {
    let n = positions.len() / SAMPLE_WIDTH;
    let row = |i: usize| &positions[i * SAMPLE_WIDTH..(i + 1) * SAMPLE_WIDTH];
    let mut out = Vec::with_capacity(n * 2 * SAMPLE_WIDTH);
    for i in 0..n {
        let (before, after) = (i.saturating_sub(1), (i + 1).min(n - 1));
        let span = (after - before).max(1) as f32 / fps;
        out.extend_from_slice(row(i));
        for (a, b) in row(after).iter().zip(row(before)) {
            out.push((a - b) / span * seconds);
        }
    }
    out
}

pub fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| ((x - y) as f64).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Multivariate DTW between two clips of possibly different lengths: squared Euclidean local cost
/// over a frame's `width` coordinates (51, or a part's), band of 15% of the longer clip (widened
/// to the length difference so a path exists), root mean square along the best path normalised by
/// the longer length.
pub fn position_dtw(a: &[f32], b: &[f32], width: usize) -> f64 {
    multivariate_dtw(a, b, width)
}

/// `position_dtw` over positions with velocities (`positions_and_velocities`, twice the
/// positions' `width` a frame).
pub fn velocity_dtw(a: &[f32], b: &[f32], width: usize) -> f64 {
    multivariate_dtw(a, b, 2 * width)
}

/// The coordinates of `rows` (each `mask.len()` wide) that `mask` keeps: a part's, for comparing
/// it alone.
pub fn keep(rows: &[f32], mask: &[bool]) -> Vec<f32> {
    rows.chunks_exact(mask.len())
        .flat_map(|row| row.iter().zip(mask).filter(|(_, &k)| k).map(|(&v, _)| v))
        .collect()
}

/// The DTW of `position_dtw` over frames of `width` values.
fn multivariate_dtw(a: &[f32], b: &[f32], width: usize) -> f64 {
    let n = a.len() / width;
    let m = b.len() / width;
    let w = ((BAND_FRACTION * n.max(m) as f64).ceil() as usize).max(n.abs_diff(m));
    const INF: f64 = f64::INFINITY;
    let mut prev = vec![INF; m];
    let mut curr = vec![INF; m];
    for i in 0..n {
        // The band follows the diagonal of the n x m grid.
        let centre = if n > 1 { i * (m - 1) / (n - 1) } else { 0 };
        let lo = centre.saturating_sub(w);
        let hi = (centre + w).min(m - 1);
        let ra = &a[i * width..(i + 1) * width];
        for c in curr.iter_mut() {
            *c = INF;
        }
        for j in lo..=hi {
            let rb = &b[j * width..(j + 1) * width];
            let mut cost = 0f32;
            for k in 0..width {
                let d = ra[k] - rb[k];
                cost += d * d;
            }
            let best = if i == 0 && j == 0 {
                0.0
            } else {
                let up = if i > 0 { prev[j] } else { INF };
                let left = if j > 0 { curr[j - 1] } else { INF };
                let diag = if i > 0 && j > 0 { prev[j - 1] } else { INF };
                up.min(left).min(diag)
            };
            curr[j] = best + cost as f64;
        }
        std::mem::swap(&mut prev, &mut curr);
    }
    (prev[m - 1] / n.max(m) as f64).sqrt()
}

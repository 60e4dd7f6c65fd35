//! The bound an index entry gives: a lower bound of `<~>` for every value below it, under any
//! model (see the room's notes in `mod.rs`).

use super::keys::{as_i8, Header, HEADER, LEAF, PAIRS, STRIDE};
use crate::method::distance::trajectory::{
    box_distance_widened, trajectory_distance_widened, widen, widen_sample, CoordinateWeights,
    WideSample, LANES,
};
use crate::method::value::format::TRAJECTORY_SAMPLES;
use crate::method::value::trajectory::{QUANTUM, ROOT_ROW, SAMPLE_WIDTH};
use crate::method::value::view::FeaturesView;

/// A query made ready for bounding many keys under one model: its trajectory widened once (an
/// index scan bounds thousands of entries with the same query), and the model's coordinate
/// weights, which the bound weighs the gaps by as the model's distance weighs the differences.
#[derive(Clone, Debug)]
pub struct PreparedQuery {
    samples: Vec<WideSample>,
    weights: CoordinateWeights,
    /// A query of three tracked points (`method::tracked`), whose frame each row gives anew:
    /// bounded exactly at a leaf, and by its points' heights above one.
    tracked: bool,
}

impl PreparedQuery {
    pub fn new(query: &FeaturesView, weights: &CoordinateWeights) -> Self {
        PreparedQuery {
            samples: widen(query.trajectory()),
            weights: *weights,
            tracked: query
                .part
                .is_some_and(crate::method::parts::Part::is_tracked),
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
            if self.tracked {
                let row = crate::method::tracked::tracked_trajectory(body);
                return trajectory_distance_widened(&self.samples, &row, QUANTUM, &self.weights);
            }
            return trajectory_distance_widened(&self.samples, body, QUANTUM, &self.weights);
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
        if self.tracked {
            return self.tracked_box_bound(&mut min[..n], &mut max[..n]);
        }
        box_distance_widened(&self.samples, &min[..n], &max[..n], QUANTUM, &self.weights)
    }

    /// A lower bound of a tracked query's distance to any row of a box (`min`, `max` per sample,
    /// in quanta): the same DTW over the heights alone. Each row's tracked frame turns its
    /// points about the vertical and shifts them by its own head's mean position, which a box
    /// cannot follow across and along the ground; but a point's height in that frame is its
    /// height in the row's (relative to the root, plus the root's) less the head's mean height,
    /// which the box bounds by interval sums. The other coordinates are left unbounded (their
    /// gaps are zero), so the bound is the height terms of the distance, never more.
    fn tracked_box_bound(&self, min: &mut [WideSample], max: &mut [WideSample]) -> f64 {
        use crate::method::coding::skeleton::{coded_slot, HEAD};
        use crate::method::tracked::TRACKED;
        let up = |row: usize| row * 3 + 1;
        let (root, head) = (up(ROOT_ROW), up(coded_slot(HEAD)));
        let height = |s: &WideSample, lane: usize| s[lane] as f64 + s[root] as f64;
        let n = min.len() as f64;
        let head_low = min.iter().map(|s| height(s, head)).sum::<f64>() / n;
        let head_high = max.iter().map(|s| height(s, head)).sum::<f64>() / n;
        // Wider than any quantised coordinate (+-127) on either side: no gap, whatever the query.
        const OPEN: i16 = 512;
        // The box's samples become the heights' intervals in place (the padding lanes stay 0).
        for (low, high) in min.iter_mut().zip(max.iter_mut()) {
            let (box_low, box_high) = (*low, *high);
            low[..SAMPLE_WIDTH].fill(-OPEN);
            high[..SAMPLE_WIDTH].fill(OPEN);
            for joint in TRACKED {
                let lane = up(coded_slot(joint));
                // The row's tracked height is this rounded and clamped as its quantisation does.
                low[lane] = (height(&box_low, lane) - head_high)
                    .floor()
                    .clamp(-127.0, 127.0) as i16;
                high[lane] = (height(&box_high, lane) - head_low)
                    .ceil()
                    .clamp(-127.0, 127.0) as i16;
            }
        }
        box_distance_widened(&self.samples, min, max, QUANTUM, &self.weights)
    }

    /// A lower bound of `query <~> v` for every value `v` below the key, under any model with
    /// these coordinate weights: the cascade's own bound of its score, of this key's trajectory
    /// bound.
    pub fn score_lower_bound(&self, key: &[u8]) -> f64 {
        crate::method::distance::cascade::score_lower_bound(self.trajectory_lower_bound(key))
    }
}

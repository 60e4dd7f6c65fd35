//! The bound an index entry gives: a lower bound of `<~>` for every value below it, under any
//! model with the query's coordinate weights, and at a coded leaf under the query's tree (see
//! the room's notes in `mod.rs`).

use super::keys::{
    as_i8, leaf_trajectory_in, Header, Lanes, LeafBuffer, LeafCodes, HEADER, LEAF_BUFFER, PAIRS,
    STRIDE,
};
use crate::method::distance::cascade::least_penalty;
use crate::method::distance::joint::{JointRanges, QueryJoints};
use crate::method::distance::trajectory::{
    box_distance, trajectory_distance_padded, trajectory_distance_widened, widen,
    CoordinateWeights, WideSample, PADDING,
};
use crate::method::tree::Model;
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
    /// The lanes of a packed leaf's samples this query reads: the coordinates its weights count
    /// and its tree's joints (every lane for a query of tracked points, whose frame a leaf's
    /// other rows give).
    lanes: Lanes,
    /// A query of three tracked points (`method::tracked`), whose frame each row gives anew:
    /// bounded exactly at a leaf, and by its points' heights above one.
    tracked: bool,
    /// The statement's tree and what of the query it compares joint by joint (`with_tree`).
    tree: Option<Box<QueryTree>>,
    /// The least bound of a leaf this query has been bounded against so far that the tree may
    /// accept (for a leaf it accepts, the bound is the pair's score).
    best_leaf: std::cell::Cell<f64>,
    /// Where a leaf's trajectory is unpacked (or copied) and a box's highs are copied, with the
    /// padding after them that the DTWs read in place: kept from key to key rather than cleared
    /// for each. Every leaf writes the same lanes (`lanes`, which hold all its bound reads) and
    /// every box the cells its bound reads, so what an earlier key left is either overwritten
    /// first or lies in lanes that weigh nothing.
    scratch: std::cell::RefCell<LeafBuffer>,
}

/// A coded leaf is followed down the tree only when its bound is at most this much above the
/// best bound of a leaf the tree may accept seen so far (for such a leaf, the pair's score):
/// the rows a scan reads before its answers are complete lie about that close to the best. 0.1
/// spared the slow searches of ten hours of takes most of their rechecks where 0.05 spared few
/// and 0.2 cost more than it spared (bench/results/index_tuning.md, "Following the tree at the
/// leaves"). A leaf above it is bounded by its trajectory alone, which costs only its row's
/// recheck, should the scan read it.
pub const TREE_MARGIN: f64 = 0.1;

/// What a coded leaf is compared with to learn whether the tree must reject it, and how often
/// following the tree has paid in this scan.
#[derive(Clone, Debug)]
struct QueryTree {
    model: Model,
    joints: QueryJoints,
    /// Leaves followed down the tree, those found rejected, and leaves passed by since following
    /// stopped paying.
    followed: std::cell::Cell<u32>,
    rejected: std::cell::Cell<u32>,
    passed: std::cell::Cell<u32>,
}

/// Leaves a scan follows down the tree before it judges whether doing so pays.
const TREE_TRIAL: u32 = 64;
/// Following pays while at least this share of the leaves followed are found rejected: a query
/// whose nearest rows the tree accepts gains nothing from it, and following every leaf near the
/// best made the new-clip top ten over 100,000 clips a quarter slower at p95; a quarter kept the
/// clips' latency and the takes' gains, a half did no better (bench/results/index_tuning.md,
/// "Following the tree at the leaves").
const TREE_PAYS: f64 = 0.25;
/// While it does not pay, one leaf in this many is still followed, to see whether it does again.
const TREE_SAMPLE: u32 = 16;

impl QueryTree {
    fn worth_following(&self) -> bool {
        let (followed, rejected) = (self.followed.get(), self.rejected.get());
        if followed < TREE_TRIAL || rejected as f64 >= TREE_PAYS * followed as f64 {
            return true;
        }
        let passed = self.passed.get() + 1;
        self.passed.set(passed % TREE_SAMPLE);
        passed == TREE_SAMPLE
    }

    fn followed(&self, rejected: bool) {
        self.followed.set(self.followed.get().saturating_add(1));
        self.rejected
            .set(self.rejected.get().saturating_add(rejected as u32));
    }
}

impl PreparedQuery {
    pub fn new(query: &FeaturesView, weights: &CoordinateWeights) -> Self {
        let tracked = query
            .part
            .is_some_and(crate::method::parts::Part::is_tracked);
        let lanes = if tracked {
            Lanes::ALL
        } else {
            Lanes::covering(&weights.weighed())
        };
        PreparedQuery {
            samples: widen(query.trajectory()),
            weights: *weights,
            lanes,
            tracked,
            tree: None,
            best_leaf: std::cell::Cell::new(f64::INFINITY),
            scratch: std::cell::RefCell::new([0; LEAF_BUFFER]),
        }
    }

    /// The same query bounded with the tree of `model` too, the model the statement compares
    /// it with: a coded leaf whose joint distances, whatever its speeds, can only lead the tree
    /// to rejecting leaves is bounded with the least penalty those leaves give, so a scan reads
    /// a row the tree must reject only once better ones are read. A query from
    /// tracked points (no codes), or whose speeds are not all finite and non-negative, is
    /// bounded by its trajectory alone.
    pub fn with_tree(mut self, query: &FeaturesView, model: &Model) -> Self {
        let speeds_known = query.speed.iter().all(|v| v.is_finite() && *v >= 0.0);
        if self.tracked || !speeds_known {
            return self;
        }
        // The leaves the tree follows are read in its joints' rows as well.
        let mut needed = self.weights.weighed();
        for slot in model.nodes.iter().filter_map(|n| n.joint) {
            needed[3 * slot..3 * slot + 3].fill(true);
        }
        self.lanes = Lanes::covering(&needed);
        self.tree = Some(Box::new(QueryTree {
            model: model.clone(),
            joints: QueryJoints::new(query),
            followed: Default::default(),
            rejected: Default::default(),
            passed: Default::default(),
        }));
        self
    }

    /// The lanes of a packed leaf's samples this query reads.
    #[cfg(test)]
    pub(super) fn lanes(&self) -> Lanes {
        self.lanes
    }

    /// The same query reading `lanes` of a packed leaf instead (every lane, to compare with).
    #[cfg(test)]
    pub(super) fn with_lanes(mut self, lanes: Lanes) -> Self {
        self.lanes = lanes;
        self
    }

    /// The least penalty the tree could give the row of coded leaf `key`, of trajectory
    /// `trajectory`, against this query: above 0 where it must reject the row.
    fn tree_penalty(&self, tree: &QueryTree, key: &[u8], trajectory: &[i8]) -> f64 {
        let leaf = LeafCodes::of(key);
        // The row is `<~>`'s left side, as in `s.features <~> query`.
        let mut ranges = JointRanges::new(trajectory, |slot| leaf.codes(slot), &tree.joints);
        least_penalty(&tree.model, |slot, threshold| ranges.sides(slot, threshold))
    }

    /// A lower bound of the (penalised, banded) trajectory DTW between the query and any value
    /// below the key, in body scales: that DTW itself for a leaf key, 0 where nothing can be
    /// bounded (a damaged key, or one of another layout).
    pub fn trajectory_lower_bound(&self, key: &[u8]) -> f64 {
        let mut buffer = self.scratch.borrow_mut();
        self.header_of(key)
            .map_or(0.0, |h| self.trajectory_bound(key, &h, &mut buffer).0)
    }

    /// The header of `key` when it is one this query can bound (of its sample count).
    fn header_of(&self, key: &[u8]) -> Option<Header> {
        Header::read(key).filter(|h| h.samples == self.samples.len())
    }

    /// `trajectory_lower_bound` of a key whose header `h` was read (`header_of`), and for a leaf
    /// its trajectory (decoded or copied into `buffer`, whence the DTW reads it in place).
    fn trajectory_bound<'a>(
        &self,
        key: &'a [u8],
        h: &Header,
        buffer: &'a mut LeafBuffer,
    ) -> (f64, Option<&'a [i8]>) {
        let n = self.samples.len();
        if h.is_leaf() {
            let Some(cells) = leaf_trajectory_in(key, h, buffer, self.lanes) else {
                return (0.0, None);
            };
            let buffer: &'a LeafBuffer = buffer;
            let t = &buffer[..cells];
            let bound = if self.tracked {
                let row = crate::method::tracked::tracked_trajectory(t);
                trajectory_distance_widened(&self.samples, &row, QUANTUM, &self.weights)
            } else {
                let padded = &buffer[..cells + PADDING];
                trajectory_distance_padded(&self.samples, padded, QUANTUM, &self.weights)
            };
            return (bound, Some(t));
        }
        let body = as_i8(&key[HEADER..]);
        // Sample j reads row j / stride.
        let stride = if h.kind == PAIRS { STRIDE } else { 1 };
        let cells = n / stride * SAMPLE_WIDTH;
        let (lows, highs) = body.split_at(cells);
        let bound = if self.tracked {
            self.tracked_box_bound(lows, highs, stride)
        } else {
            // The lows are read where they lie, the highs after them their padding; the highs,
            // last in the key, are read from a copy in `buffer`, which has room after them.
            buffer[..cells].copy_from_slice(highs);
            let (lows, highs) = (&body[..cells + PADDING], &buffer[..cells + PADDING]);
            box_distance(&self.samples, lows, highs, stride, QUANTUM, &self.weights)
        };
        (bound, None)
    }

    /// A lower bound of a tracked query's distance to any row of a box (its rows `lows` and
    /// `highs` as the key stores them, sample `j` in row `j / stride`, in quanta): the same DTW
    /// over the heights alone. Each row's tracked frame turns its points about the vertical and
    /// shifts them by its own head's mean position, which a box cannot follow across and along
    /// the ground; but a point's height in that frame is its height in the row's (relative to the
    /// root, plus the root's) less the head's mean height, which the box bounds by interval sums.
    /// The other coordinates are left open (i8's least and most, which hold every quantised
    /// coordinate, so their gaps are zero), so the bound is the height terms of the distance,
    /// never more.
    fn tracked_box_bound(&self, lows: &[i8], highs: &[i8], stride: usize) -> f64 {
        use crate::method::coding::skeleton::{coded_slot, HEAD};
        use crate::method::tracked::TRACKED;
        let up = |row: usize| row * 3 + 1;
        let (root, head) = (up(ROOT_ROW), up(coded_slot(HEAD)));
        let height = |s: &[i8], lane: usize| s[lane] as f64 + s[root] as f64;
        let n = self.samples.len();
        let mean_head = |rows: &[i8]| {
            let at = |j: usize| &rows[j / stride * SAMPLE_WIDTH..];
            (0..n).map(|j| height(at(j), head)).sum::<f64>() / n as f64
        };
        let (head_low, head_high) = (mean_head(lows), mean_head(highs));
        let mut low = [i8::MIN; TRAJECTORY_SAMPLES * SAMPLE_WIDTH + PADDING];
        let mut high = [i8::MAX; TRAJECTORY_SAMPLES * SAMPLE_WIDTH + PADDING];
        for at in (0..lows.len()).step_by(SAMPLE_WIDTH) {
            let (box_low, box_high) = (&lows[at..], &highs[at..]);
            for joint in TRACKED {
                let lane = up(coded_slot(joint));
                // The row's tracked height is this rounded and clamped as its quantisation does.
                low[at + lane] = (height(box_low, lane) - head_high)
                    .floor()
                    .clamp(-127.0, 127.0) as i8;
                high[at + lane] = (height(box_high, lane) - head_low)
                    .ceil()
                    .clamp(-127.0, 127.0) as i8;
            }
        }
        let padded = lows.len() + PADDING;
        box_distance(
            &self.samples,
            &low[..padded],
            &high[..padded],
            stride,
            QUANTUM,
            &self.weights,
        )
    }

    /// A lower bound of `query <~> v` for every value `v` below the key, under any model with
    /// these coordinate weights: the cascade's own bound of its score, of this key's trajectory
    /// bound; for a coded leaf that the tree (`with_tree`) must reject, that plus the least
    /// penalty the rejecting leaves give.
    pub fn score_lower_bound(&self, key: &[u8]) -> f64 {
        let header = self.header_of(key);
        let mut buffer = self.scratch.borrow_mut();
        let (t, trajectory) = header
            .as_ref()
            .map_or((0.0, None), |h| self.trajectory_bound(key, h, &mut buffer));
        let bound = crate::method::distance::cascade::score_lower_bound(t);
        let Some(tree) = &self.tree else {
            return bound;
        };
        match (header, trajectory) {
            (Some(h), Some(trajectory))
                if h.has_codes()
                    && bound <= self.best_leaf.get() + TREE_MARGIN
                    && tree.worth_following() =>
            {
                let penalty = self.tree_penalty(tree, key, trajectory);
                tree.followed(penalty > 0.0);
                if penalty > 0.0 {
                    return bound + penalty;
                }
                self.best_leaf.set(self.best_leaf.get().min(bound));
                bound
            }
            _ => bound,
        }
    }

    /// Whether the value of a coded (or packed) leaf key lasts from `shortest` to `longest`
    /// seconds, as `~@` measures it (frames over frame rate, both included); `None` for any
    /// other key.
    pub fn lasts_between(key: &[u8], shortest: f64, longest: f64) -> Option<bool> {
        Header::read(key).filter(Header::has_codes)?;
        let leaf = LeafCodes::of(key);
        let lasts = leaf.frames as f64 / leaf.fps as f64;
        Some(shortest <= lasts && lasts <= longest)
    }
}

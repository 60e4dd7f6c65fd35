//! Growing the tree: ID3 with C4.5-style thresholds on continuous attributes, stochastic ID3, and
//! LSID3's lookahead choice of attribute.

use super::model::{Model, Node};
use super::Example;
use crate::method::coding::skeleton::CODED_JOINT_COUNT;
use crate::rng::Rng;

/// How far a tree may grow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GrowParams {
    /// LSID3's lookahead: stochastic trees sampled per attribute and branch; 0 is plain ID3.
    pub r: usize,
    /// Fewest examples a leaf may hold.
    pub min_leaf: usize,
    /// Deepest a leaf may be (the root is depth 0).
    pub max_depth: usize,
    /// A leaf calls a pair similar when its share of same-class pairs is at least this.
    pub accept_share: f64,
    /// Each node's stored threshold is its learnt one times this: the "similar" branch reaches a
    /// little further than the training pairs put it (see the defaults).
    pub threshold_slack: f64,
    pub seed: u64,
}

/// Defaults chosen on the development data (bench/results/tuning.md, "The tree"): min_leaf 40 with accept_share
/// 0.2 keeps 85-95% of a query's matches in the similar set; max_depth 6 with threshold_slack 1.1
/// gave the best mAP with the shortest paths, since a query's matches sit a little further away
/// than the gallery pairs the thresholds were learnt from.
impl Default for GrowParams {
    fn default() -> Self {
        GrowParams {
            r: 2,
            min_leaf: 40,
            max_depth: 6,
            accept_share: 0.2,
            threshold_slack: 1.1,
            seed: 1,
        }
    }
}

fn entropy(same: usize, total: usize) -> f64 {
    if total == 0 || same == 0 || same == total {
        return 0.0;
    }
    let p = same as f64 / total as f64;
    -(p * p.log2() + (1.0 - p) * (1.0 - p).log2())
}

/// The best threshold of one attribute over some examples.
#[derive(Clone, Debug)]
struct Split {
    joint: usize,
    threshold: f64,
    gain: f64,
}

fn best_split(examples: &[Example], idx: &[u32], joint: usize, min_leaf: usize) -> Option<Split> {
    crate::interrupt::check();
    let n = idx.len();
    if n < 2 * min_leaf.max(1) {
        return None;
    }
    let mut values: Vec<(f32, bool)> = idx
        .iter()
        .map(|&i| {
            (
                examples[i as usize].distances[joint],
                examples[i as usize].same,
            )
        })
        .collect();
    values.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total_same = values.iter().filter(|v| v.1).count();
    let parent = entropy(total_same, n);
    let mut best: Option<Split> = None;
    let mut left_same = 0usize;
    for k in 0..n - 1 {
        crate::interrupt::check_every(k);
        if values[k].1 {
            left_same += 1;
        }
        let left = k + 1;
        if values[k].0 == values[k + 1].0 || left < min_leaf.max(1) || n - left < min_leaf.max(1) {
            continue;
        }
        let right_same = total_same - left_same;
        let children = (left as f64 * entropy(left_same, left)
            + (n - left) as f64 * entropy(right_same, n - left))
            / n as f64;
        let gain = parent - children;
        if best.as_ref().is_none_or(|b| gain > b.gain + 1e-12) {
            best = Some(Split {
                joint,
                threshold: (values[k].0 as f64 + values[k + 1].0 as f64) / 2.0,
                gain,
            });
        }
    }
    best.filter(|s| s.gain > 1e-9)
}

fn partition(examples: &[Example], idx: &[u32], split: &Split) -> (Vec<u32>, Vec<u32>) {
    idx.iter()
        .partition(|&&i| examples[i as usize].distances[split.joint] as f64 <= split.threshold)
}

fn candidate_splits(
    examples: &[Example],
    idx: &[u32],
    attrs: u32,
    params: &GrowParams,
    depth: usize,
) -> Vec<Split> {
    let same = idx.iter().filter(|&&i| examples[i as usize].same).count();
    if depth >= params.max_depth || same == 0 || same == idx.len() {
        return Vec::new();
    }
    (0..CODED_JOINT_COUNT)
        .filter(|j| attrs & (1 << j) != 0)
        .filter_map(|j| best_split(examples, idx, j, params.min_leaf))
        .collect()
}

/// Stochastic ID3's choice: an attribute with probability proportional to its gain.
fn pick_stochastic(splits: &[Split], rng: &mut Rng) -> usize {
    let total: f64 = splits.iter().map(|s| s.gain).sum();
    let mut x = rng.unit() * total;
    for (i, s) in splits.iter().enumerate() {
        x -= s.gain;
        if x <= 0.0 {
            return i;
        }
    }
    splits.len() - 1
}

/// Leaves of a tree grown by stochastic ID3 (the tree itself is not kept).
fn stochastic_leaves(
    examples: &[Example],
    idx: &[u32],
    attrs: u32,
    depth: usize,
    params: &GrowParams,
    rng: &mut Rng,
) -> usize {
    let splits = candidate_splits(examples, idx, attrs, params, depth);
    if splits.is_empty() {
        return 1;
    }
    let split = &splits[pick_stochastic(&splits, rng)];
    let (left, right) = partition(examples, idx, split);
    let rest = attrs & !(1 << split.joint);
    stochastic_leaves(examples, &left, rest, depth + 1, params, rng)
        + stochastic_leaves(examples, &right, rest, depth + 1, params, rng)
}

/// LSID3-Choose-Attribute: for each attribute, the sum over its two branches of the smallest of
/// `r` stochastic trees grown there without it; the attribute with the smallest sum wins (the
/// larger gain breaks ties). With r = 0, ID3's choice: the largest gain.
fn choose(
    examples: &[Example],
    idx: &[u32],
    attrs: u32,
    depth: usize,
    splits: &[Split],
    params: &GrowParams,
    rng: &mut Rng,
) -> usize {
    let by_gain = || {
        (0..splits.len())
            .max_by(|&a, &b| splits[a].gain.total_cmp(&splits[b].gain).then(b.cmp(&a)))
            .unwrap()
    };
    if params.r == 0 || splits.len() == 1 {
        return by_gain();
    }
    let mut best: Option<(usize, f64, usize)> = None; // total leaves, gain, index
    for (i, split) in splits.iter().enumerate() {
        let (left, right) = partition(examples, idx, split);
        let rest = attrs & !(1 << split.joint);
        let mut total = 0;
        for branch in [&left, &right] {
            total += (0..params.r)
                .map(|_| stochastic_leaves(examples, branch, rest, depth + 1, params, rng))
                .min()
                .unwrap();
        }
        let better = match best {
            None => true,
            Some((t, g, _)) => total < t || (total == t && split.gain > g + 1e-12),
        };
        if better {
            best = Some((total, split.gain, i));
        }
    }
    best.unwrap().2
}

fn leaf(examples: &[Example], idx: &[u32]) -> Node {
    let same = idx.iter().filter(|&&i| examples[i as usize].same).count();
    Node {
        joint: None,
        threshold: 0.0,
        similar: 0,
        dissimilar: 0,
        pairs: idx.len() as u32,
        same_pairs: same as u32,
        accepted: false,
        gain: 0.0,
    }
}

#[allow(clippy::too_many_arguments)]
fn grow(
    examples: &[Example],
    idx: &[u32],
    attrs: u32,
    depth: usize,
    params: &GrowParams,
    rng: &mut Rng,
    nodes: &mut Vec<Node>,
    all_similar: bool,
) -> u32 {
    let at = nodes.len() as u32;
    let mut node = leaf(examples, idx);
    nodes.push(node);
    let splits = candidate_splits(examples, idx, attrs, params, depth);
    if splits.is_empty() {
        // The leaf every "similar" answer leads to always calls the pair similar: a motion is then
        // always its own nearest neighbour.
        let share = node.share();
        nodes[at as usize].accepted = share >= params.accept_share || all_similar;
        return at;
    }
    let split = splits[choose(examples, idx, attrs, depth, &splits, params, rng)].clone();
    let (left, right) = partition(examples, idx, &split);
    let rest = attrs & !(1 << split.joint);
    let similar = grow(
        examples,
        &left,
        rest,
        depth + 1,
        params,
        rng,
        nodes,
        all_similar,
    );
    let dissimilar = grow(examples, &right, rest, depth + 1, params, rng, nodes, false);
    node.joint = Some(split.joint);
    // The subtrees learnt from the split at the learnt threshold; only the stored one widens.
    node.threshold = split.threshold * params.threshold_slack;
    node.similar = similar;
    node.dissimilar = dissimilar;
    node.gain = split.gain;
    nodes[at as usize] = node;
    at
}

/// Learns a tree from examples, splitting on every coded joint.
pub fn learn(examples: &[Example], params: &GrowParams) -> Model {
    learn_on(examples, params, crate::method::parts::ALL_CODED)
}

/// Learns a tree from examples that splits only on the coded joints whose bits `attrs` sets (a
/// part's `coded_bits`); with none, the tree is one leaf.
pub fn learn_on(examples: &[Example], params: &GrowParams, attrs: u32) -> Model {
    let mut rng = crate::rng::Rng::new(params.seed);
    let idx: Vec<u32> = (0..examples.len() as u32).collect();
    let mut nodes = Vec::new();
    grow(examples, &idx, attrs, 0, params, &mut rng, &mut nodes, true);
    Model::new(nodes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The XOR problem LSID3 was made for: the class is "joint 0 and joint 1 are both near or both
    /// far", neither alone says anything, and joint 2 carries a weak, misleading signal that greedy
    /// ID3 takes first.
    fn xor_examples(n: usize, seed: u64) -> Vec<Example> {
        let mut rng = Rng::new(seed);
        (0..n)
            .map(|_| {
                let mut d = [0f32; CODED_JOINT_COUNT];
                for v in d.iter_mut() {
                    *v = rng.unit() as f32;
                }
                let same = (d[0] < 0.5) == (d[1] < 0.5);
                // A decoy: a little more often low for same-class pairs.
                d[2] = if same {
                    (rng.unit() * 0.8) as f32
                } else {
                    (0.2 + rng.unit() * 0.8) as f32
                };
                Example { distances: d, same }
            })
            .collect()
    }

    #[test]
    fn lsid3_finds_a_smaller_tree_than_id3_on_xor() {
        let examples = xor_examples(600, 3);
        let base = GrowParams {
            r: 0,
            min_leaf: 5,
            max_depth: 6,
            ..Default::default()
        };
        let id3 = learn(&examples, &base);
        let lsid3 = learn(&examples, &GrowParams { r: 3, ..base });
        assert!(
            lsid3.leaves() < id3.leaves(),
            "LSID3 {} leaves, ID3 {} leaves",
            lsid3.leaves(),
            id3.leaves()
        );
        eprintln!(
            "XOR: ID3 {} leaves, LSID3(r=3) {} leaves",
            id3.leaves(),
            lsid3.leaves()
        );
    }

    #[test]
    fn the_same_seed_gives_the_same_tree() {
        let examples = xor_examples(300, 9);
        let p = GrowParams {
            r: 2,
            min_leaf: 5,
            ..Default::default()
        };
        assert_eq!(learn(&examples, &p), learn(&examples, &p));
    }

    #[test]
    fn a_part_s_tree_splits_on_the_part_s_joints_alone() {
        // Joints 0 and 1 decide the classes; a part without them must do without them.
        let examples = xor_examples(600, 3);
        let p = GrowParams {
            r: 2,
            min_leaf: 5,
            ..Default::default()
        };
        let everywhere = learn(&examples, &p);
        assert!(everywhere
            .nodes
            .iter()
            .any(|n| matches!(n.joint, Some(0 | 1))));
        let attrs = 0b1111_0000_0000_1100;
        let within = learn_on(&examples, &p, attrs);
        assert!(within.nodes.iter().any(|n| n.joint.is_some()));
        for n in &within.nodes {
            if let Some(j) = n.joint {
                assert!(attrs & (1 << j) != 0, "split on joint {j}");
            }
        }
        assert_eq!(learn_on(&examples, &p, 0).nodes.len(), 1);
    }

    #[test]
    fn a_pure_set_is_one_leaf() {
        let examples: Vec<Example> = (0..20)
            .map(|i| Example {
                distances: [i as f32 / 20.0; CODED_JOINT_COUNT],
                same: true,
            })
            .collect();
        let m = learn(&examples, &GrowParams::default());
        assert_eq!(m.nodes.len(), 1);
        assert!(m.nodes[0].accepted);
    }
}

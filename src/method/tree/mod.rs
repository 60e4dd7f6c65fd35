//! Learning the joint order (docs/method.md, "Learning the joint order"): a decision tree over pairs of motions whose
//! attributes are "joint j is similar: d_j <= theta", grown by ID3 or by LSID3 (Esmeir and
//! Markovitch, ICML 2004), the anytime lookahead variant.

pub mod defaults;
pub mod grow;
pub mod model;
pub mod pairs;
pub mod ranking;

pub use grow::{learn, learn_on, GrowParams};
pub use model::{Model, Node};

/// One training example: the 16 joint distances of a pair of motions, and whether the two are of
/// the same class.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Example {
    pub distances: [f32; crate::method::coding::skeleton::CODED_JOINT_COUNT],
    pub same: bool,
}

/// What a retrain asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainParams {
    pub grow: GrowParams,
    /// Pairs to learn from (half same-class); held-out pairs are a quarter of this.
    pub pairs: usize,
    /// Share of each class's motions kept out of training: their pairs measure the accuracy, and
    /// they are the queries of a retrain's check.
    pub held_out_share: f64,
    /// The part of the body the model compares; `None` for the whole body.
    pub part: Option<crate::method::parts::Part>,
    /// How sharply the coordinate weights follow their ratio (`ranking::WEIGHT_POWER`; the
    /// benchmark varies it, SQL does not).
    pub weight_power: f64,
    /// Trees that vote on the pairs the model's tree is then grown on (`VOTERS`; 1: the tree
    /// is grown on the labels themselves; the benchmark varies it, SQL does not).
    pub voters: usize,
}

/// Trees that vote on the pairs a retrain's tree is grown on (`learn_from_committee`); 1, no
/// committee: a committee of five ranked HDM05's new clips better (the model trained on both
/// development sets 0.923 -> 0.935 across actors), and with flatter weights up to DTW with
/// velocities, but those weights made the index bound 43% more entries and cost Bandai-2 0.03 mAP
/// (bench/results/coordinate_weights.md, "One tree learnt from a committee").
pub const VOTERS: usize = 1;
/// A committee labels this many pairs for each of `pairs`, so that the tree grown on its votes
/// sees more of the boundary it draws than any member did; three, the one count measured.
const VOTED_PAIRS_PER_PAIR: usize = 3;

impl Default for TrainParams {
    fn default() -> Self {
        TrainParams {
            grow: GrowParams::default(),
            // Enough pairs that every split's threshold is learnt from hundreds of them.
            pairs: 4000,
            held_out_share: 0.2,
            part: None,
            weight_power: ranking::WEIGHT_POWER,
            voters: VOTERS,
        }
    }
}

/// What `motion_retrain` (or `motion.train_model`) was given: each `None` (SQL NULL) takes the
/// default of [`TrainParams`]. These are the one home of the defaults and ranges.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrainOptions {
    pub r: Option<i64>,
    pub pairs: Option<i64>,
    pub min_leaf: Option<i64>,
    pub max_depth: Option<i64>,
    pub accept_share: Option<f64>,
    pub threshold_slack: Option<f64>,
    pub seed: Option<i64>,
    /// The part of the body to train for; `None` for the whole body.
    pub part: Option<crate::method::parts::Part>,
}

impl TrainParams {
    /// The parameters for `options`, defaults filled in, each checked against its range.
    pub fn from_options(o: &TrainOptions) -> crate::error::Result<TrainParams> {
        use crate::error::MotionError;
        let d = TrainParams::default();
        let whole = |v: Option<i64>, default: usize, lo: i64, hi: i64, name: &str| {
            let v = v.unwrap_or(default as i64);
            if (lo..=hi).contains(&v) {
                Ok(v as usize)
            } else {
                Err(MotionError::invalid(format!(
                    "{name} must be between {lo} and {hi}, not {v}"
                )))
            }
        };
        let share = |v: Option<f64>, default: f64, lo: f64, hi: f64, name: &str| {
            let v = v.unwrap_or(default);
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(v)
            } else {
                Err(MotionError::invalid(format!(
                    "{name} must be between {lo} and {hi}, not {v}"
                )))
            }
        };
        Ok(TrainParams {
            grow: GrowParams {
                r: whole(o.r, d.grow.r, 0, 8, "r")?,
                min_leaf: whole(o.min_leaf, d.grow.min_leaf, 1, 100_000, "min_leaf")?,
                max_depth: whole(o.max_depth, d.grow.max_depth, 1, 16, "max_depth")?,
                accept_share: share(
                    o.accept_share,
                    d.grow.accept_share,
                    0.0,
                    1.0,
                    "accept_share",
                )?,
                threshold_slack: share(
                    o.threshold_slack,
                    d.grow.threshold_slack,
                    0.5,
                    2.0,
                    "threshold_slack",
                )?,
                seed: o.seed.map(|s| s as u64).unwrap_or(d.grow.seed),
            },
            pairs: whole(o.pairs, d.pairs, 20, crate::limits::MAX_PAIRS, "pairs")?,
            held_out_share: d.held_out_share,
            part: o.part,
            weight_power: d.weight_power,
            voters: d.voters,
        })
    }

    /// The parameters as `motion.models.params` keeps them (the names of `motion_retrain`'s
    /// arguments).
    pub fn to_json(&self) -> serde_json::Value {
        let mut params = serde_json::json!({
            "r": self.grow.r,
            "pairs": self.pairs,
            "min_leaf": self.grow.min_leaf,
            "max_depth": self.grow.max_depth,
            "accept_share": self.grow.accept_share,
            "threshold_slack": self.grow.threshold_slack,
            "seed": self.grow.seed as i64,
        });
        if let Some(part) = self.part {
            params["part"] = part.name().into();
        }
        params
    }
}

/// A model learnt from labelled motions, with how it did on held-out pairs.
#[derive(Clone, Debug)]
pub struct Trained {
    pub model: Model,
    pub train_pairs: usize,
    pub held_out_pairs: usize,
    pub held_out_accuracy: f64,
    /// The motions kept out of training (indices), classes taking turns: no training pair holds
    /// one, so a retrain's check may query with them.
    pub held_out: Vec<usize>,
}

/// Splits motions into held-out and training ones, class by class: `share` of each class with two
/// members or more is held out (at least one, never all), so every class is among the queries of
/// a retrain's check and keeps training pairs. The held-out motions come back with the classes
/// taking turns, so a prefix of them is spread over the classes.
pub fn split_by_class(
    labels: &[u32],
    share: f64,
    rng: &mut crate::rng::Rng,
) -> (Vec<usize>, Vec<usize>) {
    let mut by_class: std::collections::BTreeMap<u32, Vec<usize>> = Default::default();
    for (i, &l) in labels.iter().enumerate() {
        by_class.entry(l).or_default().push(i);
    }
    let mut held_by_class = Vec::new();
    let mut training = Vec::new();
    for members in by_class.values_mut() {
        for i in (1..members.len()).rev() {
            let j = rng.below(i + 1);
            members.swap(i, j);
        }
        let hold = if members.len() >= 2 {
            ((members.len() as f64 * share).round() as usize).clamp(1, members.len() - 1)
        } else {
            0
        };
        held_by_class.push(members[..hold].to_vec());
        training.extend_from_slice(&members[hold..]);
    }
    let mut held_out = Vec::new();
    for turn in 0.. {
        let before = held_out.len();
        held_out.extend(held_by_class.iter().filter_map(|h| h.get(turn)));
        if held_out.len() == before {
            break;
        }
    }
    training.sort_unstable();
    (held_out, training)
}

/// Mixed into the seeds of the committee's pairs and of the pairs it labels.
const COMMITTEE_STREAM: u64 = 0xc0_3317_7ee5;

/// The tree grown on pairs of the `training` motions labelled by the majority of a committee of
/// `params.voters` trees: `first` (grown on the labels, as without a committee) and trees grown
/// as it was from pairs and seeds of their own.
fn learn_from_committee(
    motions: &[crate::method::value::view::FeaturesView],
    labels: &[u32],
    training: &[usize],
    params: &TrainParams,
    attrs: u32,
    first: Model,
) -> Model {
    let mut committee = vec![first];
    for k in 1..params.voters as u64 {
        let seed = params.grow.seed.wrapping_add(k);
        let mut rng = crate::rng::Rng::new(seed ^ COMMITTEE_STREAM);
        let examples = pairs::balanced_pairs(motions, labels, training, params.pairs, &mut rng);
        let grow = GrowParams {
            seed,
            ..params.grow
        };
        committee.push(learn_on(&examples, &grow, attrs));
    }
    let mut rng = crate::rng::Rng::new(params.grow.seed ^ COMMITTEE_STREAM);
    let count = params
        .pairs
        .saturating_mul(VOTED_PAIRS_PER_PAIR)
        .min(crate::limits::MAX_PAIRS as usize);
    let mut examples = pairs::balanced_pairs(motions, labels, training, count, &mut rng);
    label_by_majority(&committee, &mut examples);
    learn_on(&examples, &params.grow, attrs)
}

/// Labels each example similar where more than half of `committee` accept it, dissimilar
/// otherwise, whatever its classes were.
fn label_by_majority(committee: &[Model], examples: &mut [Example]) {
    for e in examples.iter_mut() {
        crate::interrupt::check();
        let votes = committee
            .iter()
            .filter(|m| m.nodes[m.leaf_of(&e.distances)].accepted)
            .count();
        e.same = 2 * votes > committee.len();
    }
}

/// Mixed into the seed for the coordinate weights' pairs.
const RANKING_STREAM: u64 = 0x5eed_0fc0_0d5e;

/// Learns a model from motions and their class labels (any ids): motions are split into training
/// and held-out ones, balanced pairs are drawn from each, the tree is grown on the training pairs
/// and scored on the held-out ones.
pub fn train(
    motions: &[crate::method::value::view::FeaturesView],
    labels: &[u32],
    params: &TrainParams,
) -> crate::error::Result<Trained> {
    use crate::error::MotionError;
    let classes: std::collections::BTreeSet<u32> = labels.iter().copied().collect();
    if classes.len() < 2 {
        return Err(MotionError::invalid(format!(
            "training needs at least two classes, the rows have {}",
            classes.len()
        )));
    }
    if motions.len() < 10 {
        return Err(MotionError::invalid(format!(
            "training needs at least 10 labelled motions, there are {}",
            motions.len()
        )));
    }
    let mut rng = crate::rng::Rng::new(params.grow.seed);
    let (held_out, training) = split_by_class(labels, params.held_out_share, &mut rng);
    let (held_out, training) = (&held_out[..], &training[..]);
    let train_examples = pairs::balanced_pairs(motions, labels, training, params.pairs, &mut rng);
    let test_examples =
        pairs::balanced_pairs(motions, labels, held_out, params.pairs / 4, &mut rng);
    let attrs = params
        .part
        .map_or(crate::method::parts::ALL_CODED, |p| p.coded_bits());
    let mut model = learn_on(&train_examples, &params.grow, attrs);
    if params.voters > 1 {
        model = learn_from_committee(motions, labels, training, params, attrs, model);
    }
    model.part = params.part;
    // From a stream of its own, so that the tree is the one the seed always gave.
    let mut ranking_rng = crate::rng::Rng::new(params.grow.seed ^ RANKING_STREAM);
    model.coordinates = ranking::learn_coordinate_weights(
        &model,
        motions,
        labels,
        training,
        params.weight_power,
        &mut ranking_rng,
    )?;
    let correct = test_examples
        .iter()
        .filter(|e| model.nodes[model.leaf_of(&e.distances)].accepted == e.same)
        .count();
    Ok(Trained {
        held_out: held_out.to_vec(),
        held_out_accuracy: if test_examples.is_empty() {
            f64::NAN
        } else {
            correct as f64 / test_examples.len() as f64
        },
        train_pairs: train_examples.len(),
        held_out_pairs: test_examples.len(),
        model,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tree of one split on joint 0 at `threshold`, accepting the pairs at or below it.
    fn stump(threshold: f64) -> Model {
        let node = |joint: Option<usize>, similar: u32, dissimilar: u32, accepted: bool| Node {
            joint,
            threshold: if joint.is_some() { threshold } else { 0.0 },
            similar,
            dissimilar,
            pairs: 1,
            same_pairs: 0,
            accepted,
            gain: 0.0,
        };
        Model::new(vec![
            node(Some(0), 1, 2, false),
            node(None, 0, 0, true),
            node(None, 0, 0, false),
        ])
    }

    #[test]
    fn the_committee_labels_a_pair_similar_where_most_of_its_trees_accept_it() {
        let committee = [stump(0.2), stump(0.5), stump(0.8)];
        let mut examples: Vec<Example> = [0.1f32, 0.3, 0.6, 0.9]
            .iter()
            .map(|&d| {
                let mut distances = [1.0f32; crate::method::coding::skeleton::CODED_JOINT_COUNT];
                distances[0] = d;
                // The labels the pairs came with are the opposite of what the votes say below.
                Example {
                    distances,
                    same: d > 0.4,
                }
            })
            .collect();
        label_by_majority(&committee, &mut examples);
        let labels: Vec<bool> = examples.iter().map(|e| e.same).collect();
        // 0.1: all three accept; 0.3: two of three; 0.6: one; 0.9: none.
        assert_eq!(labels, [true, true, false, false]);
        // A tie is not a majority.
        let mut tied = examples[2..3].to_vec();
        label_by_majority(&committee[1..], &mut tied);
        assert!(!tied[0].same);
    }
}

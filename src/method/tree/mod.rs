//! Learning the joint order (METHOD.md section 7): a decision tree over pairs of motions whose
//! attributes are "joint j is similar: d_j <= theta", grown by ID3 or by LSID3 (Esmeir and
//! Markovitch, ICML 2004), the anytime lookahead variant.

pub mod grow;
pub mod model;
pub mod pairs;
pub mod rng;

pub use grow::{learn, GrowParams};
pub use model::{Model, Node};

/// One training example: the 16 joint distances of a pair of motions, and whether the two are of
/// the same class.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Example {
    pub distances: [f32; crate::method::skeleton::CODED_JOINT_COUNT],
    pub same: bool,
}

/// What a retrain asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainParams {
    pub grow: GrowParams,
    /// Pairs to learn from (half same-class); held-out pairs are a quarter of this.
    pub pairs: usize,
    /// Share of the motions kept out of training, whose pairs measure the accuracy.
    pub held_out_share: f64,
}

impl Default for TrainParams {
    fn default() -> Self {
        TrainParams {
            grow: GrowParams::default(),
            pairs: 4000,
            held_out_share: 0.2,
        }
    }
}

/// A model learnt from labelled motions, with how it did on held-out pairs.
#[derive(Clone, Debug)]
pub struct Trained {
    pub model: Model,
    pub train_pairs: usize,
    pub held_out_pairs: usize,
    pub held_out_accuracy: f64,
}

/// Learns a model from motions and their class labels (any ids): motions are split into training
/// and held-out ones, balanced pairs are drawn from each, the tree is grown on the training pairs
/// and scored on the held-out ones.
pub fn train(
    motions: &[crate::method::features_view::FeaturesView],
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
    if params.pairs < 20 {
        return Err(MotionError::invalid("pairs must be at least 20"));
    }
    let mut rng = rng::Rng::new(params.grow.seed);
    let mut order: Vec<usize> = (0..motions.len()).collect();
    for i in (1..order.len()).rev() {
        let j = rng.below(i + 1);
        order.swap(i, j);
    }
    let held = ((motions.len() as f64 * params.held_out_share).round() as usize)
        .clamp(2, motions.len() - 2);
    let (held_out, training) = order.split_at(held);
    let train_examples = pairs::balanced_pairs(motions, labels, training, params.pairs, &mut rng);
    let test_examples =
        pairs::balanced_pairs(motions, labels, held_out, params.pairs / 4, &mut rng);
    let model = learn(&train_examples, &params.grow);
    let correct = test_examples
        .iter()
        .filter(|e| model.nodes[model.leaf_of(&e.distances)].accepted == e.same)
        .count();
    Ok(Trained {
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

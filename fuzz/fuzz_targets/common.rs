//! What more than one fuzz target compares against: a generated clip and a small model.

use pg_motion::method::tree::{Model, Node};
use pg_motion::method::value::features::MotionFeatures;
use pg_motion::method::value::params::FeatureParams;

/// A standing body swaying its arms: 24 frames of the 17 joints, the sway starting at `phase`.
pub fn swaying_clip(phase: f32) -> MotionFeatures {
    let mut values = Vec::new();
    for t in 0..24 {
        let s = (t as f32 * 0.3 + phase).sin() * 0.2;
        let frame: [[f32; 3]; 17] = [
            [0.0, 1.0, 0.0],
            [0.1, 0.95, 0.0],
            [-0.1, 0.95, 0.0],
            [0.1, 0.5, 0.05],
            [-0.1, 0.5, 0.05],
            [0.1, 0.08, 0.0],
            [-0.1, 0.08, 0.0],
            [0.1, 0.02, 0.12],
            [-0.1, 0.02, 0.12],
            [0.0, 1.35, 0.0],
            [0.0, 1.65, 0.02],
            [0.18, 1.45, 0.0],
            [-0.18, 1.45, 0.0],
            [0.2, 1.17, s],
            [-0.2, 1.17, -s],
            [0.21, 0.92, 2.0 * s],
            [-0.21, 0.92, -2.0 * s],
        ];
        values.extend(frame.iter().flatten());
    }
    MotionFeatures::compute(&values, 30.0, FeatureParams::default()).expect("a valid clip")
}

/// A tree of one decision: joint 3's distance against 0.3, similar below it.
pub fn one_decision_model() -> Model {
    let leaf = |accepted| Node {
        joint: None,
        threshold: 0.0,
        similar: 0,
        dissimilar: 0,
        pairs: 2,
        same_pairs: 1,
        accepted,
        gain: 0.0,
    };
    Model::new(vec![
        Node {
            joint: Some(3),
            threshold: 0.3,
            similar: 1,
            dissimilar: 2,
            ..leaf(false)
        },
        leaf(true),
        leaf(false),
    ])
}

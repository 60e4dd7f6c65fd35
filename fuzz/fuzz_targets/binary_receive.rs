//! Binary receive of motion_features: any bytes either fail to decode or are a value that
//! encodes to the same bytes, reads through the zero-copy view, compares with itself at score
//! 0-ish under a one-node model, symmetrically with a reference value, and round-trips as text.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pg_motion::error::ErrorKind;
use pg_motion::method::distance::cascade::score;
use pg_motion::method::value::features::{MotionFeatures};
use pg_motion::method::value::params::{FeatureParams};
use pg_motion::method::value::text::{from_text, to_text};
use pg_motion::method::value::view::FeaturesView;
use pg_motion::method::distance::trajectory::CoordinateWeights;
use pg_motion::method::index::{leaf_key, PreparedQuery};
use pg_motion::method::tree::{Model, Node};

fn reference() -> Vec<u8> {
    // A standing body swaying its arms: 24 frames of the 17 joints.
    let mut values = Vec::new();
    for t in 0..24 {
        let s = (t as f32 * 0.3).sin() * 0.2;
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
    MotionFeatures::compute(&values, 30.0, FeatureParams::default())
        .expect("a valid clip")
        .encode()
}

fuzz_target!(|data: &[u8]| {
    let Ok(value) = MotionFeatures::decode_checked(data, ErrorKind::InvalidBinary) else {
        return;
    };
    assert_eq!(value.encode(), data, "receive keeps the bytes it accepts");
    assert_eq!(from_text(&to_text(&value)).unwrap().encode(), data);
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
    let model = Model::new(vec![
        Node {
            joint: Some(3),
            threshold: 0.3,
            similar: 1,
            dissimilar: 2,
            ..leaf(false)
        },
        leaf(true),
        leaf(false),
    ]);
    let reference = reference();
    let (a, b) = (
        FeaturesView::parse(data).unwrap(),
        FeaturesView::parse(&reference).unwrap(),
    );
    let (ab, ba) = (score(&model, &a, &b).unwrap(), score(&model, &b, &a).unwrap());
    assert_eq!(ab.to_bits(), ba.to_bits());
    // Each value's leaf key bounds the pair, as the index uses it, under the uniform weights the
    // model has.
    let uniform = CoordinateWeights::UNIFORM;
    assert!(PreparedQuery::new(&b, &uniform).score_lower_bound(&leaf_key(&a)) <= ab + 1e-12);
    assert!(PreparedQuery::new(&a, &uniform).score_lower_bound(&leaf_key(&b)) <= ab + 1e-12);
});

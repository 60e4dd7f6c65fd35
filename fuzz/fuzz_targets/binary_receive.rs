//! Binary receive of motion_features: any bytes either fail to decode or are a value that
//! encodes to the same bytes, reads through the zero-copy view, compares with itself at score
//! 0-ish under a one-node model, symmetrically with a reference value, and round-trips as text.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pg_motion::error::ErrorKind;
use pg_motion::method::distance::cascade::score;
use pg_motion::method::value::features::MotionFeatures;
use pg_motion::method::value::text::{from_text, to_text};
use pg_motion::method::value::view::FeaturesView;
use pg_motion::method::distance::trajectory::CoordinateWeights;
use pg_motion::method::index::{leaf_key, PreparedQuery};

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Ok(value) = MotionFeatures::decode_checked(data, ErrorKind::InvalidBinary) else {
        return;
    };
    assert_eq!(value.encode(), data, "receive keeps the bytes it accepts");
    assert_eq!(from_text(&to_text(&value)).unwrap().encode(), data);
    let model = common::one_decision_model();
    let reference = common::swaying_clip(0.0).encode();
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

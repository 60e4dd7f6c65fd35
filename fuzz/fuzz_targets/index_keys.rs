//! Index keys as a damaged page could hold them: a leaf key (packed, as the index writes it), a
//! box of two leaves, or the input itself, with bytes of the input flipped into it. Whatever the
//! bytes, reading them never panics, and every bound is a number of at least 0 (a key that does
//! not decode covers everything, bounded by 0): the GiST support functions and the sorted
//! build's order read keys from disk.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pg_motion::method::distance::trajectory::CoordinateWeights;
use pg_motion::method::index::{build_order, growth_of, leaf_key, union_of, IndexKey, PreparedQuery};
use pg_motion::method::tree::{Model, Node};
use pg_motion::method::value::features::MotionFeatures;
use pg_motion::method::value::params::FeatureParams;
use pg_motion::method::value::view::FeaturesView;

/// A body swinging its arms for 24 frames at `phase`, as joint positions.
fn clip(phase: f32) -> MotionFeatures {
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
            [0.21, 0.92 + s, 2.0 * s],
            [-0.21, 0.92 - s, -2.0 * s],
        ];
        values.extend(frame.iter().flatten());
    }
    MotionFeatures::compute(&values, 30.0, FeatureParams::default()).expect("a valid clip")
}

fuzz_target!(|data: &[u8]| {
    let Some((&choice, patches)) = data.split_first() else {
        return;
    };
    let (a, b) = (clip(0.0), clip(1.3));
    let (a, b) = (FeaturesView::owned(a), FeaturesView::owned(b));
    let (leaf_a, leaf_b) = (leaf_key(&a), leaf_key(&b));
    let mut key = match choice % 3 {
        0 => leaf_a.clone(),
        1 => union_of([leaf_a.as_slice(), leaf_b.as_slice()]),
        _ => patches.to_vec(),
    };
    if choice % 3 != 2 && !key.is_empty() {
        for patch in patches.chunks_exact(3) {
            let at = u16::from_le_bytes([patch[0], patch[1]]) as usize % key.len();
            key[at] ^= patch[2];
        }
    }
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
    let uniform = CoordinateWeights::UNIFORM;
    for query in [&a, &b] {
        let plain = PreparedQuery::new(query, &uniform);
        let with_tree = PreparedQuery::new(query, &uniform).with_tree(query, &model);
        for bound in [
            plain.trajectory_lower_bound(&key),
            plain.score_lower_bound(&key),
            with_tree.score_lower_bound(&key),
        ] {
            assert!(bound >= 0.0, "a bound of {bound}");
        }
    }
    let _ = PreparedQuery::lasts_between(&key, 0.5, 2.0);
    let _ = IndexKey::decode(&key);
    let _ = build_order(&key);
    for growth in [growth_of(&key, &leaf_a), growth_of(&leaf_b, &key)] {
        assert!(growth >= 0.0, "a growth of {growth}");
    }
    let union = union_of([key.as_slice(), leaf_b.as_slice()]);
    // The union of anything with a leaf bounds that leaf no higher than its own bound.
    let q = PreparedQuery::new(&b, &uniform);
    assert!(q.trajectory_lower_bound(&union) <= q.trajectory_lower_bound(&leaf_b) + 1e-9);
});

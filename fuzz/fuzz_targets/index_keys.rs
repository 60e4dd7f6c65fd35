//! Index keys as a damaged page could hold them: a leaf key (packed, as the index writes it), a
//! box of two leaves, or the input itself, with bytes of the input flipped into it. Whatever the
//! bytes, reading them never panics, and every bound is a number of at least 0 (a key that does
//! not decode covers everything, bounded by 0): the GiST support functions and the sorted
//! build's order read keys from disk.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pg_motion::method::distance::trajectory::CoordinateWeights;
use pg_motion::method::index::{build_order, growth_of, leaf_key, union_of, IndexKey, PreparedQuery};
use pg_motion::method::parts::Part;
use pg_motion::method::value::view::FeaturesView;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((&choice, patches)) = data.split_first() else {
        return;
    };
    let (a, b) = (common::swaying_clip(0.0), common::swaying_clip(1.3));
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
    let model = common::one_decision_model();
    let uniform = CoordinateWeights::UNIFORM;
    // The whole body's weights, and a part's, which read a packed leaf in the part's lanes alone.
    let legs = CoordinateWeights::within(&Part::named("legs").unwrap().coordinates());
    for query in [&a, &b] {
        for weights in [&uniform, &legs] {
            let plain = PreparedQuery::new(query, weights);
            let with_tree = PreparedQuery::new(query, weights).with_tree(query, &model);
            for bound in [
                plain.trajectory_lower_bound(&key),
                plain.score_lower_bound(&key),
                with_tree.score_lower_bound(&key),
            ] {
                assert!(bound >= 0.0, "a bound of {bound}");
            }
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

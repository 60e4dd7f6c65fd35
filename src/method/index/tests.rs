//! The keys, their bound and the split, against their definitions.

use super::keys::{header, BOX};
use super::*;
use crate::method::distance::trajectory::{trajectory_distance_weighted, CoordinateWeights};
use crate::method::test_poses::walk_clip;
use crate::method::tree::ranking::apportion;
use crate::method::value::features::MotionFeatures;
use crate::method::value::trajectory::{QUANTUM, SAMPLE_WIDTH};
use crate::method::value::view::FeaturesView;

fn view(seed: u64, frames: usize) -> FeaturesView<'static> {
    FeaturesView::owned(
        MotionFeatures::compute(&walk_clip(frames, 30.0, seed), 30.0, Default::default()).unwrap(),
    )
}

/// Coordinate weights a model might learn: uniform, one coordinate group at the cap and the
/// rest spread, and seeded random shares (some coordinates at 0).
fn weight_sets() -> Vec<CoordinateWeights> {
    let mut rng = crate::rng::Rng::new(11);
    let mut out = vec![CoordinateWeights::UNIFORM];
    out.push(
        CoordinateWeights::new(&apportion(
            &(0..SAMPLE_WIDTH)
                .map(|k| if k < 6 { 1e6 } else { 1.0 })
                .collect::<Vec<_>>(),
        ))
        .unwrap(),
    );
    for _ in 0..3 {
        let shares: Vec<f64> = (0..SAMPLE_WIDTH)
            .map(|_| (rng.unit() * 3.0 - 1.0).max(0.0).powi(2))
            .collect();
        out.push(CoordinateWeights::new(&apportion(&shares)).unwrap());
    }
    // A part's: zero outside its joints, summing below the whole body's total.
    for part in ["head_hands", "lower_body"] {
        out.push(CoordinateWeights::within(
            &crate::method::parts::Part::named(part)
                .unwrap()
                .coordinates(),
        ));
    }
    out
}

/// Twelve walks of different lengths and seeds, their keys, and the box of them all.
fn walks_and_keys() -> (Vec<FeaturesView<'static>>, Vec<IndexKey>, IndexKey) {
    let values: Vec<_> = (0..12).map(|s| view(s, 40 + 5 * s as usize)).collect();
    let keys: Vec<IndexKey> = values.iter().map(IndexKey::of).collect();
    let all = keys
        .iter()
        .skip(1)
        .fold(keys[0].clone(), |acc, k| acc.union(k));
    (values, keys, all)
}

/// The bound of box key `key` (of either layout) as `box_distance` gives it from copies of the
/// rows the key stores, each padded by zeros.
fn copied_box_bound(q: &FeaturesView, key: &[u8], weights: &CoordinateWeights) -> f64 {
    use crate::method::distance::trajectory::{box_distance, widen, PADDING};
    let body: Vec<i8> = key[8..].iter().map(|&b| b as i8).collect();
    let stride = if body.len() == 2 * 16 * SAMPLE_WIDTH {
        1
    } else {
        STRIDE
    };
    let (lows, highs) = body.split_at(body.len() / 2);
    let padded = |rows: &[i8]| [rows, &[0; PADDING]].concat();
    let query = widen(q.trajectory());
    box_distance(
        &query,
        &padded(lows),
        &padded(highs),
        stride,
        QUANTUM,
        weights,
    )
}

#[test]
fn the_bound_never_exceeds_the_trajectory_distance_under_any_weights() {
    let (values, keys, all) = walks_and_keys();
    for weights in weight_sets() {
        for q in &values {
            let prepared = PreparedQuery::new(q, &weights);
            for (v, k) in values.iter().zip(&keys) {
                let t =
                    trajectory_distance_weighted(q.trajectory(), v.trajectory(), QUANTUM, &weights);
                for b in [k.encode(), all.encode()] {
                    let bound = prepared.trajectory_lower_bound(&b);
                    assert!(bound <= t + 1e-9);
                    // Read in place, as from a copy of the key's rows, to the last bit.
                    assert_eq!(bound, copied_box_bound(q, &b, &weights));
                }
                // A leaf's bound is the distance itself, to the last bit.
                assert_eq!(prepared.trajectory_lower_bound(&leaf_key(v)), t);
            }
            // A value's own key bounds its distance to itself by 0.
            assert_eq!(
                prepared.trajectory_lower_bound(&IndexKey::of(q).encode()),
                0.0
            );
        }
    }
    // And the bound is worth having: it separates walks of different lengths and seeds.
    let positive = values
        .iter()
        .flat_map(|q| {
            let prepared = PreparedQuery::new(q, &CoordinateWeights::UNIFORM);
            keys.iter()
                .map(move |k| prepared.trajectory_lower_bound(&k.encode()))
        })
        .filter(|&lb| lb > 0.0)
        .count();
    assert!(positive > values.len() * values.len() / 2, "{positive}");
    assert_eq!(keys[0].samples, 16);
    // A box of one value stays at full resolution; a box that pairing its samples widens by
    // at most COARSE_SLACK is stored as sample pairs, half a full box's size (a leaf key's).
    assert_eq!(keys[0].encode().len(), 8 + 2 * 16 * SAMPLE_WIDTH);
    let paired_costs = all.paired().spread() / all.spread() - 1.0;
    let stored = if paired_costs <= COARSE_SLACK {
        8 + 2 * 16 / STRIDE * SAMPLE_WIDTH
    } else {
        8 + 2 * 16 * SAMPLE_WIDTH
    };
    assert_eq!(
        all.encode().len(),
        stored,
        "pairing widens it by {paired_costs}"
    );
    let wide = IndexKey {
        min: vec![-100; 16 * SAMPLE_WIDTH],
        max: vec![100; 16 * SAMPLE_WIDTH],
        ..all.clone()
    }
    .union(&all);
    assert_eq!(wide.encode().len(), 8 + 2 * 16 / STRIDE * SAMPLE_WIDTH);
    // A leaf keeps its trajectory (packed: the first sample, four bits a later cell, a few cells
    // listed), its codes (5 bits each) and its duration, in less than a whole trajectory takes.
    for v in &values {
        let len = leaf_key(v).len();
        assert!(len < 8 + 16 * SAMPLE_WIDTH + 160 + 8, "{len}");
    }
    for q in &values {
        let prepared = PreparedQuery::new(q, &CoordinateWeights::UNIFORM);
        let t_all = prepared.trajectory_lower_bound(&all.encode());
        let t_fine = prepared.trajectory_lower_bound(&{
            let mut fine = header(16, BOX);
            fine.extend(all.min.iter().chain(&all.max).map(|&v| v as u8));
            fine
        });
        assert!(t_all <= t_fine + 1e-9);
    }
}

#[test]
fn a_tracked_query_is_bounded_by_every_box_it_is_below() {
    use crate::method::parts::Part;
    use crate::method::tracked::{features, tracked_trajectory, TRACKED};
    let (values, keys, all) = walks_and_keys();
    let weights = CoordinateWeights::within(&Part::TRACKED.coordinates());
    let mut positive = 0;
    for seed in 0..12u64 {
        // The query: a walk's head and wrists alone, every other joint NaN.
        let mut points = walk_clip(35 + 7 * seed as usize, 30.0, 100 + seed);
        for frame in points.chunks_exact_mut(crate::method::coding::skeleton::VALUES_PER_FRAME) {
            for j in (0..17).filter(|j| !TRACKED.contains(j)) {
                frame[j * 3..j * 3 + 3].fill(f32::NAN);
            }
        }
        let q = FeaturesView::owned(features(&points, 30.0, Default::default()).unwrap());
        let prepared = PreparedQuery::new(&q, &weights);
        for (v, k) in values.iter().zip(&keys) {
            let t = trajectory_distance_weighted(
                q.trajectory(),
                &tracked_trajectory(v.trajectory()),
                QUANTUM,
                &weights,
            );
            let own = prepared.trajectory_lower_bound(&k.encode());
            assert!(own <= t + 1e-9, "{own} > {t}");
            assert!(prepared.trajectory_lower_bound(&all.encode()) <= t + 1e-9);
            assert_eq!(prepared.trajectory_lower_bound(&leaf_key(v)), t);
            positive += (own > 0.0) as usize;
        }
    }
    // The heights alone still bound most single-value boxes above zero.
    assert!(positive > 12 * 12 / 2, "{positive}");
}

#[test]
fn the_split_is_the_one_the_decoded_keys_give() {
    // The split as it was written first, over decoded keys and their allocated unions.
    fn reference(keys: &[IndexKey]) -> (Vec<usize>, Vec<usize>) {
        let n = keys.len();
        let (mut seed_a, mut seed_b, mut worst) = (0, 1, f64::NEG_INFINITY);
        for a in 0..n {
            for b in a + 1..n {
                let waste = keys[a].union(&keys[b]).spread() - keys[a].spread() - keys[b].spread();
                let waste = if waste.is_nan() { f64::INFINITY } else { waste };
                if waste > worst {
                    (seed_a, seed_b, worst) = (a, b, waste);
                }
            }
        }
        let mut rest: Vec<(f64, usize)> = (0..n)
            .filter(|&i| i != seed_a && i != seed_b)
            .map(|i| {
                let d = keys[seed_a].growth(&keys[i]) - keys[seed_b].growth(&keys[i]);
                (if d.is_nan() { 0.0 } else { d }, i)
            })
            .collect();
        rest.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        let (mut left, mut right) = (vec![seed_a], vec![seed_b]);
        for (_, i) in rest {
            if left.len() < n / 2 {
                left.push(i)
            } else {
                right.push(i)
            }
        }
        (left, right)
    }
    let values: Vec<_> = (0..14).map(|s| view(s, 30 + 9 * s as usize)).collect();
    let mut keys: Vec<IndexKey> = values.iter().map(IndexKey::of).collect();
    keys.push(keys[2].union(&keys[9]));
    for n in [2, 3, 7, keys.len()] {
        assert_eq!(pick_split(&keys[..n]), reference(&keys[..n]), "{n} keys");
    }
    keys.push(IndexKey::everything());
    assert_eq!(pick_split(&keys), reference(&keys));
}

#[test]
fn growth_and_union_from_bytes_are_those_of_the_decoded_keys() {
    let values: Vec<_> = (0..6).map(|s| view(s, 40 + 7 * s as usize)).collect();
    let mut keys: Vec<Vec<u8>> = values.iter().map(leaf_key).collect();
    keys.push(
        IndexKey::of(&values[0])
            .union(&IndexKey::of(&values[3]))
            .encode(),
    );
    keys.push(vec![1, 2, 3]);
    for a in &keys {
        for b in &keys {
            let decoded = IndexKey::decode(a).growth(&IndexKey::decode(b));
            assert_eq!(growth_of(a, b), decoded);
        }
    }
    let slices: Vec<&[u8]> = keys[..7].iter().map(|k| k.as_slice()).collect();
    let folded = slices[1..]
        .iter()
        .fold(IndexKey::decode(slices[0]), |acc, k| {
            acc.union(&IndexKey::decode(k))
        });
    assert_eq!(union_of(slices.iter().copied()), folded.encode());
    assert!(IndexKey::decode(&union_of(keys.iter().map(|k| k.as_slice()))).covers_everything());
}

#[test]
fn keys_round_trip_and_damage_covers_everything() {
    let v = view(1, 50);
    let k = IndexKey::of(&v);
    assert_eq!(IndexKey::decode(&k.encode()), k);
    // A leaf key reads as its value's box where boxes are needed.
    assert_eq!(IndexKey::decode(&leaf_key(&v)), k);
    assert!(IndexKey::decode(&[1, 2, 3]).covers_everything());
    let prepared = PreparedQuery::new(&view(2, 70), &CoordinateWeights::UNIFORM);
    for mut bytes in [k.encode(), leaf_key(&v)] {
        bytes.pop();
        assert!(IndexKey::decode(&bytes).covers_everything());
        assert_eq!(prepared.trajectory_lower_bound(&bytes), 0.0);
    }
    // Keys of another layout version bound nothing (an index to rebuild, never a wrong answer).
    let mut old = leaf_key(&v);
    old[0] = 1;
    assert_eq!(prepared.trajectory_lower_bound(&old), 0.0);
}

#[test]
fn a_split_separates_distinct_groups() {
    let near: Vec<IndexKey> = (0..3).map(|s| IndexKey::of(&view(s, 60))).collect();
    let mut far = view(7, 60);
    // A second group: the same walk scaled up in the trajectory by hand.
    let shifted: Vec<i8> = far
        .trajectory()
        .iter()
        .map(|v| v.saturating_add(60))
        .collect();
    far = FeaturesView::owned(MotionFeatures {
        trajectory: shifted,
        ..MotionFeatures::compute(&walk_clip(60, 30.0, 7), 30.0, Default::default()).unwrap()
    });
    let mut keys = near.clone();
    keys.push(IndexKey::of(&far));
    keys.push(IndexKey::of(&far).union(&IndexKey::of(&far)));
    keys.push(IndexKey::of(&far));
    let (l, r) = pick_split(&keys);
    assert!(!l.is_empty() && !r.is_empty());
    let group_of = |i: usize| l.contains(&i);
    assert_eq!(group_of(0), group_of(1));
    assert_eq!(group_of(1), group_of(2));
    assert_ne!(group_of(0), group_of(3));
}

/// A coded leaf gives back its value's codes, every joint's in order, and answers `~@` as the
/// operator does on the row.
#[test]
fn a_leaf_keeps_its_values_codes_and_duration() {
    use super::keys::LeafCodes;
    use crate::method::coding::skeleton::CODED_JOINT_COUNT;
    for (seed, frames) in [(1, 21), (2, 47), (3, 240)] {
        let v = view(seed, frames);
        let key = leaf_key(&v);
        let leaf = LeafCodes::of(&key);
        for slot in 0..CODED_JOINT_COUNT {
            assert_eq!(leaf.codes(slot), v.codes(slot), "joint slot {slot}");
        }
        let lasts = frames as f64 / 30.0;
        for (shortest, longest, inside) in [
            (lasts, lasts, true),
            (lasts / 2.0, lasts * 2.0, true),
            (lasts * 1.01, lasts * 2.0, false),
            (0.0, lasts * 0.99, false),
        ] {
            assert_eq!(
                PreparedQuery::lasts_between(&key, shortest, longest),
                Some(inside),
                "{frames} frames within {shortest}..{longest} s"
            );
        }
    }
    // A box knows no durations.
    let (_, _, all) = walks_and_keys();
    assert_eq!(PreparedQuery::lasts_between(&all.encode(), 0.0, 1e9), None);
}

/// What a coded leaf tells of a joint's distance, whatever the row's speeds, always admits the
/// side of a threshold the exact distance falls on.
#[test]
fn a_leafs_joint_ranges_admit_the_exact_distance() {
    use crate::method::coding::skeleton::CODED_JOINT_COUNT;
    use crate::method::distance::joint::{joint_distance, JointRanges, QueryJoints};
    let values: Vec<_> = (0..8).map(|s| view(s, 24 + 11 * s as usize)).collect();
    let (mut settled, mut asked) = (0, 0);
    for q in &values {
        let joints = QueryJoints::new(q);
        for v in &values {
            let t = v.trajectory();
            for threshold in [0.05, 0.15, 0.25, 0.35, 0.5, 0.7] {
                let mut ranges =
                    JointRanges::new(t, |slot| v.codes(slot).try_into().unwrap(), &joints);
                for slot in 0..CODED_JOINT_COUNT {
                    let d = joint_distance(v, q, slot);
                    let (similar, dissimilar) = ranges.sides(slot, threshold);
                    assert!(similar || dissimilar);
                    assert!(
                        if d <= threshold { similar } else { dissimilar },
                        "joint {slot}: {d} against {threshold}, sides {similar} {dissimilar}"
                    );
                    asked += 1;
                    settled += (similar != dissimilar) as usize;
                }
            }
        }
    }
    // The speed term alone is unknown, so most questions are settled.
    assert!(settled * 10 > asked * 8, "{settled} of {asked} settled");
}

/// A value of `view(seed, 60)`'s but for its trajectory.
fn with_trajectory(seed: u64, trajectory: Vec<i8>) -> FeaturesView<'static> {
    FeaturesView::owned(MotionFeatures {
        trajectory,
        ..MotionFeatures::compute(&walk_clip(60, 30.0, seed), 30.0, Default::default()).unwrap()
    })
}

/// A packed leaf gives back its value's trajectory to the byte, also where a coordinate spans
/// the whole range of an i8; a trajectory that packing would not shrink is kept whole; a packed
/// leaf whose widths or values are damaged bounds nothing (it covers everything).
#[test]
fn a_packed_leaf_gives_back_its_trajectory_exactly() {
    use super::keys::{
        leaf_trajectory, unpack_any, unpack_sixteen_with, Header, Lanes, LeafBuffer, LEAF_BUFFER,
    };
    use crate::method::value::recording::VectorUnit;
    let decoded = |key: &[u8]| -> Option<Vec<i8>> {
        let h = Header::read(key)?;
        let mut buffer: LeafBuffer = [0; LEAF_BUFFER];
        leaf_trajectory(key, &h, &mut buffer, Lanes::ALL).map(|t| t.to_vec())
    };
    let walk = view(3, 60);
    let mut extremes = walk.trajectory().to_vec();
    extremes[5] = -128;
    extremes[9 * SAMPLE_WIDTH + 5] = 127;
    let mut rng = crate::rng::Rng::new(5);
    let noise: Vec<i8> = (0..16 * SAMPLE_WIDTH)
        .map(|_| (rng.unit() * 254.0 - 127.0) as i8)
        .collect();
    let whole = 8 + 16 * SAMPLE_WIDTH + 160 + 8;
    for v in (0..8).map(|s| view(s, 30 + 17 * s as usize)).chain([
        with_trajectory(3, extremes),
        with_trajectory(4, noise.clone()),
    ]) {
        let key = leaf_key(&v);
        assert_eq!(decoded(&key).as_deref(), Some(v.trajectory()));
        if key.len() < whole {
            // Every vector unit the processor has, and the code for any sample count, unpack it
            // alike.
            let (least, rest) = key[8..].split_at(SAMPLE_WIDTH);
            let (widths, offsets) = rest.split_at(SAMPLE_WIDTH.div_ceil(2));
            let least: &[u8; SAMPLE_WIDTH] = least.try_into().unwrap();
            let mut buffer: LeafBuffer = [0; LEAF_BUFFER];
            assert!(unpack_any(least, widths, offsets, 16, &mut buffer));
            assert_eq!(&buffer[..16 * SAMPLE_WIDTH], v.trajectory());
            for &unit in VectorUnit::ALL.iter().filter(|u| u.available()) {
                let mut buffer: LeafBuffer = [0; LEAF_BUFFER];
                // SAFETY: the processor has the unit, checked by the filter.
                assert!(unsafe {
                    unpack_sixteen_with(unit, least, widths, offsets, Lanes::ALL, &mut buffer)
                });
                assert_eq!(&buffer[..16 * SAMPLE_WIDTH], v.trajectory(), "{unit:?}");
                // Some lanes alone: those coordinates of every sample, whatever the buffer held.
                for (start, width) in [(0, 16), (13, 16), (35, 16), (19, 32), (32, 32), (3, 48)] {
                    let lanes = Lanes { start, width };
                    let mut buffer: LeafBuffer = [99; LEAF_BUFFER];
                    // SAFETY: as above.
                    assert!(unsafe {
                        unpack_sixteen_with(unit, least, widths, offsets, lanes, &mut buffer)
                    });
                    for sample in 0..16 {
                        let cells = sample * SAMPLE_WIDTH + start
                            ..sample * SAMPLE_WIDTH + (start + width).min(SAMPLE_WIDTH);
                        assert_eq!(
                            buffer[cells.clone()],
                            v.trajectory()[cells],
                            "{unit:?} {lanes:?}"
                        );
                    }
                }
            }
        }
        assert_eq!(
            IndexKey::decode(&key),
            IndexKey::decode(&{
                let mut plain = header(16, super::keys::LEAF);
                plain.extend(v.trajectory().iter().map(|&x| x as u8));
                plain
            })
        );
        assert_eq!(key.len() < whole, v.trajectory() != noise.as_slice());
    }
    // Damage: a width over 8 bits, a padding nibble set, a least value whose offsets reach past
    // 127.
    let key = leaf_key(&walk);
    let widths = 8 + SAMPLE_WIDTH;
    let mut too_wide = key.clone();
    too_wide[widths] |= 9;
    let mut padding = key.clone();
    padding[widths + SAMPLE_WIDTH / 2] |= 0x10;
    let mut past = key.clone();
    let c = (0..SAMPLE_WIDTH)
        .find(|&c| (key[widths + c / 2] >> (4 * (c % 2))) & 15 > 0)
        .unwrap();
    past[8 + c] = 127;
    let prepared = PreparedQuery::new(&walk, &CoordinateWeights::UNIFORM);
    for damaged in [too_wide, padding, past] {
        assert_eq!(decoded(&damaged), None);
        assert!(IndexKey::decode(&damaged).covers_everything());
        assert_eq!(prepared.trajectory_lower_bound(&damaged), 0.0);
    }
}

/// A part query reads a packed leaf in its joints' lanes alone (and its tree's), and bounds it
/// exactly as it would reading every lane: the leaf's trajectory distance to the bit, and the
/// same verdict where it follows the tree, also down a joint outside the part; one prepared
/// query bounding the leaves one after another, as a scan does.
#[test]
fn a_part_query_bounds_a_packed_leaf_as_from_every_lane() {
    use super::keys::Lanes;
    use crate::method::parts::{Part, NAMED};
    use crate::method::tree::{Model, Node};
    let node = |joint: Option<usize>, threshold: f64, children: (u32, u32), accepted: bool| Node {
        joint,
        threshold,
        similar: children.0,
        dissimilar: children.1,
        pairs: 10,
        same_pairs: 5,
        accepted,
        gain: 0.0,
    };
    let views: Vec<FeaturesView> = (0..8).map(|s| view(s, 30 + 11 * s as usize)).collect();
    let leaves: Vec<Vec<u8>> = views.iter().map(leaf_key).collect();
    let (mut checked, mut narrower) = (0, 0);
    for (name, _) in NAMED {
        let part = Part::named(name).unwrap();
        let weights = CoordinateWeights::within(&part.coordinates());
        // Trees down the part's first joint and down joints that may lie outside it.
        let trees: Vec<Model> = [0usize, 5, 12]
            .iter()
            .map(|&slot| Model {
                coordinates: weights,
                ..Model::new(vec![
                    node(Some(slot), 0.3, (1, 2), false),
                    node(None, 0.0, (0, 0), true),
                    node(None, 0.0, (0, 0), false),
                ])
            })
            .collect();
        for a in &views {
            let q = a;
            let prepared = PreparedQuery::new(q, &weights);
            assert_eq!(
                prepared.lanes(),
                Lanes::covering(&part.coordinates()),
                "{name}"
            );
            narrower += usize::from(prepared.lanes() != Lanes::ALL);
            for (b, leaf) in views.iter().zip(&leaves) {
                let t =
                    trajectory_distance_weighted(q.trajectory(), b.trajectory(), QUANTUM, &weights);
                assert_eq!(prepared.trajectory_lower_bound(leaf), t, "{name}");
                for model in &trees {
                    let windowed = prepared.clone().with_tree(q, model);
                    let every = prepared.clone().with_tree(q, model).with_lanes(Lanes::ALL);
                    assert_eq!(
                        windowed.score_lower_bound(leaf),
                        every.score_lower_bound(leaf),
                        "{name}"
                    );
                    checked += 1;
                }
            }
        }
    }
    // Every part but the lower body (whose root row lies past its legs') reads fewer lanes.
    assert_eq!((checked, narrower), (9 * 8 * 8 * 3, 8 * 8));
}

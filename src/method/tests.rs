//! The rules on hand-built poses, and the invariances every rule must keep.

use crate::method::coding::relations::{BIT_FAR, BIT_FRONT, BIT_HIGH, BIT_LEFT};
use crate::method::coding::skeleton::*;
use crate::method::test_poses::*;
use crate::method::value::features::MotionFeatures;
use crate::method::value::params::FeatureParams;

fn features(values: &[f32]) -> MotionFeatures {
    MotionFeatures::compute(values, 30.0, FeatureParams::default()).expect("valid clip")
}

fn code(f: &MotionFeatures, joint: usize, frame: usize) -> u8 {
    f.joint_codes(coded_slot(joint))[frame]
}

/// A leaf of a hand-made tree: 10 training pairs, `same_pairs` of them of one class.
fn test_leaf(accepted: bool, same_pairs: u32) -> crate::method::tree::Node {
    crate::method::tree::Node {
        joint: None,
        threshold: 0.0,
        similar: 0,
        dissimilar: 0,
        pairs: 10,
        same_pairs,
        accepted,
        gain: 0.0,
    }
}

#[test]
fn right_wrist_lifted_above_the_shoulder_sets_high_of_rwrist() {
    let rest = features(&still_clip(standing_frame(), 4));
    assert_eq!(code(&rest, RWRIST, 0) & BIT_HIGH, 0);
    let mut lifted = standing_frame();
    lifted[RELBOW] = [-0.22, 1.70, 0.0];
    lifted[RWRIST] = [-0.23, 1.95, 0.02];
    let f = features(&still_clip(lifted, 4));
    assert_ne!(code(&f, RWRIST, 0) & BIT_HIGH, 0);
    // The other wrist stays down.
    assert_eq!(code(&f, LWRIST, 0) & BIT_HIGH, 0);
}

#[test]
fn a_step_forward_sets_front_of_that_ankle() {
    let rest = features(&still_clip(standing_frame(), 4));
    assert_eq!(
        code(&rest, LANKLE, 0) & BIT_FRONT,
        0,
        "ankles start under the hips"
    );
    let mut step = standing_frame();
    step[LKNEE] = [0.1, 0.52, 0.18];
    step[LANKLE] = [0.1, 0.10, 0.35];
    step[LTOE] = [0.1, 0.04, 0.47];
    step[RANKLE] = [-0.1, 0.08, -0.05];
    let f = features(&still_clip(step, 4));
    assert_ne!(code(&f, LANKLE, 0) & BIT_FRONT, 0);
    assert_eq!(code(&f, RANKLE, 0) & BIT_FRONT, 0);
}

#[test]
fn arms_stretched_out_set_far_of_the_wrists() {
    // Fa of a wrist measures how far it reaches from its own shoulder: hands folded at the
    // chest are near, arms stretched out sideways are far.
    let mut folded = standing_frame();
    folded[LELBOW] = [0.22, 1.16, 0.08];
    folded[LWRIST] = [0.06, 1.30, 0.22];
    folded[RELBOW] = [-0.22, 1.16, 0.08];
    folded[RWRIST] = [-0.06, 1.30, 0.22];
    let rest = features(&still_clip(folded, 4));
    assert_eq!(code(&rest, LWRIST, 0) & BIT_FAR, 0);
    assert_eq!(code(&rest, RWRIST, 0) & BIT_FAR, 0);
    let mut t_pose = standing_frame();
    t_pose[LELBOW] = [0.46, 1.42, 0.0];
    t_pose[LWRIST] = [0.72, 1.42, 0.0];
    t_pose[RELBOW] = [-0.46, 1.42, 0.0];
    t_pose[RWRIST] = [-0.72, 1.42, 0.0];
    let f = features(&still_clip(t_pose, 4));
    assert_ne!(code(&f, LWRIST, 0) & BIT_FAR, 0);
    assert_ne!(code(&f, RWRIST, 0) & BIT_FAR, 0);
}

#[test]
fn left_of_the_root_follows_the_body_not_the_world() {
    // Jittered, so that no joint sits exactly on a plane through the root.
    let pose = jittered(standing_frame(), 11);
    let f = features(&still_clip(pose, 3));
    assert_ne!(code(&f, LWRIST, 0) & BIT_LEFT, 0);
    assert_eq!(code(&f, RWRIST, 0) & BIT_LEFT, 0);
    // Facing -Z instead: the left hand is now at -X and still left.
    let turned_around = features(&turned(&still_clip(pose, 3), std::f32::consts::PI));
    assert_eq!(f.codes, turned_around.codes);
}

#[test]
fn a_still_pose_is_never_fast_and_a_walk_is() {
    let still = features(&still_clip(standing_frame(), 10));
    assert!(still.codes.iter().all(|c| c & 1 == 0));
    let walk = features(&walk_clip(90, 30.0, 7));
    let fast_ankle_frames = walk
        .joint_codes(coded_slot(LANKLE))
        .iter()
        .filter(|c| *c & 1 == 1)
        .count();
    assert!(fast_ankle_frames > 20, "{fast_ankle_frames}");
}

fn assert_same_codes(a: &MotionFeatures, b: &MotionFeatures) {
    for slot in 0..CODED_JOINT_COUNT {
        assert_eq!(
            a.joint_codes(slot),
            b.joint_codes(slot),
            "joint {}",
            JOINT_NAMES[slot + 1]
        );
    }
    assert_eq!(a.speed, b.speed);
    assert_eq!(a.noise, b.noise);
}

#[test]
fn translating_a_clip_leaves_every_code_unchanged() {
    let clip = walk_clip(120, 30.0, 1);
    assert_same_codes(
        &features(&clip),
        &features(&translated(&clip, [3.5, 0.25, -12.0])),
    );
}

#[test]
fn turning_a_clip_about_the_vertical_leaves_every_code_unchanged() {
    let clip = walk_clip(120, 30.0, 2);
    for degrees in [37.0f32, 90.0, 181.0, -75.0] {
        let turned_clip = turned(&clip, degrees.to_radians());
        assert_same_codes(&features(&clip), &features(&turned_clip));
    }
}

#[test]
fn scaling_a_clip_uniformly_leaves_every_code_unchanged() {
    let clip = walk_clip(120, 30.0, 3);
    for k in [0.5f32, 1.7, 100.0] {
        let f = features(&scaled(&clip, k));
        assert_same_codes(&features(&clip), &f);
        assert!((f.body_scale / features(&clip).body_scale - k).abs() < 1e-3 * k);
    }
}

#[test]
fn mirroring_a_clip_swaps_left_and_right_codes() {
    let clip = walk_clip(120, 30.0, 4);
    let a = features(&clip);
    let b = features(&mirrored(&clip));
    for (joint, name) in JOINT_NAMES.iter().enumerate().skip(1) {
        let m = mirror_joint(joint);
        // The mirror image of a joint that was left of the root is right of it: L flips.
        let expected: Vec<u8> = a
            .joint_codes(coded_slot(joint))
            .iter()
            .map(|c| c ^ BIT_LEFT)
            .collect();
        assert_eq!(
            b.joint_codes(coded_slot(m)),
            &expected[..],
            "{} -> {}",
            name,
            JOINT_NAMES[m]
        );
        assert_eq!(b.speed[coded_slot(m)], a.speed[coded_slot(joint)]);
    }
}

#[test]
fn binary_format_round_trips_and_rejects_damage() {
    use crate::error::ErrorKind::InvalidBinary;
    let f = features(&walk_clip(45, 30.0, 5));
    let bytes = f.encode();
    assert_eq!(
        MotionFeatures::decode_checked(&bytes, InvalidBinary).unwrap(),
        f
    );
    // Unknown version.
    let mut v = bytes.clone();
    v[0] = 9;
    assert!(MotionFeatures::decode_checked(&v, InvalidBinary).is_err());
    // Truncated.
    assert!(MotionFeatures::decode_checked(&bytes[..bytes.len() - 1], InvalidBinary).is_err());
    // A code out of range.
    let mut c = bytes.clone();
    *c.last_mut().unwrap() = 40;
    assert!(MotionFeatures::decode_checked(&c, InvalidBinary).is_err());
    // A speed that does not follow from the codes.
    let mut s = bytes.clone();
    s[crate::method::value::format::HEADER_BYTES] ^= 1;
    assert!(MotionFeatures::decode_checked(&s, InvalidBinary).is_err());
    // A part naming joints beyond the skeleton's.
    let mut r = bytes.clone();
    r[42] = 0x80;
    assert!(MotionFeatures::decode_checked(&r, InvalidBinary).is_err());
    // A part of the skeleton's joints reads back as that part, the rest unchanged.
    let arms = crate::method::parts::Part::named("arms").unwrap();
    let restricted = crate::method::value::format::with_part(&bytes, Some(arms)).unwrap();
    let back = MotionFeatures::decode_checked(&restricted, InvalidBinary).unwrap();
    assert_eq!(back.part, Some(arms));
    assert_eq!(back.encode(), restricted);
    assert_eq!(
        crate::method::value::format::with_part(&restricted, None).unwrap(),
        bytes
    );
}

#[test]
fn values_of_another_version_are_refused_with_a_hint() {
    use crate::error::ErrorKind::InvalidBinary;
    let mut bytes = features(&walk_clip(45, 30.0, 5)).encode();
    for version in [1u16, 3] {
        bytes[..2].copy_from_slice(&version.to_le_bytes());
        let e = MotionFeatures::decode_checked(&bytes, InvalidBinary).unwrap_err();
        assert!(e.message.contains("not known"), "{}", e.message);
        assert!(e.hint.is_some());
    }
}

#[test]
fn text_format_round_trips_exactly() {
    use crate::method::value::text::{from_text, to_text};
    let f = features(&walk_clip(60, 30.0, 6));
    let text = to_text(&f);
    let back = from_text(&text).unwrap();
    assert_eq!(back.encode(), f.encode());
    assert_eq!(to_text(&back), text);
    // A part query's text lists its part's joints and reads back to it.
    let legs = MotionFeatures {
        part: Some(crate::method::parts::Part::named("legs").unwrap()),
        ..f
    };
    let text = to_text(&legs);
    let joints = r#""part":["lhip","rhip","lknee","rknee","lankle","rankle","ltoe","rtoe"]"#;
    assert!(text.contains(joints), "{text}");
    assert_eq!(from_text(&text).unwrap().encode(), legs.encode());
    for broken in [
        r#""part":["lhip","tail"]"#,
        r#""part":"legs""#,
        r#""part":[]"#,
    ] {
        let bad = text.replace(joints, broken);
        let e = from_text(&bad).unwrap_err();
        assert_eq!(e.kind, crate::error::ErrorKind::InvalidText, "{bad}");
    }
}

#[test]
fn text_input_rejects_malformed_values() {
    use crate::method::value::text::{from_text, to_text};
    let f = features(&walk_clip(30, 30.0, 8));
    let text = to_text(&f);
    for broken in [
        String::new(),
        "{".to_string(),
        "[]".to_string(),
        text.replace("\"format\":2", "\"format\":3"),
        text.replace("\"lhip\"", "\"tail\""),
        text.replacen("x1 ", "x2 ", 1),
        text.replacen("\"frames\":30", "\"frames\":30,\"extra\":1", 1),
        text.replacen("\"fps\":30", "\"fps\":-30", 1),
    ] {
        let err = from_text(&broken).expect_err(&broken);
        assert_eq!(err.kind, crate::error::ErrorKind::InvalidText, "{broken}");
    }
}

#[test]
fn bad_clips_get_clear_errors() {
    use crate::error::ErrorKind::*;
    let clip = walk_clip(10, 30.0, 9);
    let p = FeatureParams::default();
    let kind = |r: crate::error::Result<MotionFeatures>| r.unwrap_err().kind;
    assert_eq!(
        kind(MotionFeatures::compute(&clip[..51], 30.0, p)),
        InvalidParameter
    );
    assert_eq!(
        kind(MotionFeatures::compute(&clip[..50], 30.0, p)),
        InvalidParameter
    );
    assert_eq!(
        kind(MotionFeatures::compute(&clip, 0.0, p)),
        InvalidParameter
    );
    assert_eq!(kind(MotionFeatures::compute(&clip, f32::NAN, p)), NotFinite);
    let mut nan = clip.clone();
    nan[100] = f32::INFINITY;
    let err = MotionFeatures::compute(&nan, 30.0, p).unwrap_err();
    assert_eq!(err.kind, NotFinite);
    assert!(err.message.contains("frame 2"), "{}", err.message);
    let bad_params = FeatureParams {
        noise_epsilon: 1.5,
        ..p
    };
    assert_eq!(
        kind(MotionFeatures::compute(&clip, 30.0, bad_params)),
        InvalidParameter
    );
    let flat = vec![0.0f32; 51 * 3];
    assert_eq!(
        kind(MotionFeatures::compute(&flat, 30.0, p)),
        InvalidParameter
    );
}

#[test]
fn shapes_are_checked() {
    use crate::limits::frames_of_shape;
    use crate::limits::Recorded::Clip;
    assert_eq!(frames_of_shape(&[10, 17, 3], Clip).unwrap(), 10);
    assert_eq!(frames_of_shape(&[10, 51], Clip).unwrap(), 10);
    assert!(frames_of_shape(&[10, 16, 3], Clip).is_err());
    assert!(frames_of_shape(&[510], Clip).is_err());
    assert!(frames_of_shape(&[], Clip).is_err());
    assert!(frames_of_shape(&[1, 51], Clip).is_err());
    assert_eq!(
        frames_of_shape(&[100_001, 51], Clip).unwrap_err().kind,
        crate::error::ErrorKind::TooLarge
    );
}

/// The clip the end-to-end tests also compute in SQL: `tests/fixtures/walk_clip.json` holds its
/// joints and the features computed here. Set `PGM_UPDATE_FIXTURES=1` to rewrite it.
#[test]
fn golden_fixture_matches_the_features_computed_here() {
    use crate::method::value::text::to_text;
    let fps = 30.0f32;
    let clip = walk_clip(48, fps, 42);
    let f = features(&clip);
    let frames: Vec<String> = clip
        .chunks(VALUES_PER_FRAME)
        .map(|frame| {
            let values: Vec<String> = frame.iter().map(|v| format!("{v}")).collect();
            format!("[{}]", values.join(","))
        })
        .collect();
    let codes: Vec<String> = (0..CODED_JOINT_COUNT)
        .map(|slot| {
            let c: Vec<String> = f.joint_codes(slot).iter().map(|c| c.to_string()).collect();
            format!("\"{}\":[{}]", JOINT_NAMES[slot + 1], c.join(","))
        })
        .collect();
    let text = format!(
        "{{\"fps\":{fps},\n\"joints\":[\n{}\n],\n\"codes\":{{{}}},\n\"features_text\":{}}}\n",
        frames.join(",\n"),
        codes.join(","),
        serde_json::Value::String(to_text(&f))
    );
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/walk_clip.json");
    if std::env::var_os("PGM_UPDATE_FIXTURES").is_some() {
        std::fs::write(path, &text).unwrap();
    }
    let stored = std::fs::read_to_string(path)
        .expect("tests/fixtures/walk_clip.json is missing: run PGM_UPDATE_FIXTURES=1 cargo test");
    assert_eq!(
        stored, text,
        "the fixture is stale: run PGM_UPDATE_FIXTURES=1 cargo test"
    );
}

#[test]
fn the_joint_lower_bound_never_exceeds_the_joint_distance() {
    use crate::method::distance::joint::{joint_distance, joint_lower_bound};
    use crate::method::value::view::FeaturesView;
    let views: Vec<FeaturesView> = (0..6)
        .map(|s| FeaturesView::owned(features(&walk_clip(40 + 7 * s, 30.0, s as u64))))
        .collect();
    for a in &views {
        for b in &views {
            for slot in 0..CODED_JOINT_COUNT {
                assert!(joint_lower_bound(a, b, slot) <= joint_distance(a, b, slot) + 1e-12);
            }
        }
    }
}

/// Whatever text or binary input accepts can be compared, indexed and read back: generated values
/// and every mutation of them that input accepts keep `a <~> b = b <~> a`, stay above the index's
/// bound, and round-trip through both forms byte for byte.
#[test]
fn every_value_input_accepts_compares_symmetrically_and_round_trips() {
    use crate::error::ErrorKind::InvalidBinary;
    use crate::method::distance::cascade::score;
    use crate::method::index::{leaf_key, IndexKey, PreparedQuery};
    use crate::method::tree::{Model, Node};
    use crate::method::value::text::{from_text, to_text};
    use crate::method::value::view::FeaturesView;

    let leaf = |accepted| test_leaf(accepted, 5);
    // A root on the left knee that accepts similar pairs and rejects the rest.
    let model = Model::new(vec![
        Node {
            joint: Some(coded_slot(LKNEE)),
            threshold: 0.3,
            similar: 1,
            dissimilar: 2,
            ..leaf(false)
        },
        leaf(true),
        leaf(false),
    ]);
    assert!(model.check().is_ok());

    let mut rng = Jitter::new(11);
    let mut accepted: Vec<Vec<u8>> = Vec::new();
    let (mut tried, mut refused) = (0, 0);
    for seed in 0..6 {
        let bytes = features(&walk_clip(30 + 7 * seed as usize, 30.0, seed)).encode();
        accepted.push(bytes.clone());
        for _ in 0..400 {
            let mut m = bytes.clone();
            // One to three bytes changed anywhere, half the time in the header.
            for _ in 0..1 + (rng.draw().abs() * 3.0) as usize % 3 {
                let span = if rng.draw() > 0.0 { 48 } else { m.len() };
                let at = (rng.draw().abs() * 1e4) as usize % span;
                m[at] = m[at].wrapping_add(1 + (rng.draw().abs() * 254.0) as u8);
            }
            tried += 1;
            match MotionFeatures::decode_checked(&m, InvalidBinary) {
                Ok(v) => {
                    assert_eq!(v.encode(), m, "receive keeps the bytes it accepts");
                    accepted.push(m);
                }
                Err(e) => {
                    refused += 1;
                    assert_eq!(e.kind, InvalidBinary);
                }
            }
        }
    }
    assert!(refused > 0 && accepted.len() > 6, "{tried} {refused}");
    for bytes in &accepted {
        let value = MotionFeatures::decode_checked(bytes, InvalidBinary).unwrap();
        let text = to_text(&value);
        assert_eq!(from_text(&text).unwrap().encode(), *bytes, "{text}");
    }
    let views: Vec<FeaturesView> = accepted
        .iter()
        .map(|b| FeaturesView::parse(b).unwrap())
        .collect();
    for (i, a) in views.iter().enumerate().step_by(7) {
        let (key, leaf) = (IndexKey::of(a).encode(), leaf_key(a));
        for b in views.iter().step_by(5) {
            let ab = score(&model, a, b).unwrap();
            let ba = score(&model, b, a).unwrap();
            assert_eq!(ab.to_bits(), ba.to_bits(), "value {i}: {ab} against {ba}");
            let prepared = PreparedQuery::new(b, &model.coordinates);
            assert!(prepared.score_lower_bound(&key) <= ab, "value {i}");
            assert!(prepared.score_lower_bound(&leaf) <= ab, "value {i}");
        }
    }
}

#[test]
fn trajectories_of_another_length_or_quantum_are_refused() {
    use crate::method::value::text::{from_text, to_text};
    let f = features(&walk_clip(40, 30.0, 3));
    let text = to_text(&f);
    for samples in [0usize, 15, 17, 65, 65536] {
        let hex = "00".repeat(samples * crate::method::value::trajectory::SAMPLE_WIDTH);
        let start = text.find("\"trajectory\"").unwrap();
        let broken = format!(
            "{}\"trajectory\":{{\"samples\":{samples},\"quantum\":0.025,\"hex\":\"{hex}\"}}}}",
            &text[..start]
        );
        assert!(from_text(&broken).is_err(), "{samples} samples accepted");
    }
    let quantum = text.replace("\"quantum\":0.025", "\"quantum\":0.05");
    assert_ne!(quantum, text);
    assert!(from_text(&quantum).is_err());
    let mut bytes = f.encode();
    bytes[36..40].copy_from_slice(&0.05f32.to_le_bytes());
    assert!(
        MotionFeatures::decode_checked(&bytes, crate::error::ErrorKind::InvalidBinary).is_err()
    );
}

/// Inputs the fuzzers found (`fuzz/run.sh`), replayed: each must be refused, or accepted exactly
/// as given and read back through the text form.
#[test]
fn inputs_the_fuzzers_found_are_refused_or_round_trip() {
    use crate::error::ErrorKind::InvalidBinary;
    use crate::method::value::text::{from_text, to_text};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz");
    let files = |target: &str| -> Vec<Vec<u8>> {
        let mut out: Vec<Vec<u8>> = std::fs::read_dir(root.join(target))
            .map(|dir| {
                dir.map(|e| std::fs::read(e.unwrap().path()).unwrap())
                    .collect()
            })
            .unwrap_or_default();
        out.sort();
        out
    };
    let binary = files("binary_receive");
    assert!(
        !binary.is_empty(),
        "the regression inputs are in tests/fixtures/fuzz"
    );
    for bytes in binary {
        if let Ok(value) = MotionFeatures::decode_checked(&bytes, InvalidBinary) {
            assert_eq!(value.encode(), bytes);
            assert_eq!(from_text(&to_text(&value)).unwrap().encode(), bytes);
        }
    }
    for text in files("text_input") {
        if let Ok(value) = from_text(&String::from_utf8_lossy(&text)) {
            let bytes = value.encode();
            assert!(MotionFeatures::decode_checked(&bytes, InvalidBinary).is_ok());
        }
    }
    for text in files("bvh") {
        if let Ok(clip) = crate::import::bvh::import(&String::from_utf8_lossy(&text), None) {
            assert_eq!(clip.positions.len(), clip.frames() * VALUES_PER_FRAME);
        }
    }
    for text in files("asf_amc") {
        let text = String::from_utf8_lossy(&text);
        if let Some((asf, amc)) = text.split_once('\0') {
            if let Ok(clip) = crate::import::amc::import(asf, amc, 120.0, None) {
                assert_eq!(clip.positions.len(), clip.frames() * VALUES_PER_FRAME);
            }
        }
    }
    for bytes in files("fbx") {
        if let Ok(clip) = crate::import::fbx::import(&bytes, None, None) {
            assert_eq!(clip.positions.len(), clip.frames() * VALUES_PER_FRAME);
        }
    }
    for bytes in files("gltf") {
        if let Ok(clip) = crate::import::gltf::import(&bytes, None, None, None) {
            assert_eq!(clip.positions.len(), clip.frames() * VALUES_PER_FRAME);
        }
    }
}

/// The index bounds the cascade's score through `cascade::score_lower_bound`: under trees that
/// accept, reject or split, every score is at least the bound of its trajectory distance and of
/// every key's trajectory bound, and a tree that accepts everything meets the bound exactly (so a
/// change to the score's shape that the bound does not follow fails here, either way).
#[test]
fn the_index_bound_follows_the_score_the_cascade_gives() {
    use crate::method::distance::cascade::{accepts, score, score_lower_bound, walk, PATH_WEIGHT};
    use crate::method::distance::trajectory::{
        trajectory_distance, trajectory_distance_weighted, CoordinateWeights,
    };
    use crate::method::index::{leaf_key, IndexKey, PreparedQuery};
    use crate::method::parts::Part;
    use crate::method::tree::ranking::apportion;
    use crate::method::tree::{Model, Node};
    use crate::method::value::trajectory::QUANTUM;
    use crate::method::value::trajectory::SAMPLE_WIDTH;
    use crate::method::value::view::FeaturesView;

    let leaf = test_leaf;
    let split = |joint: usize, threshold| Node {
        joint: Some(joint),
        threshold,
        similar: 1,
        dissimilar: 2,
        ..leaf(false, 5)
    };
    let accept_all = Model::new(vec![leaf(true, 10)]);
    let skewed = CoordinateWeights::new(&apportion(
        &(0..SAMPLE_WIDTH)
            .map(|k| (k % 7) as f64)
            .collect::<Vec<_>>(),
    ))
    .unwrap();
    let models = [
        accept_all.clone(),
        Model::new(vec![leaf(false, 0)]),
        Model::new(vec![split(3, 0.2), leaf(true, 9), leaf(false, 1)]),
        Model::new(vec![split(12, 0.05), leaf(true, 10), leaf(false, 10)]),
        Model {
            coordinates: skewed,
            ..accept_all.clone()
        },
        Model {
            coordinates: skewed,
            ..Model::new(vec![split(3, 0.2), leaf(true, 9), leaf(false, 1)])
        },
        // Parts: weights zero outside the part's joints, summing to less than the whole body's
        // where the part is small.
        Model::untrained_part(Part::named("arms").unwrap()),
        Model::untrained_part(Part::named("head_hands").unwrap()),
        Model::untrained_part(Part::named("lower_body").unwrap()),
        Model {
            part: Some(Part::named("legs").unwrap()),
            coordinates: CoordinateWeights::within(&Part::named("legs").unwrap().coordinates()),
            ..Model::new(vec![split(5, 0.2), leaf(true, 9), leaf(false, 1)])
        }
        .with_part(Some(Part::named("legs").unwrap()))
        .unwrap(),
    ];
    let values: Vec<MotionFeatures> = (0..10)
        .map(|s| features(&walk_clip(30 + 6 * s as usize, 30.0, s)))
        .collect();
    let views: Vec<FeaturesView> = values.iter().cloned().map(FeaturesView::owned).collect();
    let keys: Vec<Vec<u8>> = views.iter().map(|v| IndexKey::of(v).encode()).collect();
    let leaves: Vec<Vec<u8>> = views.iter().map(leaf_key).collect();
    let (mut rejected_at_leaf, mut rejected_unseen) = (0, 0);
    for (i, a) in views.iter().enumerate() {
        for (j, b) in views.iter().enumerate() {
            // Never above the score, not by a rounding: the executor refuses an index whose
            // bound exceeds the value it rechecks. The bound weighs as the model does.
            for model in &models {
                let s = score(model, a, b).unwrap();
                let t = trajectory_distance_weighted(
                    a.trajectory(),
                    b.trajectory(),
                    QUANTUM,
                    &model.coordinates,
                );
                let prepared = PreparedQuery::new(a, &model.coordinates);
                assert!(score_lower_bound(t) <= s, "{i} {j}");
                assert!(prepared.score_lower_bound(&keys[j]) <= s, "{i} {j}");
                assert!(prepared.score_lower_bound(&leaves[j]) <= s, "{i} {j}");
                // Following the tree at a coded leaf: never above either, and raised by a
                // rejection's penalty wherever the tree must reject the pair.
                let plain = prepared.score_lower_bound(&leaves[j]);
                let with_tree = prepared.with_tree(a, model);
                let bound = with_tree.score_lower_bound(&leaves[j]);
                assert!(bound <= s, "{i} {j}: {bound} above {s}");
                assert!(with_tree.score_lower_bound(&keys[j]) <= s, "{i} {j}");
                // The tree's decision alone is the walk's.
                let accepted = walk(model, a, b).unwrap().accepted;
                assert_eq!(accepts(model, a, b), accepted, "{i} {j}");
                if bound > plain {
                    rejected_at_leaf += 1;
                } else if !accepted && s > score_lower_bound(t) {
                    // Rejected, with a penalty the bound did not see.
                    rejected_unseen += 1;
                }
            }
            // And without a path term, a leaf's bound is an accepted pair's score itself, the
            // weights uniform or not.
            if PATH_WEIGHT == 0.0 {
                for model in [&accept_all, &models[4]] {
                    let s = score(model, a, b).unwrap();
                    let prepared = PreparedQuery::new(a, &model.coordinates);
                    assert_eq!(prepared.score_lower_bound(&leaves[j]), s, "{i} {j}");
                }
                // An accept-all model with uniform weights scores the unweighted distance.
                let t = trajectory_distance(a.trajectory(), b.trajectory(), QUANTUM);
                assert_eq!(
                    score(&accept_all, a, b).unwrap(),
                    score_lower_bound(t),
                    "{i} {j}"
                );
            }
        }
    }
    // Most pairs the trees reject with a penalty are known rejected at the leaf (the rest lie too
    // close to a threshold for the unknown speeds to tell).
    assert!(
        rejected_at_leaf > 4 * rejected_unseen,
        "{rejected_at_leaf} rejected at the leaf, {rejected_unseen} not"
    );
}

/// A pair the tree rejects scores as an accepted pair of its trajectory distance would, raised by
/// the rejection's penalty for how sure its leaf is: so a rejected clip whose trajectory is near
/// ranks above accepted ones whose trajectories are far, and the surer the leaf, the lower it
/// ranks.
#[test]
fn a_rejected_pair_ranks_by_its_trajectory_behind_a_penalty() {
    use crate::method::distance::cascade::{accepts, score, walk, REJECTED_PENALTY};
    use crate::method::tree::Model;
    use crate::method::value::view::FeaturesView;

    let leaf = test_leaf;
    let accept_all = Model::new(vec![leaf(true, 10)]);
    let unsure = Model::new(vec![leaf(false, 1)]);
    let sure = Model::new(vec![leaf(false, 0)]);
    let views: Vec<FeaturesView> = (0..6)
        .map(|s| FeaturesView::owned(features(&walk_clip(30 + 9 * s as usize, 30.0, s))))
        .collect();
    let q = &views[0];
    let mut accepted: Vec<f64> = Vec::new();
    for b in &views[1..] {
        let plain = score(&accept_all, q, b).unwrap();
        let w = walk(&unsure, q, b).unwrap();
        assert!(!w.accepted && !accepts(&unsure, q, b) && accepts(&accept_all, q, b));
        assert_eq!(w.score, plain + REJECTED_PENALTY * 0.9);
        assert_eq!(score(&sure, q, b).unwrap(), plain + REJECTED_PENALTY);
        assert!(w.score < score(&sure, q, b).unwrap());
        accepted.push(plain);
    }
    // The nearest clip, rejected by the surest leaf, still ranks above the farthest accepted.
    let at = (0..accepted.len())
        .min_by(|&i, &j| accepted[i].total_cmp(&accepted[j]))
        .unwrap();
    let farthest = accepted.iter().cloned().fold(0.0, f64::max);
    let rejected = score(&sure, q, &views[1 + at]).unwrap();
    assert!(rejected < farthest, "{rejected} {farthest}");
}

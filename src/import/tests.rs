//! Importers on synthetic files written from known positions, on broken files, and (where
//! `../shared/data` exists) on every clip of the real data sets.

use super::{amc, bvh, Clip};
use crate::error::ErrorKind;
use crate::method::coding::skeleton::*;

fn point(clip: &Clip, frame: usize, joint: usize) -> [f64; 3] {
    let i = frame * VALUES_PER_FRAME + joint * 3;
    [
        clip.positions[i] as f64,
        clip.positions[i + 1] as f64,
        clip.positions[i + 2] as f64,
    ]
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Bones of the canonical skeleton whose length must not change over a clip.
pub const BONES: [(usize, usize); 10] = [
    (LHIP, LKNEE),
    (LKNEE, LANKLE),
    (RHIP, RKNEE),
    (RKNEE, RANKLE),
    (LSHOULDER, LELBOW),
    (LELBOW, LWRIST),
    (RSHOULDER, RELBOW),
    (RELBOW, RWRIST),
    (LANKLE, LTOE),
    (RANKLE, RTOE),
];

/// Largest relative change of any bone's length over the clip.
pub fn bone_length_drift(clip: &Clip) -> f64 {
    let mut worst = 0.0f64;
    for &(a, b) in &BONES {
        let l0 = dist(point(clip, 0, a), point(clip, 0, b));
        for t in 0..clip.frames() {
            let l = dist(point(clip, t, a), point(clip, t, b));
            worst = worst.max((l - l0).abs() / l0.max(1e-9));
        }
    }
    worst
}

pub mod synthetic {
    //! A BVH writer for tests: a rig in the Bandai naming whose joints have only rotations and
    //! whose frames put the canonical joints at known places.

    /// A BVH file of a chain rig with the 17 canonical joints' Bandai names, moving its root
    /// and turning its hips; also returns where every canonical joint must be in every frame.
    pub fn walking_bvh(frames: usize) -> (String, Vec<[[f64; 3]; 17]>) {
        // Rest offsets (cm) in the canonical order of the joints they end at.
        let mut text = String::from("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n");
        let legs = |side: &str, x: f64| {
            format!(
                "  JOINT UpperLeg_{side}\n  {{\n    OFFSET {x} -5 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    JOINT LowerLeg_{side}\n    {{\n      OFFSET 0 -42 0\n      CHANNELS 3 Zrotation Xrotation Yrotation\n      JOINT Foot_{side}\n      {{\n        OFFSET 0 -40 0\n        CHANNELS 3 Zrotation Xrotation Yrotation\n        JOINT Toes_{side}\n        {{\n          OFFSET 0 -6 12\n          CHANNELS 3 Zrotation Xrotation Yrotation\n          End Site\n          {{\n            OFFSET 0 0 5\n          }}\n        }}\n      }}\n    }}\n  }}\n"
            )
        };
        text += &legs("L", 10.0);
        text += &legs("R", -10.0);
        let arm = |side: &str, x: f64| {
            format!(
                "      JOINT UpperArm_{side}\n      {{\n        OFFSET {x} 10 0\n        CHANNELS 3 Zrotation Xrotation Yrotation\n        JOINT LowerArm_{side}\n        {{\n          OFFSET 0 -28 0\n          CHANNELS 3 Zrotation Xrotation Yrotation\n          JOINT Hand_{side}\n          {{\n            OFFSET 0 -26 0\n            CHANNELS 3 Zrotation Xrotation Yrotation\n            End Site\n            {{\n              OFFSET 0 -8 0\n            }}\n          }}\n        }}\n      }}\n"
            )
        };
        text += "  JOINT Chest\n  {\n    OFFSET 0 35 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    JOINT Head\n    {\n      OFFSET 0 30 2\n      CHANNELS 3 Zrotation Xrotation Yrotation\n      End Site\n      {\n        OFFSET 0 20 0\n      }\n    }\n";
        text += &arm("L", 18.0);
        text += &arm("R", -18.0);
        text += "  }\n}\n";
        // Channel order: Hips(6), legs L (4 joints x 3), legs R, Chest, Head, arm L (3), arm R.
        text += &format!("MOTION\nFrames: {frames}\nFrame Time: 0.0333333\n");
        let mut expected = Vec::new();
        for t in 0..frames {
            let time = t as f64 / 30.0;
            let root = [3.0, 95.0 + 2.0 * (time * 6.0).sin(), 40.0 * time];
            let yaw = 20.0 * time; // the body turns about the vertical, degrees
            let swing = 30.0 * (time * 5.0).sin(); // the left thigh swings about X, degrees
            let mut values = vec![root[0], root[1], root[2], 0.0, 0.0, yaw];
            values.extend([0.0, swing, 0.0]); // UpperLeg_L: Z X Y
            values.extend([0.0; 9]);
            values.extend([0.0; 12]); // right leg still
            values.extend([0.0; 6]); // chest, head
            values.extend([0.0; 18]); // arms
            text += &values
                .iter()
                .map(|v| format!("{v:.6}"))
                .collect::<Vec<_>>()
                .join(" ");
            text += "\n";
            // Expected positions: R_yaw about Y; the left leg below the hip also turns by
            // `swing` about X (in the hip's frame, i.e. after yaw).
            let (sy, cy) = yaw.to_radians().sin_cos();
            let ry = |p: [f64; 3]| [cy * p[0] + sy * p[2], p[1], -sy * p[0] + cy * p[2]];
            let (sx, cx) = swing.to_radians().sin_cos();
            let rx = |p: [f64; 3]| [p[0], cx * p[1] - sx * p[2], sx * p[1] + cx * p[2]];
            let at = |local: [f64; 3]| {
                let w = ry(local);
                [root[0] + w[0], root[1] + w[1], root[2] + w[2]]
            };
            let left_leg = |below_hip: [f64; 3]| {
                let hip = [10.0, -5.0, 0.0];
                let p = rx(below_hip);
                at([hip[0] + p[0], hip[1] + p[1], hip[2] + p[2]])
            };
            let mut e = [[0.0; 3]; 17];
            e[0] = at([0.0, 0.0, 0.0]);
            e[1] = at([10.0, -5.0, 0.0]);
            e[2] = at([-10.0, -5.0, 0.0]);
            e[3] = left_leg([0.0, -42.0, 0.0]);
            e[4] = at([-10.0, -47.0, 0.0]);
            e[5] = left_leg([0.0, -82.0, 0.0]);
            e[6] = at([-10.0, -87.0, 0.0]);
            e[7] = left_leg([0.0, -88.0, 12.0]);
            e[8] = at([-10.0, -93.0, 12.0]);
            e[9] = at([0.0, 35.0, 0.0]);
            e[10] = at([0.0, 65.0, 2.0]);
            e[11] = at([18.0, 45.0, 0.0]);
            e[12] = at([-18.0, 45.0, 0.0]);
            e[13] = at([18.0, 17.0, 0.0]);
            e[14] = at([-18.0, 17.0, 0.0]);
            e[15] = at([18.0, -9.0, 0.0]);
            e[16] = at([-18.0, -9.0, 0.0]);
            expected.push(e);
        }
        (text, expected)
    }
}

#[test]
fn a_synthetic_bvh_imports_back_to_its_known_positions() {
    let (text, expected) = synthetic::walking_bvh(40);
    let clip = bvh::import(&text, None).unwrap();
    assert_eq!(clip.frames(), 40);
    assert_eq!(clip.fps, 30.0);
    for (t, e) in expected.iter().enumerate() {
        for j in 0..JOINT_COUNT {
            let d = dist(point(&clip, t, j), e[j]);
            assert!(d < 1e-3, "frame {t} joint {}: off by {d}", JOINT_NAMES[j]);
        }
    }
}

#[test]
fn bvh_errors_name_the_line_and_the_cause() {
    let (text, _) = synthetic::walking_bvh(5);
    let lines: Vec<&str> = text.lines().collect();
    let n = lines.len();
    let check = |broken: String, words: &str| {
        let e = bvh::import(&broken, None).unwrap_err();
        assert_eq!(e.kind, ErrorKind::InvalidText, "{}", e.message);
        assert!(e.message.contains(words), "{} lacks {words}", e.message);
    };
    // Truncated: the last two frame lines are gone.
    check(lines[..n - 2].join("\n"), "truncated");
    // Cut in the hierarchy.
    check(lines[..20].join("\n"), "truncated");
    // A frame line with one value too few.
    let mut short = lines.clone();
    let cut = short[n - 1].rsplit_once(' ').unwrap().0.to_string();
    short[n - 1] = &cut;
    check(short.join("\n"), &format!("line {n}"));
    // NaN in a frame.
    let nan = text.replacen("0.000000 ", "nan ", 1);
    check(nan, "finite");
    check(
        text.replacen("CHANNELS 3", "CHANNELS 3x", 1),
        "channel count",
    );
    check(String::new(), "HIERARCHY");
}

#[test]
fn a_rig_without_a_canonical_joint_lists_what_is_missing() {
    let (text, _) = synthetic::walking_bvh(3);
    let renamed = text.replace("Hand_L", "Paw_L").replace("Head", "Skull");
    let e = bvh::import(&renamed, None).unwrap_err();
    assert!(
        e.message.contains("head") && e.message.contains("lwrist"),
        "{}",
        e.message
    );
    // A joint map fixes it.
    let map = serde_json::json!({"head": "Skull", "lwrist": "Paw_L"});
    assert!(bvh::import(&renamed, Some(&map)).is_ok());
    let bad = serde_json::json!({"lwrist": "Nope"});
    assert_eq!(
        bvh::import(&renamed, Some(&bad)).unwrap_err().kind,
        ErrorKind::UndefinedObject
    );
    let unknown = serde_json::json!({"tail": "Paw_L"});
    assert_eq!(
        bvh::import(&renamed, Some(&unknown)).unwrap_err().kind,
        ErrorKind::InvalidParameter
    );
}

/// A small ASF/AMC pair in the Acclaim layout, for tests.
pub mod acclaim {
    pub const ASF: &str = include_str!("../../tests/fixtures/tiny.asf");
    pub const AMC: &str = include_str!("../../tests/fixtures/tiny.amc");
}

#[test]
fn a_tiny_asf_amc_imports_with_known_positions() {
    let clip = amc::import(acclaim::ASF, acclaim::AMC, 120.0, None).unwrap();
    assert_eq!(clip.frames(), 3);
    let m = 0.0254 / 0.45;
    // Frame 1: rest pose with the root at (0, 10, 0): the left knee is at the end of lfemur,
    // hip (lhipjoint ends at (1, -1, 0)) plus 7 down.
    let knee = point(&clip, 0, LKNEE);
    for (got, want) in knee.iter().zip([1.0 * m, 2.0 * m, 0.0]) {
        assert!((got - want).abs() < 1e-6, "{knee:?}");
    }
    // Frame 2: lfemur turned 90 degrees about X: the knee swings forward (+Z) to the hip's height.
    let hip = point(&clip, 1, LHIP);
    let knee = point(&clip, 1, LKNEE);
    assert!(
        (knee[1] - hip[1]).abs() < 1e-6 && (knee[2] - hip[2] - 7.0 * m).abs() < 1e-6,
        "{hip:?} {knee:?}"
    );
    assert!(bone_length_drift(&clip) < 1e-5);
}

#[test]
fn asf_amc_errors_name_the_position_and_cause() {
    let check = |asf: &str, amc: &str, words: &str| {
        let e = amc::import(asf, amc, 120.0, None).unwrap_err();
        assert!(e.message.contains(words), "{} lacks {words}", e.message);
    };
    // An AMC frame that lacks a bone.
    let lacking = acclaim::AMC.replacen("ltibia 0\n", "", 1);
    check(acclaim::ASF, &lacking, "lacks bone \"ltibia\"");
    // An ASF without a root.
    let rootless = acclaim::ASF.replace(":root", ":rooty");
    check(&rootless, acclaim::AMC, "no :root");
    check(
        acclaim::ASF,
        &acclaim::AMC.replacen("lfemur 0 0 0", "lfemur 0 0", 1),
        "has 2 values",
    );
    check(
        acclaim::ASF,
        &acclaim::AMC.replacen("lfemur 0 0 0", "lfemur 0 nan 0", 1),
        "finite",
    );
    check(
        acclaim::ASF,
        &acclaim::AMC.replacen("lfemur", "lfemurx", 1),
        "not in the ASF",
    );
    check(acclaim::ASF, "", "no frames");
    let truncated = &acclaim::ASF[..acclaim::ASF.find("name ltibia").unwrap()];
    check(truncated, acclaim::AMC, "not closed");
}

fn shared_data() -> Option<std::path::PathBuf> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    dir.is_dir().then_some(dir)
}

fn gunzip(path: &std::path::Path) -> String {
    use std::io::Read;
    // HDM05's AMC headers carry a Latin-1 path in a comment: decode leniently, as the loader does.
    let mut bytes = Vec::new();
    flate2::read::GzDecoder::new(std::fs::File::open(path).unwrap())
        .read_to_end(&mut bytes)
        .unwrap();
    String::from_utf8_lossy(&bytes).into_owned()
}

fn tsv(path: &std::path::Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split('\t').map(str::to_string).collect())
        .collect()
}

/// Walking checks: over a walk the feet come back to the ground and the root travels.
fn check_walk(clip: &Clip, name: &str, leg: f64) {
    let n = clip.frames();
    let travelled = {
        let a = point(clip, 0, ROOT);
        let b = point(clip, n - 1, ROOT);
        ((a[0] - b[0]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let seconds = n as f64 / clip.fps as f64;
    // A walk covers 0.3 to 2.5 leg lengths a second.
    let pace = travelled / leg / seconds;
    assert!(
        pace > 0.3 && pace < 2.5,
        "{name}: root travelled {travelled:.1} in {seconds:.1} s (pace {pace:.2})"
    );
    let floor = (0..n)
        .flat_map(|t| [point(clip, t, LANKLE)[1], point(clip, t, RANKLE)[1]])
        .fold(f64::INFINITY, f64::min);
    for (ankle, label) in [(LANKLE, "left"), (RANKLE, "right")] {
        let low_frames = (0..n)
            .filter(|&t| point(clip, t, ankle)[1] - floor < 0.08 * leg)
            .count();
        assert!(
            low_frames * 5 >= n,
            "{name}: the {label} foot is on the ground in only {low_frames} of {n} frames"
        );
    }
}

#[test]
fn every_bandai_clip_imports_with_rigid_bones() {
    let Some(dir) = shared_data() else {
        eprintln!("skipped: ../shared/data is absent");
        return;
    };
    let rows = tsv(&dir.join("bandai2/clips.tsv"));
    assert_eq!(rows.len(), 2902);
    let mut worst = 0.0f64;
    for row in &rows {
        let clip = bvh::import(&gunzip(&dir.join("bandai2").join(&row[0])), None)
            .unwrap_or_else(|e| panic!("{}: {e}", row[0]));
        assert_eq!(clip.frames().to_string(), row[4], "{}", row[0]);
        assert_eq!(clip.fps, 30.0);
        worst = worst.max(bone_length_drift(&clip));
        if row[1] == "walk" {
            let f = crate::method::value::features::MotionFeatures::compute(
                &clip.positions,
                clip.fps,
                Default::default(),
            )
            .unwrap();
            check_walk(&clip, &row[0], f.body_scale as f64);
        }
    }
    // Bandai's rig is rigid: lengths hold to float precision.
    assert!(worst < 1e-3, "bone lengths drift by {worst}");
}

#[test]
fn every_hdm05_clip_imports_with_rigid_bones() {
    let Some(dir) = shared_data() else {
        eprintln!("skipped: ../shared/data is absent");
        return;
    };
    let rows = tsv(&dir.join("hdm05/clips.tsv"));
    assert_eq!(rows.len(), 188);
    let mut worst = 0.0f64;
    for row in &rows {
        let asf = std::fs::read_to_string(dir.join("hdm05").join(&row[1])).unwrap();
        let clip = amc::import(&asf, &gunzip(&dir.join("hdm05").join(&row[0])), 120.0, None)
            .unwrap_or_else(|e| panic!("{}: {e}", row[0]));
        assert_eq!(clip.frames().to_string(), row[5], "{}", row[0]);
        worst = worst.max(bone_length_drift(&clip));
        if row[2].starts_with("sneak") || row[2].starts_with("jog") {
            let f = crate::method::value::features::MotionFeatures::compute(
                &clip.positions,
                clip.fps,
                Default::default(),
            )
            .unwrap();
            check_walk(&clip, &row[0], f.body_scale as f64);
        }
    }
    assert!(worst < 1e-3, "bone lengths drift by {worst}");
}

/// Hostile files: every count a file declares is checked before anything is allocated for it,
/// memory follows the input, and no step is quadratic in the rig's size.
mod hostile {
    use super::*;
    use crate::limits::MAX_FRAMES;
    use crate::limits::MAX_RIG_JOINTS;

    /// A BVH rig: the walking rig with `extra` more joints (six channels each) in a chain under
    /// the head, declaring `frames` frames and holding `lines` frame lines.
    fn big_bvh(extra: usize, frames: usize, lines: usize) -> String {
        let (text, _) = synthetic::walking_bvh(1);
        let (hierarchy, _) = text.split_once("MOTION").unwrap();
        let mut chain = String::new();
        for k in 0..extra {
            chain += &format!("JOINT Extra{k}\n{{\nOFFSET 0 1 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n");
        }
        chain += &"}\n".repeat(extra);
        let hierarchy = hierarchy.replacen(
            "      End Site\n      {\n        OFFSET 0 20 0\n      }\n",
            &chain,
            1,
        );
        let channels = 6 + 16 * 3 + 6 * extra;
        let line = vec!["0"; channels].join(" ");
        let mut out = format!("{hierarchy}MOTION\nFrames: {frames}\nFrame Time: 0.0333333\n");
        for _ in 0..lines {
            out += &line;
            out.push('\n');
        }
        out
    }

    #[test]
    fn a_bvh_that_declares_far_more_than_it_holds_is_refused_without_reserving_it() {
        // 900 joints x 6 channels x 100,000 frames would be 4 GB of values: the file holds none.
        let text = big_bvh(900, MAX_FRAMES, 0);
        let e = bvh::import(&text, None).unwrap_err();
        assert_eq!(e.kind, ErrorKind::InvalidText, "{}", e.message);
        assert!(e.message.contains("truncated"), "{}", e.message);
        assert!(e.message.len() < 200, "{}", e.message);
        // The same rig with its frames imports, and only the canonical joints are kept.
        let clip = bvh::import(&big_bvh(900, 3, 3), None).unwrap();
        assert_eq!(clip.frames(), 3);
    }

    #[test]
    fn frame_counts_and_rig_sizes_over_the_limits_are_program_limits() {
        let e = bvh::import(&big_bvh(0, MAX_FRAMES + 1, 0), None).unwrap_err();
        assert_eq!(e.kind, ErrorKind::TooLarge, "{}", e.message);
        let e = bvh::import(&big_bvh(MAX_RIG_JOINTS, 1, 1), None).unwrap_err();
        assert_eq!(e.kind, ErrorKind::TooLarge, "{}", e.message);
        assert!(e.message.contains("joints"), "{}", e.message);
    }

    #[test]
    fn duplicate_joint_names_are_found_in_linear_time() {
        // 80,000 sibling joints took 12 s with a pairwise check; now the rig limit stops the file
        // at joint 1,000, and the duplicate below it is found by hashing.
        let mut text = String::from("HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 0\n");
        for k in 0..80_000 {
            text += &format!("JOINT J{}\n{{\nOFFSET 0 0 0\nCHANNELS 0\n}}\n", k % 990);
        }
        text += "}\nMOTION\nFrames: 1\nFrame Time: 0.01\n\n";
        let e = bvh::import(&text, None).unwrap_err();
        assert!(e.message.contains("defined twice"), "{}", e.message);
    }

    #[test]
    fn error_messages_stay_short_whatever_the_file_holds() {
        let long = "x".repeat(100_000);
        let (text, _) = synthetic::walking_bvh(3);
        for broken in [
            text.replacen("Zrotation", &long, 1),
            text.replacen("OFFSET 0 -42 0", &format!("OFFSET 0 {long} 0"), 1),
            text.replacen("HIERARCHY", &long, 1),
            text.replace("Head", &long),
        ] {
            let e = bvh::import(&broken, None).unwrap_err();
            let hint = e.hint.clone().unwrap_or_default();
            assert!(
                e.message.len() < 300 && hint.len() < 1000,
                "{} / {}",
                e.message.len(),
                hint.len()
            );
        }
        let map = serde_json::json!({ "head": long });
        let e = bvh::import(&text, Some(&map)).unwrap_err();
        assert!(e.message.len() < 300, "{}", e.message.len());
    }

    /// The tiny skeleton with `extra` dof-less bones chained under the head.
    fn big_asf(extra: usize) -> String {
        let mut bones = String::new();
        let mut hierarchy = String::from("    head Extra0\n");
        for k in 0..extra {
            bones += &format!("  begin\n     id {}\n     name Extra{k}\n     direction 0 1 0\n     length 1\n     axis 0 0 0 XYZ\n  end\n", 100 + k);
            if k + 1 < extra {
                hierarchy += &format!("    Extra{k} Extra{}\n", k + 1);
            }
        }
        acclaim::ASF
            .replacen(":hierarchy", &format!("{bones}:hierarchy"), 1)
            .replacen(
                "    rradius rwrist\n  end",
                &format!("    rradius rwrist\n{hierarchy}  end"),
                1,
            )
    }

    #[test]
    fn amc_memory_follows_the_motion_not_the_skeleton_times_the_frames() {
        // 900 bones without dofs and 100,000 frames: the old reader kept a row per bone and frame
        // (2 GB); the new one keeps 51 values a frame and visits only the canonical bones' chains.
        let asf = big_asf(900);
        let one = &acclaim::AMC
            [acclaim::AMC.find("\n1\n").unwrap() + 1..acclaim::AMC.find("\n2\n").unwrap() + 1];
        let body = &one[2..];
        let mut amc = String::new();
        for k in 1..=MAX_FRAMES {
            amc += &format!("{k}\n{body}");
        }
        let clip = amc::import(&asf, &amc, 120.0, None).unwrap();
        assert_eq!(clip.frames(), MAX_FRAMES);
        amc += &format!("{}\n{body}", MAX_FRAMES + 1);
        let e = amc::import(&asf, &amc, 120.0, None).unwrap_err();
        assert_eq!(e.kind, ErrorKind::TooLarge, "{}", e.message);
    }

    #[test]
    fn skeletons_over_the_limits_are_program_limits() {
        let e = amc::import(&big_asf(MAX_RIG_JOINTS), acclaim::AMC, 120.0, None).unwrap_err();
        assert_eq!(e.kind, ErrorKind::TooLarge, "{}", e.message);
        let huge = format!(
            "{}\n# {}",
            acclaim::ASF,
            "x".repeat(crate::limits::MAX_SKELETON_BYTES)
        );
        let e = amc::import(&huge, acclaim::AMC, 120.0, None).unwrap_err();
        assert_eq!(e.kind, ErrorKind::TooLarge, "{}", e.message);
    }
}

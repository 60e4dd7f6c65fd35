//! Which joint of a rig stands for each canonical joint. The Bandai Namco, Mixamo-style and CMU
//! BVH names and the Acclaim (HDM05, CMU ASF) bone names map out of the box; a user's map, a JSON
//! object `{"canonical joint": "rig joint"}`, overrides any of them.

use serde_json::Value;

use super::some_names;
use crate::error::short;
use crate::error::{ErrorKind, MotionError, Result};
use crate::method::coding::skeleton::unknown_joint;
use crate::method::coding::skeleton::{joint_index, JOINT_COUNT, JOINT_NAMES};

/// Candidate BVH joint names for each canonical joint, tried in order (case-insensitive).
/// First the Bandai Namco dataset's names, then Mixamo-style, then CMU's BVH conversion.
pub const BVH_CANDIDATES: [&[&str]; JOINT_COUNT] = [
    &["Hips", "Hip", "Pelvis"],
    &[
        "UpperLeg_L",
        "LeftUpLeg",
        "LeftHip",
        "LeftUpperLeg",
        "LHip",
        "LThigh",
    ],
    &[
        "UpperLeg_R",
        "RightUpLeg",
        "RightHip",
        "RightUpperLeg",
        "RHip",
        "RThigh",
    ],
    &[
        "LowerLeg_L",
        "LeftLeg",
        "LeftKnee",
        "LeftLowerLeg",
        "LKnee",
        "LShin",
    ],
    &[
        "LowerLeg_R",
        "RightLeg",
        "RightKnee",
        "RightLowerLeg",
        "RKnee",
        "RShin",
    ],
    &["Foot_L", "LeftFoot", "LeftAnkle", "LAnkle", "LFoot"],
    &["Foot_R", "RightFoot", "RightAnkle", "RAnkle", "RFoot"],
    &["Toes_L", "LeftToeBase", "LeftToe", "LeftToes", "LToe"],
    &["Toes_R", "RightToeBase", "RightToe", "RightToes", "RToe"],
    &["Chest", "Spine2", "Spine1", "UpperChest", "Thorax"],
    &["Head"],
    &[
        "UpperArm_L",
        "LeftArm",
        "LeftUpperArm",
        "LeftShoulder",
        "LShoulder",
        "LUpperArm",
    ],
    &[
        "UpperArm_R",
        "RightArm",
        "RightUpperArm",
        "RightShoulder",
        "RShoulder",
        "RUpperArm",
    ],
    &[
        "LowerArm_L",
        "LeftForeArm",
        "LeftElbow",
        "LeftLowerArm",
        "LElbow",
        "LForeArm",
    ],
    &[
        "LowerArm_R",
        "RightForeArm",
        "RightElbow",
        "RightLowerArm",
        "RElbow",
        "RForeArm",
    ],
    &["Hand_L", "LeftHand", "LeftWrist", "LWrist", "LHand"],
    &["Hand_R", "RightHand", "RightWrist", "RWrist", "RHand"],
];

/// Acclaim bones whose *start* is each canonical joint (a bone starts where its parent ends: the
/// knee is where `ltibia` starts). `root` is the root's position.
pub const ASF_CANDIDATES: [&[&str]; JOINT_COUNT] = [
    &["root"],
    &["lfemur"],
    &["rfemur"],
    &["ltibia"],
    &["rtibia"],
    &["lfoot"],
    &["rfoot"],
    &["ltoes"],
    &["rtoes"],
    &["thorax"],
    &["head"],
    &["lhumerus"],
    &["rhumerus"],
    &["lradius"],
    &["rradius"],
    &["lwrist", "lhand"],
    &["rwrist", "rhand"],
];

/// Canonical joint -> rig joint pairs given by a user's JSON map.
pub fn parse_overrides(map: Option<&Value>) -> Result<Vec<(usize, String)>> {
    let Some(map) = map else {
        return Ok(Vec::new());
    };
    if map.is_null() {
        return Ok(Vec::new());
    }
    let obj = map.as_object().ok_or_else(|| {
        MotionError::invalid("joint_map must be a JSON object {\"canonical joint\": \"rig joint\"}")
    })?;
    let mut out = Vec::new();
    for (key, value) in obj {
        let joint = joint_index(key).ok_or_else(|| unknown_joint(&short(key)))?;
        let name = value.as_str().ok_or_else(|| {
            MotionError::invalid(format!(
                "joint_map value for \"{}\" must be a string",
                short(key)
            ))
        })?;
        out.push((joint, name.to_string()));
    }
    Ok(out)
}

/// For each canonical joint, the index of the rig joint that stands for it.
pub fn resolve(
    rig: &[String],
    candidates: &[&[&str]; JOINT_COUNT],
    overrides: &[(usize, String)],
    what: &str,
) -> Result<[usize; JOINT_COUNT]> {
    let find = |name: &str| rig.iter().position(|r| r.eq_ignore_ascii_case(name));
    let mut chosen = [usize::MAX; JOINT_COUNT];
    for (joint, name) in overrides {
        chosen[*joint] = find(name).ok_or_else(|| {
            MotionError::new(
                ErrorKind::UndefinedObject,
                format!(
                    "joint_map maps {} to \"{}\", which the {what} does not have",
                    JOINT_NAMES[*joint],
                    short(name)
                ),
            )
            .with_hint(format!("The {what} has: {}.", some_names(rig)))
        })?;
    }
    let mut missing = Vec::new();
    for joint in 0..JOINT_COUNT {
        if chosen[joint] != usize::MAX {
            continue;
        }
        match candidates[joint].iter().find_map(|c| find(c)) {
            Some(i) => chosen[joint] = i,
            None => missing.push(JOINT_NAMES[joint]),
        }
    }
    if !missing.is_empty() {
        return Err(MotionError::invalid(format!(
            "the {what} lacks canonical joints: {}",
            missing.join(", ")
        ))
        .with_hint(format!(
            "Map them with joint_map => '{{\"{}\": \"...\"}}'. The {what} has: {}.",
            missing[0],
            some_names(rig)
        )));
    }
    Ok(chosen)
}

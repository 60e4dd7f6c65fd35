//! Which joint of a rig stands for each canonical joint. The usual humanoid rigs are recognised by
//! their joint names (`PRESETS`: the BVH names of Bandai Namco, Mixamo-style and CMU files and of
//! what Blender writes, Mixamo, HumanIK / MotionBuilder, Unreal's mannequin, Unity's humanoid,
//! Rigify), the Acclaim (HDM05, CMU ASF) bone names by their own table; a user's map, a JSON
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

/// A humanoid rig's naming: for each canonical joint, the joint names that stand for it, tried in
/// order (case-insensitive). A rig joint's name matches a candidate whole, or after the namespace
/// an exporter puts before it (`Character1:Hips`, `Armature|Hips`); a preset with a `namespace`
/// matches only names in a namespace that starts with it (`mixamorig:`, `mixamorig1:`).
#[derive(Clone, Copy, Debug)]
pub struct RigPreset {
    pub name: &'static str,
    pub description: &'static str,
    pub namespace: Option<&'static str>,
    pub candidates: [&'static [&'static str]; JOINT_COUNT],
}

/// The rigs recognised by their names, in the order the FBX and glTF importers try them (the BVH
/// importer tries `bvh` first, as it always has; `resolve_rig`): the first that names all 17
/// canonical joints, after the user's `joint_map`, is used.
pub const PRESETS: [RigPreset; 6] = [
    RigPreset {
        name: "mixamo",
        description: "Adobe Mixamo characters (mixamorig:Hips, mixamorig:LeftUpLeg, ...)",
        namespace: Some("mixamorig"),
        candidates: HUMANIK,
    },
    RigPreset {
        name: "humanik",
        description: "Autodesk HumanIK as MotionBuilder and Maya name it (Hips, LeftUpLeg, LeftArm, ...; LeftShoulder is the clavicle)",
        namespace: None,
        candidates: HUMANIK,
    },
    RigPreset {
        name: "unreal",
        description: "Unreal Engine mannequin, UE4 and UE5 (pelvis, thigh_l, calf_l, upperarm_l, ...)",
        namespace: None,
        candidates: [
            &["pelvis"],
            &["thigh_l"],
            &["thigh_r"],
            &["calf_l"],
            &["calf_r"],
            &["foot_l"],
            &["foot_r"],
            &["ball_l"],
            &["ball_r"],
            &["spine_03", "spine_04", "spine_02"],
            &["head"],
            &["upperarm_l"],
            &["upperarm_r"],
            &["lowerarm_l"],
            &["lowerarm_r"],
            &["hand_l"],
            &["hand_r"],
        ],
    },
    RigPreset {
        name: "unity",
        description: "Unity humanoid bone names (Hips, LeftUpperLeg, LeftLowerLeg, LeftUpperArm, ...)",
        namespace: None,
        candidates: [
            &["Hips"],
            &["LeftUpperLeg"],
            &["RightUpperLeg"],
            &["LeftLowerLeg"],
            &["RightLowerLeg"],
            &["LeftFoot"],
            &["RightFoot"],
            &["LeftToes"],
            &["RightToes"],
            &["UpperChest", "Chest", "Spine"],
            &["Head"],
            &["LeftUpperArm"],
            &["RightUpperArm"],
            &["LeftLowerArm"],
            &["RightLowerArm"],
            &["LeftHand"],
            &["RightHand"],
        ],
    },
    RigPreset {
        name: "rigify",
        description: "Blender Rigify, its deform bones or its metarig (DEF-spine, DEF-thigh.L, DEF-upper_arm.L, ...)",
        namespace: None,
        candidates: [
            &["DEF-spine", "spine"],
            &["DEF-thigh.L", "thigh.L"],
            &["DEF-thigh.R", "thigh.R"],
            &["DEF-shin.L", "shin.L"],
            &["DEF-shin.R", "shin.R"],
            &["DEF-foot.L", "foot.L"],
            &["DEF-foot.R", "foot.R"],
            &["DEF-toe.L", "toe.L"],
            &["DEF-toe.R", "toe.R"],
            &["DEF-spine.003", "spine.003"],
            &["DEF-spine.006", "spine.006"],
            &["DEF-upper_arm.L", "upper_arm.L"],
            &["DEF-upper_arm.R", "upper_arm.R"],
            &["DEF-forearm.L", "forearm.L"],
            &["DEF-forearm.R", "forearm.R"],
            &["DEF-hand.L", "hand.L"],
            &["DEF-hand.R", "hand.R"],
        ],
    },
    RigPreset {
        name: "bvh",
        description: "BVH names: Bandai Namco, Mixamo-style and CMU files, and the bones Blender makes of an imported BVH",
        namespace: None,
        candidates: BVH_CANDIDATES,
    },
];

/// HumanIK's names, which Mixamo uses in its namespace.
const HUMANIK: [&[&str]; JOINT_COUNT] = [
    &["Hips"],
    &["LeftUpLeg"],
    &["RightUpLeg"],
    &["LeftLeg"],
    &["RightLeg"],
    &["LeftFoot"],
    &["RightFoot"],
    &["LeftToeBase"],
    &["RightToeBase"],
    &["Spine2", "Spine1", "Spine"],
    &["Head"],
    &["LeftArm"],
    &["RightArm"],
    &["LeftForeArm"],
    &["RightForeArm"],
    &["LeftHand"],
    &["RightHand"],
];

/// A rig joint's name without the namespace an exporter put before it, and that namespace.
fn split_namespace(name: &str) -> (&str, &str) {
    match name.rfind([':', '|']) {
        Some(i) => (&name[..i], &name[i + 1..]),
        None => ("", name),
    }
}

/// Whether rig joint `name` is candidate `candidate` of `preset`.
fn matches(preset: &RigPreset, name: &str, candidate: &str) -> bool {
    let (namespace, bare) = split_namespace(name);
    match preset.namespace {
        Some(wanted) => {
            namespace.len() >= wanted.len()
                && namespace.as_bytes()[..wanted.len()].eq_ignore_ascii_case(wanted.as_bytes())
                && bare.eq_ignore_ascii_case(candidate)
        }
        None => bare.eq_ignore_ascii_case(candidate),
    }
}

/// For each canonical joint, the index of the rig joint that stands for it, by the first preset
/// that names them all once `overrides` are applied: `PRESETS` in their order, the one called
/// `first` (if any) tried before the others.
/// When none fits, the error names the preset that came closest and what it lacks.
pub fn resolve_rig(
    rig: &[String],
    first: Option<&str>,
    overrides: &[(usize, String)],
    what: &str,
) -> Result<[usize; JOINT_COUNT]> {
    let chosen = mapped(rig, overrides, what)?;
    let order: Vec<&RigPreset> = PRESETS
        .iter()
        .filter(|p| Some(p.name) == first)
        .chain(PRESETS.iter().filter(|p| Some(p.name) != first))
        .collect();
    let mut closest: Option<(&RigPreset, Vec<&str>)> = None;
    for &preset in &order {
        let mut found = chosen;
        let mut missing = Vec::new();
        for joint in 0..JOINT_COUNT {
            if found[joint] != usize::MAX {
                continue;
            }
            // A whole name before one in a namespace, so that a rig that named a joint both
            // ways maps as it did before namespaces were read.
            let whole = |c: &str| {
                preset
                    .namespace
                    .is_none()
                    .then(|| rig.iter().position(|r| r.eq_ignore_ascii_case(c)))
                    .flatten()
            };
            match preset.candidates[joint]
                .iter()
                .find_map(|c| whole(c).or_else(|| rig.iter().position(|r| matches(preset, r, c))))
            {
                Some(i) => found[joint] = i,
                None => missing.push(JOINT_NAMES[joint]),
            }
        }
        if missing.is_empty() {
            return Ok(found);
        }
        if closest
            .as_ref()
            .is_none_or(|(_, m)| missing.len() < m.len())
        {
            closest = Some((preset, missing));
        }
    }
    let tried: Vec<&str> = order.iter().map(|p| p.name).collect();
    let (preset, missing) = closest.expect("at least one preset is tried");
    Err(MotionError::invalid(format!(
        "no rig preset fits the {what} (tried {}); the closest, {}, lacks canonical joints: {}",
        tried.join(", "),
        preset.name,
        missing.join(", ")
    ))
    .with_hint(format!(
        "Map them with joint_map => '{{\"{}\": \"...\"}}' (motion_rig_presets() lists the names each preset knows). The {what} has: {}.",
        missing[0],
        some_names(rig)
    )))
}

/// The rig joint a user's map names for each canonical joint it maps (`usize::MAX` for the others).
fn mapped(
    rig: &[String],
    overrides: &[(usize, String)],
    what: &str,
) -> Result<[usize; JOINT_COUNT]> {
    let mut chosen = [usize::MAX; JOINT_COUNT];
    for (joint, name) in overrides {
        chosen[*joint] = rig
            .iter()
            .position(|r| r.eq_ignore_ascii_case(name))
            .ok_or_else(|| {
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
    Ok(chosen)
}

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
    let mut chosen = mapped(rig, overrides, what)?;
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

//! The 17 canonical joints (docs/method.md, "Skeleton and body frame"), their halves, and the per-joint
//! references and thresholds of the spatial rules.
//!
//! Every threshold of the rules has its home here, next to the reason it was chosen.

/// Number of canonical joints: the root and 16 others.
pub const JOINT_COUNT: usize = 17;
/// Joints that carry space codes: every joint but the root (its relations would be
/// taken against itself).
pub const CODED_JOINT_COUNT: usize = 16;
/// Numbers a frame: 17 joints times x, y, z.
pub const VALUES_PER_FRAME: usize = JOINT_COUNT * 3;

pub const ROOT: usize = 0;
pub const LHIP: usize = 1;
pub const RHIP: usize = 2;
pub const LKNEE: usize = 3;
pub const RKNEE: usize = 4;
pub const LANKLE: usize = 5;
pub const RANKLE: usize = 6;
pub const LTOE: usize = 7;
pub const RTOE: usize = 8;
pub const CHEST: usize = 9;
pub const HEAD: usize = 10;
pub const LSHOULDER: usize = 11;
pub const RSHOULDER: usize = 12;
pub const LELBOW: usize = 13;
pub const RELBOW: usize = 14;
pub const LWRIST: usize = 15;
pub const RWRIST: usize = 16;

/// Canonical order, used everywhere (arrays, codes, SQL).
pub const JOINT_NAMES: [&str; JOINT_COUNT] = [
    "root",
    "lhip",
    "rhip",
    "lknee",
    "rknee",
    "lankle",
    "rankle",
    "ltoe",
    "rtoe",
    "chest",
    "head",
    "lshoulder",
    "rshoulder",
    "lelbow",
    "relbow",
    "lwrist",
    "rwrist",
];

/// The bone of each joint: the joint it hangs from, `None` for the root. The coding never walks
/// the bones (relations are taken between named joints); pictures of a motion draw them.
pub const PARENTS: [Option<usize>; JOINT_COUNT] = [
    None,            // root
    Some(ROOT),      // lhip
    Some(ROOT),      // rhip
    Some(LHIP),      // lknee
    Some(RHIP),      // rknee
    Some(LKNEE),     // lankle
    Some(RKNEE),     // rankle
    Some(LANKLE),    // ltoe
    Some(RANKLE),    // rtoe
    Some(ROOT),      // chest
    Some(CHEST),     // head
    Some(CHEST),     // lshoulder
    Some(CHEST),     // rshoulder
    Some(LSHOULDER), // lelbow
    Some(RSHOULDER), // relbow
    Some(LELBOW),    // lwrist
    Some(RELBOW),    // rwrist
];

/// Which half of the body a joint belongs to (the paper's S_down and S_up).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Half {
    Root,
    Lower,
    Upper,
}

pub fn half(joint: usize) -> Half {
    match joint {
        ROOT => Half::Root,
        LHIP..=RTOE => Half::Lower,
        _ => Half::Upper,
    }
}

/// Index of a joint by its canonical name (case-insensitive).
pub fn joint_index(name: &str) -> Option<usize> {
    let name = name.trim();
    JOINT_NAMES
        .iter()
        .position(|candidate| candidate.eq_ignore_ascii_case(name))
}

/// The joint on the other side of the body (itself for the root, chest and head).
pub fn mirror_joint(joint: usize) -> usize {
    match joint {
        ROOT | CHEST | HEAD => joint,
        // Left joints have odd indices, right joints the even index after them.
        j if j % 2 == 1 => j + 1,
        j => j - 1,
    }
}

/// The slot of a coded joint by name: the root (its relations would be measured against itself)
/// and unknown names are errors.
pub fn coded_joint(name: &str) -> crate::error::Result<usize> {
    match joint_index(name) {
        None => Err(unknown_joint(name)),
        Some(ROOT) => Err(crate::error::MotionError::invalid(
            "joint \"root\" has no space codes: its relations would be measured against itself",
        )),
        Some(j) => Ok(coded_slot(j)),
    }
}

/// Position of a coded joint inside per-joint arrays of length [`CODED_JOINT_COUNT`].
#[inline]
pub fn coded_slot(joint: usize) -> usize {
    debug_assert!(joint != ROOT && joint < JOINT_COUNT);
    joint - 1
}

/// A point a relation is measured against.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reference {
    Joint(usize),
    /// The midpoint of the two ankles.
    MidAnkles,
}

/// The distance rule `Fa` of a joint: far from `reference` by more than `lambda` body scales.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FarRule {
    pub reference: Reference,
    pub lambda: f32,
}

/// The references and thresholds of one joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointRules {
    /// `H`: the joint is above this point.
    pub height_reference: Reference,
    /// `Fa`: `None` where the bit would describe the rig rather than the motion.
    pub far: Option<FarRule>,
    /// `V`: speed above this many body scales per second.
    pub speed_threshold: f32,
}

const fn rules(height: usize, far: Option<FarRule>, speed_threshold: f32) -> JointRules {
    JointRules {
        height_reference: Reference::Joint(height),
        far,
        speed_threshold,
    }
}

const fn far(reference: Reference, lambda: f32) -> Option<FarRule> {
    Some(FarRule { reference, lambda })
}

const fn far_from(joint: usize, lambda: f32) -> Option<FarRule> {
    far(Reference::Joint(joint), lambda)
}

/// Rules of every coded joint, indexed by canonical joint index (the root's entry is unused).
///
/// References and lambdas: the non-rigid references of docs/method.md, "Spatial transformation
/// features", which ranked best with the speed bit (bench/results/tuning.md, "Features").
///
/// Shoulders: their `Fa` bit against the opposite hip stays constant for a given rig, so it
/// describes the skeleton, not the motion; the bit is held at 0.
///
/// Speed thresholds `mu`: the development data's per-joint medians (stance against swing for ankles
/// and toes, up to 0.8-0.9 body scales a second for the wrists); joints in between take values
/// interpolated along the kinematic chain.
pub const JOINT_RULES: [JointRules; JOINT_COUNT] = [
    // root: no codes
    rules(ROOT, None, 0.0),
    // lhip, rhip: above the other hip; far from the opposite ankle (a wide stride)
    rules(RHIP, far_from(RANKLE, 0.97), 0.30),
    rules(LHIP, far_from(LANKLE, 0.97), 0.30),
    // lknee, rknee: against the other knee
    rules(RKNEE, far_from(RKNEE, 0.30), 0.15),
    rules(LKNEE, far_from(LKNEE, 0.30), 0.15),
    // lankle, rankle: against the other ankle
    rules(RANKLE, far_from(RANKLE, 0.35), 0.05),
    rules(LANKLE, far_from(LANKLE, 0.35), 0.05),
    // ltoe, rtoe: above the own ankle; far from the other toe
    rules(LANKLE, far_from(RTOE, 0.40), 0.05),
    rules(RANKLE, far_from(LTOE, 0.40), 0.05),
    // chest: above the root; far from the mid-ankles (standing tall vs crouching)
    rules(ROOT, far(Reference::MidAnkles, 1.48), 0.30),
    // head: above the chest; far from the mid-ankles
    rules(CHEST, far(Reference::MidAnkles, 1.30), 0.30),
    // lshoulder, rshoulder: above the chest; Fa dropped (see above)
    rules(CHEST, None, 0.35),
    rules(CHEST, None, 0.35),
    // lelbow, relbow: above the own shoulder; far from the own hip
    rules(LSHOULDER, far_from(LHIP, 0.40), 0.55),
    rules(RSHOULDER, far_from(RHIP, 0.40), 0.55),
    // lwrist, rwrist: above the own shoulder; far from the own shoulder
    rules(LSHOULDER, far_from(LSHOULDER, 0.50), 0.85),
    rules(RSHOULDER, far_from(RSHOULDER, 0.50), 0.85),
];

/// The error for a joint name that is not one of the 17 canonical joints.
pub fn unknown_joint(name: &str) -> crate::error::MotionError {
    crate::error::MotionError::invalid(format!("unknown joint \"{}\"", crate::error::short(name)))
        .with_hint(format!("The joints are: {}.", JOINT_NAMES.join(", ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bone_leads_to_the_root_and_mirrors_onto_a_bone() {
        for joint in 0..JOINT_COUNT {
            let mut at = joint;
            for _ in 0..JOINT_COUNT {
                match PARENTS[at] {
                    Some(parent) => at = parent,
                    None => break,
                }
            }
            assert_eq!(
                at, ROOT,
                "{} does not hang from the root",
                JOINT_NAMES[joint]
            );
            let mirrored = PARENTS[mirror_joint(joint)].map(mirror_joint);
            assert_eq!(mirrored, PARENTS[joint], "{}", JOINT_NAMES[joint]);
        }
    }

    #[test]
    fn names_round_trip_through_indices() {
        for (i, name) in JOINT_NAMES.iter().enumerate() {
            assert_eq!(joint_index(name), Some(i));
            assert_eq!(joint_index(&name.to_uppercase()), Some(i));
        }
        assert_eq!(joint_index("tail"), None);
    }

    #[test]
    fn mirroring_pairs_left_and_right() {
        assert_eq!(mirror_joint(LHIP), RHIP);
        assert_eq!(mirror_joint(RWRIST), LWRIST);
        assert_eq!(mirror_joint(CHEST), CHEST);
        for j in 0..JOINT_COUNT {
            assert_eq!(mirror_joint(mirror_joint(j)), j);
            if j != ROOT && j != CHEST && j != HEAD {
                assert!(JOINT_NAMES[j][1..] == JOINT_NAMES[mirror_joint(j)][1..]);
            }
        }
    }

    #[test]
    fn halves_have_eight_joints_each() {
        let lower = (0..JOINT_COUNT).filter(|&j| half(j) == Half::Lower).count();
        let upper = (0..JOINT_COUNT).filter(|&j| half(j) == Half::Upper).count();
        assert_eq!((lower, upper), (8, 8));
    }

    #[test]
    fn rules_are_mirror_symmetric() {
        let mirror_ref = |r: Reference| match r {
            Reference::Joint(j) => Reference::Joint(mirror_joint(j)),
            other => other,
        };
        for j in 1..JOINT_COUNT {
            let a = JOINT_RULES[j];
            let b = JOINT_RULES[mirror_joint(j)];
            assert_eq!(mirror_ref(a.height_reference), b.height_reference, "{j}");
            assert_eq!(
                a.far.map(|f| (mirror_ref(f.reference), f.lambda)),
                b.far.map(|f| (f.reference, f.lambda))
            );
            assert_eq!(a.speed_threshold, b.speed_threshold);
        }
    }
}

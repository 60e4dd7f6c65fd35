//! Parts of the body a query may be restricted to (docs/method.md, "Parts"): a set of the
//! canonical joints. A part's comparison walks a tree that splits on the part's joints alone and
//! ranks by the trajectory of the part's joints alone (its coordinate weights are zero elsewhere),
//! so what the rest of the body does never counts, and the index's bound, which holds for any
//! non-negative weights, stays exact.

use crate::error::{MotionError, Result};
use crate::method::coding::skeleton::{
    coded_slot, joint_index, CHEST, CODED_JOINT_COUNT, HEAD, JOINT_COUNT, JOINT_NAMES, LANKLE,
    LELBOW, LHIP, LKNEE, LSHOULDER, LTOE, LWRIST, RANKLE, RELBOW, RHIP, RKNEE, ROOT, RSHOULDER,
    RTOE, RWRIST,
};
use crate::method::value::trajectory::{ROOT_ROW, SAMPLE_WIDTH};

/// A set of canonical joints, a bit per joint in `JOINT_NAMES` order; never empty.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Part(u32);

const LEFT_ARM: &[usize] = &[LSHOULDER, LELBOW, LWRIST];
const RIGHT_ARM: &[usize] = &[RSHOULDER, RELBOW, RWRIST];
const LEFT_LEG: &[usize] = &[LHIP, LKNEE, LANKLE, LTOE];
const RIGHT_LEG: &[usize] = &[RHIP, RKNEE, RANKLE, RTOE];

/// The named parts, in the order `motion_part_names()` lists them, each with its joints (several
/// lists are joined). The root is the lower body's: where the body travels belongs with the legs.
pub const NAMED: [(&str, &[&[usize]]); 9] = [
    ("arms", &[LEFT_ARM, RIGHT_ARM]),
    ("legs", &[LEFT_LEG, RIGHT_LEG]),
    ("upper_body", &[&[CHEST, HEAD], LEFT_ARM, RIGHT_ARM]),
    ("lower_body", &[&[ROOT], LEFT_LEG, RIGHT_LEG]),
    ("left_arm", &[LEFT_ARM]),
    ("right_arm", &[RIGHT_ARM]),
    ("left_leg", &[LEFT_LEG]),
    ("right_leg", &[RIGHT_LEG]),
    ("head_hands", &[&[HEAD, LWRIST, RWRIST]]),
];

/// The bit a value's part field sets beside the head's and wrists' for a query measured from
/// those three points alone (`method::tracked`): its trajectory is in a frame of its own.
const TRACKED_BIT: u32 = 1 << 31;

impl Part {
    /// The query of three tracked points (`method::tracked`): the head and both wrists, measured
    /// without the rest of the body. Its comparisons are its own (no model of a part applies).
    pub const TRACKED: Part = Part(1 << HEAD | 1 << LWRIST | 1 << RWRIST | TRACKED_BIT);

    /// Whether this is [`Part::TRACKED`].
    pub fn is_tracked(self) -> bool {
        self.0 & TRACKED_BIT != 0
    }

    /// The part of these joint indices (each below `JOINT_COUNT`).
    fn of(joints: impl IntoIterator<Item = usize>) -> Part {
        Part(joints.into_iter().fold(0, |bits, j| bits | 1 << j))
    }

    /// A named part.
    pub fn named(name: &str) -> Result<Part> {
        NAMED
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name.trim()))
            .map(|(_, lists)| Part::of(lists.iter().flat_map(|l| l.iter().copied())))
            .ok_or_else(|| {
                MotionError::invalid(format!(
                    "\"{}\" is not a part of the body pg_motion knows",
                    crate::error::short(name)
                ))
                .with_hint(format!(
                    "The parts: {}; or give an array of joint names ({}).",
                    NAMED.map(|(n, _)| n).join(", "),
                    JOINT_NAMES.join(", ")
                ))
            })
    }

    /// The part of these joint names (canonical, any case; repeats allowed).
    pub fn of_names<'a>(names: impl IntoIterator<Item = &'a str>) -> Result<Part> {
        let mut joints = Vec::new();
        for name in names {
            joints.push(joint_index(name).ok_or_else(|| {
                MotionError::invalid(format!(
                    "\"{}\" is not a joint of pg_motion's skeleton",
                    crate::error::short(name)
                ))
                .with_hint(format!("The joints: {}.", JOINT_NAMES.join(", ")))
            })?);
        }
        if joints.is_empty() {
            return Err(MotionError::invalid("a part needs at least one joint"));
        }
        Ok(Part::of(joints))
    }

    /// The part a value's stored field holds (`None` for 0, the whole body); `None` too for bits
    /// beyond the joints, which `from_bits` never gives, but for [`Part::TRACKED`]'s.
    pub fn from_bits(bits: u32) -> Option<Part> {
        ((bits != 0 && bits >> JOINT_COUNT == 0) || bits == Part::TRACKED.0).then_some(Part(bits))
    }

    /// What a value stores for this part.
    pub fn bits(self) -> u32 {
        self.0
    }

    pub fn has(self, joint: usize) -> bool {
        self.0 & (1 << joint) != 0
    }

    /// Its joints, in canonical order (for [`Part::TRACKED`], the head and wrists).
    pub fn joints(self) -> impl Iterator<Item = usize> {
        (0..JOINT_COUNT).filter(move |&j| self.has(j))
    }

    /// Its joints' names, in canonical order.
    pub fn joint_names(self) -> impl Iterator<Item = &'static str> {
        self.joints().map(|j| JOINT_NAMES[j])
    }

    /// Its name: a named part's, or its joints joined by `+` in canonical order; `tracked
    /// head_hands` for [`Part::TRACKED`], which no model is stored under (`parse` refuses it).
    pub fn name(self) -> String {
        if self.is_tracked() {
            return "tracked head_hands".into();
        }
        NAMED
            .iter()
            .find(|(n, _)| Part::named(n).ok() == Some(self))
            .map(|(n, _)| n.to_string())
            .unwrap_or_else(|| self.joint_names().collect::<Vec<_>>().join("+"))
    }

    /// The part a model stored under this name (what `name` gives, or a named part's name in any
    /// case, or joint names joined by `+`).
    pub fn parse(name: &str) -> Result<Part> {
        Part::named(name).or_else(|e| {
            if name.contains('+') || joint_index(name).is_some() {
                Part::of_names(name.split('+'))
            } else {
                Err(e)
            }
        })
    }

    /// Its coded joints, as the tree's attribute bits (slot `j` at bit `j`).
    pub fn coded_bits(self) -> u32 {
        self.joints()
            .filter(|&j| j != ROOT)
            .fold(0, |bits, j| bits | 1 << coded_slot(j))
    }

    /// Which of the trajectory's coordinates are its joints': each coded joint's row, and the
    /// root's row for the root.
    pub fn coordinates(self) -> [bool; SAMPLE_WIDTH] {
        let mut mask = [false; SAMPLE_WIDTH];
        for j in self.joints() {
            let row = if j == ROOT { ROOT_ROW } else { coded_slot(j) };
            mask[row * 3..row * 3 + 3].fill(true);
        }
        mask
    }
}

/// The part two values compare under: the one either has (a part query against the library's
/// whole-body rows); two different parts are an error.
pub fn pair_part(a: Option<Part>, b: Option<Part>) -> Result<Option<Part>> {
    match (a, b) {
        (Some(x), Some(y)) if x != y => Err(MotionError::invalid(format!(
            "the two values are restricted to different parts ({} and {})",
            x.name(),
            y.name()
        ))
        .with_hint("Compare a part query with whole-body values, or two values of one part.")),
        (a, b) => Ok(a.or(b)),
    }
}

/// The tree attribute bits of every coded joint: what a whole-body model splits on.
pub const ALL_CODED: u32 = (1 << CODED_JOINT_COUNT) - 1;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_parts_hold_their_joints_and_name_back() {
        let arms = Part::named("Arms").unwrap();
        assert_eq!(
            arms.joint_names().collect::<Vec<_>>(),
            [
                "lshoulder",
                "rshoulder",
                "lelbow",
                "relbow",
                "lwrist",
                "rwrist"
            ]
        );
        for (name, _) in NAMED {
            let part = Part::named(name).unwrap();
            assert_eq!(part.name(), name);
            assert_eq!(Part::parse(name).unwrap(), part);
            assert_eq!(Part::from_bits(part.bits()), Some(part));
        }
        // The lower body carries the root's row of the trajectory and no coded joint of it.
        let lower = Part::named("lower_body").unwrap();
        assert_eq!(lower.coded_bits().count_ones(), 8);
        assert_eq!(lower.coordinates().iter().filter(|c| **c).count(), 27);
        assert!(lower.coordinates()[ROOT_ROW * 3..].iter().all(|c| *c));
        assert_eq!(
            Part::named("head_hands").unwrap().coded_bits().count_ones(),
            3
        );
    }

    #[test]
    fn joint_lists_make_parts_and_bad_names_say_the_good_ones() {
        let p = Part::of_names(["rwrist", "LWRIST", "rwrist"]).unwrap();
        assert_eq!(p.name(), "lwrist+rwrist");
        assert_eq!(Part::parse("lwrist+rwrist").unwrap(), p);
        assert_eq!(Part::parse("rwrist").unwrap().name(), "rwrist");
        let e = Part::named("tail").unwrap_err();
        assert!(e.hint.as_deref().unwrap().contains("head_hands"), "{e:?}");
        let e = Part::of_names(["lwrist", "lpinky"]).unwrap_err();
        assert!(e.message.contains("lpinky"));
        assert!(e.hint.as_deref().unwrap().contains("rwrist"));
        assert!(Part::of_names(std::iter::empty()).is_err());
        assert_eq!(Part::from_bits(0), None);
        assert_eq!(Part::from_bits(1 << JOINT_COUNT), None);
        // The tracked query has the head's and wrists' joints and rows, and a bit of its own.
        let tracked = Part::from_bits(Part::TRACKED.bits()).unwrap();
        let head_hands = Part::named("head_hands").unwrap();
        assert!(tracked.is_tracked() && !head_hands.is_tracked() && tracked != head_hands);
        assert!(tracked.joints().eq(head_hands.joints()));
        assert_eq!(tracked.coordinates(), head_hands.coordinates());
        assert_eq!(tracked.coded_bits(), head_hands.coded_bits());
        assert!(Part::parse(&tracked.name()).is_err());
        assert_eq!(Part::from_bits(Part::TRACKED.bits() | 1), None);
    }
}

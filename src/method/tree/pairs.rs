//! Training and held-out pairs: balanced same-class / different-class pairs of labelled motions,
//! with the joint distances of each.

use super::Example;
use crate::method::distance::joint::all_joint_distances;
use crate::method::value::view::FeaturesView;
use crate::rng::Rng;

/// Balanced pairs among `members` (indices into `motions`): half same-class, half different, each
/// drawn from classes chosen uniformly rather than by their size, so that a library's small classes
/// (or a small source beside a large one, as HDM05's 11 classes of 9-36 clips beside Bandai-2's of
/// 175-444) weigh as much as its large ones: with classes weighted by size, a tree learnt on both
/// development sets ranked HDM05 0.032 mAP below one retrained on HDM05 alone; with classes chosen
/// uniformly, within 0.002 (bench/results/tuning.md, "Pairs").
pub fn balanced_pairs(
    motions: &[FeaturesView],
    labels: &[u32],
    members: &[usize],
    count: usize,
    rng: &mut Rng,
) -> Vec<Example> {
    let mut by_class: std::collections::BTreeMap<u32, Vec<usize>> = Default::default();
    for &m in members {
        by_class.entry(labels[m]).or_default().push(m);
    }
    let pairable: Vec<&Vec<usize>> = by_class.values().filter(|v| v.len() >= 2).collect();
    let classes: Vec<&Vec<usize>> = by_class.values().collect();
    let mut out = Vec::with_capacity(count);
    if members.len() < 2 {
        return out;
    }
    for k in 0..count {
        crate::interrupt::check();
        let (a, b, same) = if k % 2 == 0 && !pairable.is_empty() {
            // A same-class pair: a class with two members or more, two of its members.
            let class = pairable[rng.below(pairable.len())];
            let a = class[rng.below(class.len())];
            let mut b = class[rng.below(class.len())];
            while b == a {
                b = class[rng.below(class.len())];
            }
            (a, b, true)
        } else if by_class.len() >= 2 {
            // A different-class pair: two classes, a member of each.
            let ca = rng.below(classes.len());
            let mut cb = rng.below(classes.len());
            while cb == ca {
                cb = rng.below(classes.len());
            }
            let (a, b) = (
                classes[ca][rng.below(classes[ca].len())],
                classes[cb][rng.below(classes[cb].len())],
            );
            (a, b, false)
        } else {
            continue;
        };
        let d = all_joint_distances(&motions[a], &motions[b]);
        let mut distances = [0f32; 16];
        for (o, v) in distances.iter_mut().zip(d.iter()) {
            *o = *v as f32;
        }
        out.push(Example { distances, same });
    }
    out
}

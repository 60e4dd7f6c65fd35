//! Training and held-out pairs: balanced same-class / different-class pairs of labelled motions,
//! with the joint distances of each.

use super::rng::Rng;
use super::Example;
use crate::method::features_view::FeaturesView;
use crate::method::joint_distance::all_joint_distances;

/// Balanced pairs among `members` (indices into `motions`): half same-class, half different.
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
    let mut out = Vec::with_capacity(count);
    if members.len() < 2 {
        return out;
    }
    for k in 0..count {
        crate::interrupt::check();
        let (a, b, same) = if k % 2 == 0 && !pairable.is_empty() {
            // A same-class pair: a class weighted by its size, two of its members.
            let anchor = members[rng.below(members.len())];
            let class = by_class
                .get(&labels[anchor])
                .filter(|v| v.len() >= 2)
                .unwrap_or(pairable[rng.below(pairable.len())]);
            let a = class[rng.below(class.len())];
            let mut b = class[rng.below(class.len())];
            while b == a {
                b = class[rng.below(class.len())];
            }
            (a, b, true)
        } else if by_class.len() >= 2 {
            let a = members[rng.below(members.len())];
            let mut b = members[rng.below(members.len())];
            while labels[b] == labels[a] {
                b = members[rng.below(members.len())];
            }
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

//! A learnt tree: its nodes, the joint order it implies, and the joint weights of the all-joint
//! baseline.

use crate::method::coding::skeleton::{CODED_JOINT_COUNT, JOINT_NAMES};
use crate::method::distance::trajectory::CoordinateWeights;
use crate::method::parts::Part;

/// One node. A split node compares joint `joint` and goes to `similar` when `d_j <= threshold`,
/// else to `dissimilar`; a leaf has no joint. Every node keeps the training pairs that reached it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node {
    /// Coded joint slot (0..16), `None` for a leaf.
    pub joint: Option<usize>,
    pub threshold: f64,
    pub similar: u32,
    pub dissimilar: u32,
    pub pairs: u32,
    pub same_pairs: u32,
    /// For a leaf: whether the tree calls the pairs that reach it similar.
    pub accepted: bool,
    /// For a split: its information gain on the training pairs.
    pub gain: f64,
}

impl Node {
    /// Share of same-class training pairs that reached the node.
    pub fn share(&self) -> f64 {
        if self.pairs == 0 {
            0.0
        } else {
            self.same_pairs as f64 / self.pairs as f64
        }
    }

    pub fn is_leaf(&self) -> bool {
        self.joint.is_none()
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    /// Node 0 is the root; children come after their parent.
    pub nodes: Vec<Node>,
    /// How the re-ranking trajectory DTW weighs each coordinate (uniform for a model stored
    /// without them).
    pub coordinates: CoordinateWeights,
    /// The part of the body the model compares (its tree splits on the part's joints and its
    /// coordinate weights are zero elsewhere); `None` for the whole body.
    pub part: Option<Part>,
}

impl Model {
    /// A tree with uniform coordinate weights.
    pub fn new(nodes: Vec<Node>) -> Self {
        Model {
            nodes,
            coordinates: CoordinateWeights::UNIFORM,
            part: None,
        }
    }

    /// What a part without a tree of its own compares by: one leaf that accepts every pair, so
    /// every pair is ranked by the trajectory of the part's joints alone, uniformly weighted.
    pub fn untrained_part(part: Part) -> Self {
        let leaf = Node {
            joint: None,
            threshold: 0.0,
            similar: 0,
            dissimilar: 0,
            pairs: 0,
            same_pairs: 0,
            accepted: true,
            gain: 0.0,
        };
        Model {
            nodes: vec![leaf],
            coordinates: CoordinateWeights::within(&part.coordinates()),
            part: Some(part),
        }
    }

    pub fn leaves(&self) -> usize {
        self.nodes.iter().filter(|n| n.is_leaf()).count()
    }

    /// The leaf a pair with these joint distances reaches.
    pub fn leaf_of(&self, distances: &[f32; CODED_JOINT_COUNT]) -> usize {
        let mut at = 0usize;
        while let Some(j) = self.nodes[at].joint {
            let n = &self.nodes[at];
            at = if distances[j] as f64 <= n.threshold {
                n.similar
            } else {
                n.dissimilar
            } as usize;
        }
        at
    }

    /// Joint importance: the information gain of every split on the joint, weighted by the share
    /// of training pairs that reached it.
    pub fn importance(&self) -> [f64; CODED_JOINT_COUNT] {
        let total = self.nodes.first().map(|n| n.pairs.max(1)).unwrap_or(1) as f64;
        let mut w = [0.0; CODED_JOINT_COUNT];
        for n in &self.nodes {
            if let Some(j) = n.joint {
                w[j] += n.gain * n.pairs as f64 / total;
            }
        }
        w
    }

    /// Weights of the weighted all-joint baseline: importance plus a floor of 5% of the largest,
    /// so that a joint the tree never asks still counts a little (all-joint means all joints).
    pub fn joint_weights(&self) -> [f64; CODED_JOINT_COUNT] {
        let imp = self.importance();
        let top = imp.iter().cloned().fold(0.0, f64::max);
        let floor = if top > 0.0 { 0.05 * top } else { 1.0 };
        let mut w = imp;
        for (slot, v) in w.iter_mut().enumerate() {
            // A part's model weighs its own joints alone.
            *v = if self.part.is_none_or(|p| p.coded_bits() & (1 << slot) != 0) {
                *v + floor
            } else {
                0.0
            };
        }
        w
    }

    /// The joints by how much they decide similarity: in the order the tree first asks them
    /// (breadth first from the root), then the others by weight.
    pub fn joint_order(&self) -> Vec<usize> {
        let mut order = Vec::new();
        let mut queue = std::collections::VecDeque::from([0usize]);
        while let Some(at) = queue.pop_front() {
            let n = &self.nodes[at];
            if let Some(j) = n.joint {
                if !order.contains(&j) {
                    order.push(j);
                }
                queue.push_back(n.similar as usize);
                queue.push_back(n.dissimilar as usize);
            }
        }
        let w = self.joint_weights();
        // A part's model orders the part's joints alone.
        let inside = |j: &usize| self.part.is_none_or(|p| p.coded_bits() & (1 << j) != 0);
        let mut rest: Vec<usize> = (0..CODED_JOINT_COUNT)
            .filter(|j| !order.contains(j) && inside(j))
            .collect();
        rest.sort_by(|&a, &b| w[b].total_cmp(&w[a]).then(a.cmp(&b)));
        order.extend(rest);
        order
    }

    pub fn joint_order_names(&self) -> Vec<&'static str> {
        self.joint_order()
            .iter()
            .map(|&j| JOINT_NAMES[j + 1])
            .collect()
    }

    /// Graphviz text of the tree.
    pub fn to_dot(&self, title: &str) -> String {
        let mut out = format!(
            "digraph \"{}\" {{\n  node [fontname=\"Helvetica\"];\n",
            title.replace('"', "'")
        );
        for (i, n) in self.nodes.iter().enumerate() {
            match n.joint {
                Some(j) => {
                    out += &format!(
                        "  n{i} [shape=box, label=\"{}\\nd <= {:.3}?\\n{} pairs, {:.0}% same\"];\n",
                        JOINT_NAMES[j + 1],
                        n.threshold,
                        n.pairs,
                        100.0 * n.share()
                    );
                    out += &format!("  n{i} -> n{} [label=\"similar\"];\n", n.similar);
                    out += &format!(
                        "  n{i} -> n{} [label=\"dissimilar\", style=dashed];\n",
                        n.dissimilar
                    );
                }
                None => {
                    out += &format!(
                        "  n{i} [shape=ellipse, style=filled, fillcolor=\"{}\", label=\"{}\\n{} pairs, {:.0}% same\"];\n",
                        if n.accepted { "palegreen" } else { "mistyrose" },
                        if n.accepted { "similar" } else { "not similar" },
                        n.pairs,
                        100.0 * n.share()
                    );
                }
            }
        }
        out + "}\n"
    }

    /// Checks a tree read from rows: children in range and after their parent, leaves closed.
    pub fn check(&self) -> Result<(), String> {
        if self.nodes.is_empty() {
            return Err("the tree has no nodes".into());
        }
        for (i, n) in self.nodes.iter().enumerate() {
            if let Some(j) = n.joint {
                if j >= CODED_JOINT_COUNT {
                    return Err(format!("node {i} names joint slot {j}"));
                }
                for c in [n.similar, n.dissimilar] {
                    if c as usize <= i || c as usize >= self.nodes.len() {
                        return Err(format!("node {i} has child {c} out of order"));
                    }
                }
                if !n.threshold.is_finite() {
                    return Err(format!("node {i} has threshold {}", n.threshold));
                }
            }
        }
        if let Some(part) = self.part {
            if let Some(j) = self
                .nodes
                .iter()
                .filter_map(|n| n.joint)
                .find(|&j| part.coded_bits() & (1 << j) == 0)
            {
                return Err(format!(
                    "a model of part {} splits on joint {}, outside the part",
                    part.name(),
                    JOINT_NAMES[j + 1]
                ));
            }
            let inside = part.coordinates();
            if self
                .coordinates
                .weights()
                .iter()
                .zip(inside)
                .any(|(&w, inside)| w != 0 && !inside)
            {
                return Err(format!(
                    "a model of part {} weighs coordinates outside the part",
                    part.name()
                ));
            }
        }
        Ok(())
    }

    /// The model as a model of `part`, checked (see [`Model::check`]).
    pub fn with_part(mut self, part: Option<Part>) -> Result<Model, String> {
        self.part = part;
        self.check()?;
        Ok(self)
    }
}

/// One row of `motion.model_nodes` (without `model_id`): the one description of a stored node.
/// Training writes rows as JSON (`motion.store_model` fills the table's columns by these names)
/// and the model store reads `to_jsonb` of the table's rows back into it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NodeRow {
    pub node_id: u32,
    /// The joint a split compares, by name; `None` for a leaf.
    pub joint: Option<String>,
    pub threshold: Option<f64>,
    pub similar_child: Option<u32>,
    pub dissimilar_child: Option<u32>,
    pub same_class_share: f64,
    pub pairs: u32,
    pub same_class_pairs: u32,
    /// For a leaf: whether the tree calls the pairs reaching it similar.
    pub calls_similar: Option<bool>,
    /// For a split: its information gain.
    pub gain: Option<f64>,
}

impl Model {
    /// The tree as table rows, node 0 first.
    pub fn rows(&self) -> Vec<NodeRow> {
        self.nodes
            .iter()
            .enumerate()
            .map(|(i, n)| {
                let split = n.joint.is_some();
                NodeRow {
                    node_id: i as u32,
                    joint: n.joint.map(|j| JOINT_NAMES[j + 1].to_string()),
                    threshold: split.then_some(n.threshold),
                    similar_child: split.then_some(n.similar),
                    dissimilar_child: split.then_some(n.dissimilar),
                    same_class_share: n.share(),
                    pairs: n.pairs,
                    same_class_pairs: n.same_pairs,
                    calls_similar: (!split).then_some(n.accepted),
                    gain: split.then_some(n.gain),
                }
            })
            .collect()
    }

    /// The tree from table rows in node order, checked (see [`Model::check`]).
    pub fn from_rows(rows: &[NodeRow]) -> Result<Model, String> {
        let mut nodes = Vec::with_capacity(rows.len());
        for (i, row) in rows.iter().enumerate() {
            if row.node_id as usize != i {
                return Err(format!(
                    "node {} stands where node {i} was expected (ids run 0, 1, 2, ... from the root)",
                    row.node_id
                ));
            }
            let joint = match &row.joint {
                Some(name) => Some(crate::method::coding::skeleton::coded_joint(name).map_err(
                    |_| format!("node {i} names joint \"{}\"", crate::error::short(name)),
                )?),
                None => None,
            };
            nodes.push(Node {
                joint,
                threshold: row.threshold.unwrap_or(0.0),
                similar: row.similar_child.unwrap_or(0),
                dissimilar: row.dissimilar_child.unwrap_or(0),
                pairs: row.pairs,
                same_pairs: row.same_class_pairs,
                accepted: row.calls_similar.unwrap_or(false),
                gain: row.gain.unwrap_or(0.0),
            });
        }
        let model = Model::new(nodes);
        model.check()?;
        Ok(model)
    }
}

#[cfg(test)]
mod row_tests {
    use super::*;
    use crate::method::distance::trajectory::{COORDINATE_WEIGHT_TOTAL, MAX_COORDINATE_WEIGHT};

    #[test]
    fn a_tree_goes_through_its_rows_and_back_unchanged() {
        let leaf = |accepted, pairs, same| Node {
            joint: None,
            threshold: 0.0,
            similar: 0,
            dissimilar: 0,
            pairs,
            same_pairs: same,
            accepted,
            gain: 0.0,
        };
        let model = Model::new(vec![
            Node {
                joint: Some(4),
                threshold: 0.25,
                similar: 1,
                dissimilar: 2,
                gain: 0.4,
                ..leaf(false, 100, 50)
            },
            leaf(true, 60, 45),
            leaf(false, 40, 5),
        ]);
        let rows = model.rows();
        let json = serde_json::to_string(&rows).unwrap();
        let back: Vec<NodeRow> = serde_json::from_str(&json).unwrap();
        assert_eq!(Model::from_rows(&back).unwrap(), model);
        assert_eq!(rows[1].calls_similar, Some(true));
        assert_eq!(rows[0].threshold, Some(0.25));
        let mut shuffled = back.clone();
        shuffled.swap(1, 2);
        assert!(Model::from_rows(&shuffled).is_err());
        // As a part's model: a split inside the part stands, one outside it or weights outside
        // it do not; the joint order lists the part's joints alone.
        let legs = Part::named("legs").unwrap();
        let of_legs = Model {
            coordinates: CoordinateWeights::within(&legs.coordinates()),
            ..model.clone()
        }
        .with_part(Some(legs))
        .unwrap();
        assert_eq!(of_legs.joint_order().len(), 8);
        assert!(of_legs
            .joint_order()
            .iter()
            .all(|&j| legs.coded_bits() & (1 << j) != 0));
        let arms = Part::named("arms").unwrap();
        let e = of_legs.clone().with_part(Some(arms)).unwrap_err();
        assert!(e.contains("outside the part"), "{e}");
        assert!(
            model.clone().with_part(Some(legs)).is_err(),
            "uniform weights reach the arms"
        );
        let untrained = Model::untrained_part(arms);
        assert_eq!(untrained.clone().with_part(Some(arms)).unwrap(), untrained);
        let sum = |m: &Model| m.coordinates.weights().iter().sum::<i64>();
        assert_eq!(sum(&untrained), COORDINATE_WEIGHT_TOTAL as i64);
        // One joint's three coordinates cannot reach the total under the cap.
        let wrist = Model::untrained_part(Part::of_names(["rwrist"]).unwrap());
        assert_eq!(sum(&wrist), 3 * MAX_COORDINATE_WEIGHT as i64);
    }
}

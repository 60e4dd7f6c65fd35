//! The default models of the named parts: the trees CREATE EXTENSION (and ALTER EXTENSION UPDATE)
//! installs for each part of [`NAMED`], numbered -1, -2, ... in that order, so that a part's
//! queries are decided by a tree before any retrain. `tools/train_default_model.py` writes the
//! file; `motion.install_default_part_models()` reads it.

/// The models as a JSON list of `{model_id, part, source, params, tree}`, `tree` as
/// `motion.train_model` returns it.
pub const DEFAULT_PART_MODELS: &str = include_str!("../../../sql/install/default_part_models.json");

#[cfg(test)]
mod tests {
    use super::DEFAULT_PART_MODELS;
    use crate::method::distance::trajectory::CoordinateWeights;
    use crate::method::parts::{Part, NAMED};
    use crate::method::tree::model::{Model, NodeRow};

    #[test]
    fn every_named_part_has_a_default_model_numbered_by_its_place() {
        let models: Vec<serde_json::Value> = serde_json::from_str(DEFAULT_PART_MODELS).unwrap();
        assert_eq!(models.len(), NAMED.len());
        for (i, (m, (name, _))) in models.iter().zip(NAMED).enumerate() {
            assert_eq!(m["model_id"].as_i64(), Some(-(i as i64) - 1));
            assert_eq!(m["part"].as_str(), Some(name));
            let tree = &m["tree"];
            assert_eq!(tree["part"].as_str(), Some(name));
            // The tree reads back as a model of its part: splits and weights inside it alone.
            let rows: Vec<NodeRow> = serde_json::from_value(tree["nodes"].clone()).unwrap();
            let mut model = Model::from_rows(&rows).unwrap();
            let weights: Vec<i64> =
                serde_json::from_value(tree["coordinate_weights"].clone()).unwrap();
            model.coordinates = CoordinateWeights::new(&weights).unwrap();
            let model = model.with_part(Some(Part::named(name).unwrap())).unwrap();
            assert!(
                model.leaves() > 1,
                "part {name}: a tree, not the untrained leaf"
            );
        }
    }
}

//! The paper's method in plain Rust (no Postgres): `cargo test` covers all of it. Its rooms, in
//! the order a clip goes through them:
//!
//! - `coding`: from joint positions to space codes and their runs (docs/method.md, "Spatial
//!   transformation features", "Time properties");
//! - `value`: the `motion_features` value, its stored, text and zero-copy forms;
//! - `distance`: per-joint distances, the re-ranking trajectory DTW, and the cascade's score;
//! - `tree`: learning a model from labelled pairs: the joint-order tree and the coordinate weights
//!   its accepted pairs are ranked by;
//! - `fit`: how well a model ranks labelled motions (a retrain's check, `motion_model_fit`'s measure);
//! - `index`: the GiST keys, the bound they give, the page split;
//! - `parts`: the parts of the body a query may be restricted to;
//! - `tracked`: queries from three tracked points (the head and wrists alone);
//! - `segments`: long takes cut into windows.

pub mod coding;
pub mod distance;
pub mod fit;
pub mod index;
pub mod parts;
pub mod segments;
pub mod tracked;
pub mod tree;
pub mod value;

#[cfg(test)]
pub mod test_poses;
#[cfg(test)]
mod tests;

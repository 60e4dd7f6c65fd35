//! The paper's method in plain Rust (no Postgres): `cargo test` covers all of it.

pub mod augment;
pub mod body_frame;
pub mod cascade;
pub mod features;
pub mod features_text;
pub mod features_view;
pub mod format;
pub mod index_key;
pub mod joint_distance;
pub mod relations;
pub mod runs;
pub mod segments;
pub mod skeleton;
pub mod trajectory;
pub mod tree;

#[cfg(test)]
pub mod test_poses;
#[cfg(test)]
mod tests;

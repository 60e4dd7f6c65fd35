//! The paper's method in plain Rust (no Postgres): `cargo test` covers all of it.

pub mod body_frame;
pub mod features;
pub mod features_text;
pub mod relations;
pub mod runs;
pub mod skeleton;

#[cfg(test)]
pub mod test_poses;
#[cfg(test)]
mod tests;

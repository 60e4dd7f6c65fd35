//! pg_motion: content-based retrieval of 3D human motion capture inside PostgreSQL.
//!
//! - `method`: the paper's method (features, time properties), plain Rust.
//! - `postgres`: the thin pgrx layer (types, functions, error mapping), built with the `pg15`
//!   feature; without it the crate is plain Rust and `cargo test` needs no Postgres.

pub mod error;
pub mod import;
pub mod interrupt;
pub mod method;

#[cfg(feature = "pg15")]
mod postgres;

#[cfg(feature = "pg15")]
::pgrx::pg_module_magic!(name, version);

//! The pgrx layer: conversions between SQL values and the plain-Rust method, and error mapping.
//! Every function here is declared in hand-written SQL (`sql/`), so each `#[pg_extern]` carries
//! `sql = false`.

mod arrays;
mod errors;
mod functions;
mod gist;
mod import_functions;
mod model_store;
mod motion_features_type;
mod operator;
mod schema;
mod training;
mod trigger;

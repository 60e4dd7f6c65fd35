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

#[cfg(test)]
mod source_checks {
    /// Every SPI session the extension opens goes through `src/postgres/spi.rs`, which pins the
    /// search path of the queries run in it.
    #[test]
    fn only_the_spi_module_opens_spi_sessions() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/postgres");
        for entry in std::fs::read_dir(&dir).expect("src/postgres") {
            let path = entry.expect("an entry").path();
            if path.file_name().is_some_and(|n| n == "spi.rs") {
                continue;
            }
            let text = std::fs::read_to_string(&path).expect("a source file");
            for opener in ["Spi::", "SPI_connect"] {
                assert!(
                    !text.contains(opener),
                    "{} opens an SPI session ({opener}) outside spi.rs",
                    path.display()
                );
            }
        }
    }
}

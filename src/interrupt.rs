//! Cancellation of long loops. Plain Rust: the method and the importers call [`check`] in every
//! loop whose length the input decides; inside Postgres the pgrx layer installs a checker that
//! runs `CHECK_FOR_INTERRUPTS`, so `statement_timeout`, `pg_cancel_backend` and
//! `pg_terminate_backend` end the loop with the usual `ERROR` (or `FATAL`). Without a checker
//! (plain `cargo test`, the benchmarks) a check does nothing.

use std::sync::OnceLock;

static CHECKER: OnceLock<fn()> = OnceLock::new();

/// Installs the function every [`check`] calls; the first one installed stays.
pub fn install(checker: fn()) {
    let _ = CHECKER.set(checker);
}

/// Gives a pending cancel or timeout the chance to end the statement. Costs an atomic load and,
/// inside Postgres, a read of `InterruptPending`: cheap enough for every frame or pair.
#[inline]
pub fn check() {
    if let Some(checker) = CHECKER.get() {
        checker();
    }
}

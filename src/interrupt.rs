//! Cancellation of long loops. Plain Rust: the method and the importers call [`check`] in every
//! loop whose length the input decides; inside Postgres the pgrx layer installs a checker that
//! runs `CHECK_FOR_INTERRUPTS`, so `statement_timeout`, `pg_cancel_backend` and
//! `pg_terminate_backend` end the loop with the usual `ERROR` (or `FATAL`). Without a checker
//! (plain `cargo test`, the benchmarks) a check does nothing.

use std::sync::OnceLock;

static CHECKER: OnceLock<fn()> = OnceLock::new();
static PENDING: OnceLock<fn() -> bool> = OnceLock::new();

/// Installs the function every [`check`] calls, and the one [`pending`] asks; the first ones
/// installed stay.
pub fn install(checker: fn(), pending: fn() -> bool) {
    let _ = CHECKER.set(checker);
    let _ = PENDING.set(pending);
}

/// Whether a cancel or timeout is waiting, without acting on it: for code that cannot be left
/// by an error in the middle (a C parser's callback), which stops and then calls [`check`].
#[inline]
pub fn pending() -> bool {
    PENDING.get().is_some_and(|p| p())
}

/// Gives a pending cancel or timeout the chance to end the statement. Costs an atomic load and,
/// inside Postgres, a read of `InterruptPending`: cheap enough for every frame or pair.
#[inline]
pub fn check() {
    if let Some(checker) = CHECKER.get() {
        checker();
    }
}

/// Loop iterations between two checks in loops whose single step is tiny (a frame, a sample):
/// at 1,024 a check comes every 0.1-1 ms, far below the 100 ms a cancel may take.
pub const STRIDE: usize = 1024;

/// [`check`] on every `STRIDE`-th iteration `i`.
#[inline]
pub fn check_every(i: usize) {
    if i.is_multiple_of(STRIDE) {
        check();
    }
}

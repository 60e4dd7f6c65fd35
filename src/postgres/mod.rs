//! The pgrx layer: conversions between SQL values and the plain-Rust method, and error mapping.
//! Every function here is declared in hand-written SQL (`sql/`), so each `#[pg_extern]` carries
//! `sql = false`.

mod arrays;
mod errors;
mod feature_functions;
mod gist;
mod import_functions;
mod loader;
mod model_tables;
mod motion_features_type;
mod radius;
mod retrain;
mod rows;
mod schema;
mod search;
mod segments;
mod similarity;
mod spi;
mod trigger;

/// Runs when Postgres loads the library: long loops of the method and the importers check for
/// cancel requests and timeouts through `CHECK_FOR_INTERRUPTS`.
#[pgrx::pg_guard]
pub extern "C-unwind" fn _PG_init() {
    crate::interrupt::install(
        || {
            pgrx::check_for_interrupts!();
        },
        // SAFETY: InterruptPending is a sig_atomic_t the signal handlers set; reading it is what
        // CHECK_FOR_INTERRUPTS does first.
        || unsafe {
            std::ptr::read_volatile(std::ptr::addr_of!(pgrx::pg_sys::InterruptPending)) != 0
        },
    );
}

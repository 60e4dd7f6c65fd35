//! Every query the extension runs itself (through SPI), and the settings it runs them under.
//!
//! A query run inside a backend runs with that backend's rights, often a superuser's. Each query
//! here names every table, function, operator and type it uses with its schema, and it also runs
//! with `search_path` pinned to `pg_catalog, pg_temp` for its duration: a schema first on the
//! caller's path (the `"$user"` schema of the default path, which any role that may create
//! schemas can make for another role's name) then holds nothing that could stand in for what the
//! query calls. The settings live at a GUC nest level of their own, which is undone when the
//! closure returns, or by the abort of the (sub)transaction when it raises an error: the caller's
//! settings come back either way.
//!
//! This module is the only one that calls `Spi::` (a unit test keeps it so).

use std::ffi::CString;

use pgrx::prelude::*;
use pgrx::spi::{SpiClient, SpiResult};

/// The search path of every query the extension runs.
pub const PINNED_SEARCH_PATH: &str = "pg_catalog, pg_temp";

/// Runs `f` with the GUCs `settings` set (as by `SET LOCAL`, at a nest level of their own) and
/// `search_path` pinned; the previous values come back when `f` returns, or when an error ends
/// the (sub)transaction.
pub fn with_settings<R>(settings: &[(&str, &str)], f: impl FnOnce() -> R) -> R {
    let pairs: Vec<(CString, CString)> = std::iter::once(("search_path", PINNED_SEARCH_PATH))
        .chain(settings.iter().copied())
        .map(|(name, value)| {
            (
                CString::new(name).expect("a setting's name has no NUL"),
                CString::new(value).expect("a setting's value has no NUL"),
            )
        })
        .collect();
    // SAFETY: NewGUCNestLevel opens a level that AtEOXact_GUC closes below, or that the abort of
    // the current (sub)transaction closes when `f` raises; set_config_option copies the
    // NUL-terminated strings, and with elevel ERROR a refused value raises rather than returns.
    let level = unsafe {
        let level = pg_sys::NewGUCNestLevel();
        for (name, value) in &pairs {
            pg_sys::set_config_option(
                name.as_ptr(),
                value.as_ptr(),
                pg_sys::GucContext::PGC_USERSET,
                pg_sys::GucSource::PGC_S_SESSION,
                pg_sys::GucAction::GUC_ACTION_SAVE,
                true,
                pgrx::PgLogLevel::ERROR as i32,
                false,
            );
        }
        level
    };
    let result = f();
    // SAFETY: closes the level opened above and restores the settings as they were, as a
    // function's SET clauses are undone when it returns.
    unsafe { pg_sys::AtEOXact_GUC(true, level) };
    result
}

/// A read-only SPI session under the pinned search path.
pub fn read<R>(f: impl FnOnce(&SpiClient<'_>) -> SpiResult<R>) -> SpiResult<R> {
    read_with(&[], f)
}

/// A read-only SPI session under the pinned search path and `settings`.
pub fn read_with<R>(
    settings: &[(&str, &str)],
    f: impl FnOnce(&SpiClient<'_>) -> SpiResult<R>,
) -> SpiResult<R> {
    with_settings(settings, || Spi::connect(f))
}

/// An SPI session that may write, under the pinned search path (and `settings`).
pub fn write<R>(
    settings: &[(&str, &str)],
    f: impl FnOnce(&mut SpiClient<'_>) -> SpiResult<R>,
) -> SpiResult<R> {
    with_settings(settings, || Spi::connect_mut(f))
}

/// Runs `f` inside a plain SPI connection (for prepared plans run with `pg_sys::SPI_execute_plan`)
/// under the pinned search path and `settings`. An error inside `f` leaves the connection to the
/// (sub)transaction's abort, which closes it.
pub fn connected<R>(settings: &[(&str, &str)], f: impl FnOnce() -> R) -> R {
    with_settings(settings, || {
        // SAFETY: SPI_connect opens a connection that SPI_finish below closes; an error in between
        // is cleaned up by the abort that follows it.
        unsafe {
            if pg_sys::SPI_connect() != pg_sys::SPI_OK_CONNECT as i32 {
                pgrx::error!("SPI_connect failed");
            }
        }
        let result = f();
        // SAFETY: closes the connection opened above.
        unsafe { pg_sys::SPI_finish() };
        result
    })
}

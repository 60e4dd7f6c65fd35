//! `motion.load_files(...)`: the bulk loader's insert. A batch of mocap files arrives once, as
//! array arguments, and goes to the caller's table in one `INSERT ... SELECT` that parses them in
//! the server; when that fails, the same arguments are inserted file by file, each in a
//! subtransaction of its own, so that the good files load and each broken one is named with its
//! error. FBX and glTF files, which are binary, come as base64 text. The insert's plan is
//! prepared once per backend and table (parsing and planning it cost
//! as much as a tenth of a batch), and the arrays are handed to it as they came, never copied.

use std::cell::RefCell;
use std::ffi::{CStr, CString};

use pgrx::pg_sys::panic::CaughtError;
use pgrx::prelude::*;
use pgrx::{FromDatum, JsonB};
use serde_json::json;

use super::errors::raise;
use super::segments::{extension_schema, relation_name};
use crate::error::{ErrorKind, MotionError};

/// The function's arguments after `target`: names, labels, metas, shas, kinds, bodies,
/// skeletons (text[]), source frame rates (real[]); then the insert's own: the file to insert
/// alone (bigint, NULL for all) and the frame rate to resample to (real).
const ARRAYS: usize = 8;
const ARGS: usize = ARRAYS + 2;

/// Prepared inserts kept per backend: (target table, resampling?, plan).
const KEPT_PLANS: usize = 8;

thread_local! {
    static PLANS: RefCell<Vec<(pg_sys::Oid, bool, pg_sys::SPIPlanPtr)>> = const { RefCell::new(Vec::new()) };
}

/// The insert into `target` (qualified name) of the files the arguments hold.
fn statement(target: &str, extension: &str, resample: bool) -> String {
    let (fps, joints) = if resample {
        (
            "$10".to_string(),
            format!("{extension}.motion_resample((p.c).joints, (p.c).fps, $10)"),
        )
    } else {
        ("(p.c).fps".to_string(), "(p.c).joints".to_string())
    };
    // OFFSET 0 keeps the parsing subquery from being folded into the outer query, which would
    // parse each file once for every reference to its result.
    format!(
        "INSERT INTO {target} (name, label, meta, source_sha256, fps, joints) \
         SELECT p.name, p.label, p.meta::pg_catalog.jsonb, p.sha, {fps}, {joints} \
         FROM (SELECT s.name, s.label, s.meta, s.sha, \
                      CASE WHEN s.kind OPERATOR(pg_catalog.=) 'bvh' THEN {extension}.motion_joints_from_bvh(s.body) \
                           WHEN s.kind OPERATOR(pg_catalog.=) 'fbx' \
                                THEN {extension}.motion_joints_from_fbx(pg_catalog.decode(s.body, 'base64')) \
                           WHEN s.kind OPERATOR(pg_catalog.=) 'gltf' \
                                THEN {extension}.motion_joints_from_gltf(pg_catalog.decode(s.body, 'base64')) \
                           ELSE {extension}.motion_joints_from_amc(s.asf, s.body, s.source_fps) END AS c \
               FROM ROWS FROM (pg_catalog.unnest($1), pg_catalog.unnest($2), pg_catalog.unnest($3), \
                               pg_catalog.unnest($4), pg_catalog.unnest($5), pg_catalog.unnest($6), \
                               pg_catalog.unnest($7), pg_catalog.unnest($8)) \
                    WITH ORDINALITY AS s(name, label, meta, sha, kind, body, asf, source_fps, k) \
               WHERE $9 IS NULL OR s.k OPERATOR(pg_catalog.=) $9 \
               OFFSET 0) p \
         ON CONFLICT (source_sha256) DO NOTHING"
    )
}

/// The kept plan of the insert into `target`, prepared (under the pinned search path, inside the
/// caller's SPI connection) the first time.
///
/// # Safety
/// Must run inside an SPI connection.
unsafe fn plan(target: pg_sys::Oid, resample: bool, extension: &str) -> pg_sys::SPIPlanPtr {
    if let Some(plan) = PLANS.with(|p| {
        p.borrow()
            .iter()
            .find(|(t, r, _)| *t == target && *r == resample)
            .map(|(_, _, plan)| *plan)
    }) {
        return plan;
    }
    let sql = CString::new(statement(&relation_name(target), extension, resample))
        .expect("no NUL in the statement");
    let mut types = [pg_sys::TEXTARRAYOID; ARGS];
    types[ARRAYS - 1] = pg_sys::FLOAT4ARRAYOID;
    types[ARRAYS] = pg_sys::INT8OID;
    types[ARRAYS + 1] = pg_sys::FLOAT4OID;
    // SAFETY: inside an SPI connection (the caller's contract); SPI_prepare raises on a bad
    // statement, SPI_keepplan moves the plan out of the connection's memory so that it outlives
    // it; the plan cache revalidates it when the table changes.
    unsafe {
        let plan = pg_sys::SPI_prepare(sql.as_ptr(), ARGS as i32, types.as_mut_ptr());
        if plan.is_null() || pg_sys::SPI_keepplan(plan) != 0 {
            raise(MotionError::invalid(
                "motion.load_files: the insert cannot be prepared",
            ));
        }
        PLANS.with(|p| {
            let mut p = p.borrow_mut();
            if p.len() >= KEPT_PLANS {
                let (_, _, old) = p.remove(0);
                pg_sys::SPI_freeplan(old);
            }
            p.push((target, resample, plan));
        });
        plan
    }
}

/// Runs `plan` with `values` in a subtransaction of its own: the rows it inserted, or the error
/// that undid it (SQLSTATE and message). A cancel, a timeout or a fatal error is not caught.
///
/// # Safety
/// Must run inside an SPI connection; `values` and `nulls` hold the plan's `ARGS` arguments.
unsafe fn attempt(
    plan: pg_sys::SPIPlanPtr,
    values: &mut [pg_sys::Datum; ARGS],
    nulls: &[std::ffi::c_char; ARGS],
) -> Result<u64, (String, String)> {
    // SAFETY: the pattern of PL/pgSQL's exception blocks: the subtransaction begins in the
    // caller's memory context and resource owner, which come back after it is released or rolled
    // back; SPI_execute_plan runs inside the caller's SPI connection.
    unsafe {
        let context = pg_sys::CurrentMemoryContext;
        let owner = pg_sys::CurrentResourceOwner;
        pg_sys::BeginInternalSubTransaction(std::ptr::null());
        pg_sys::MemoryContextSwitchTo(context);
        let values_ptr = values.as_mut_ptr();
        let nulls_ptr = nulls.as_ptr();
        PgTryBuilder::new(move || {
            let rc = pg_sys::SPI_execute_plan(plan, values_ptr, nulls_ptr, false, 0);
            if rc != pg_sys::SPI_OK_INSERT as i32 {
                raise(MotionError::invalid(format!(
                    "motion.load_files: the insert returned SPI code {rc}"
                )));
            }
            let inserted = pg_sys::SPI_processed;
            pg_sys::ReleaseCurrentSubTransaction();
            pg_sys::MemoryContextSwitchTo(context);
            pg_sys::CurrentResourceOwner = owner;
            Ok(inserted)
        })
        .catch_others(move |caught| {
            let (code, message) = match &caught {
                CaughtError::PostgresError(r) | CaughtError::ErrorReport(r) => {
                    (r.sql_error_code(), r.message().to_string())
                }
                CaughtError::RustPanic { ereport, .. } => {
                    (ereport.sql_error_code(), ereport.message().to_string())
                }
            };
            if code == PgSqlErrorCode::ERRCODE_QUERY_CANCELED
                || code == PgSqlErrorCode::ERRCODE_ADMIN_SHUTDOWN
            {
                caught.rethrow();
            }
            pg_sys::RollbackAndReleaseCurrentSubTransaction();
            pg_sys::MemoryContextSwitchTo(context);
            pg_sys::CurrentResourceOwner = owner;
            let state = CStr::from_ptr(pg_sys::unpack_sql_state(code as i32))
                .to_string_lossy()
                .into_owned();
            Err((state, message))
        })
        .execute()
    }
}

/// `motion.load_files(target, names, labels, metas, shas, kinds, bodies, skeletons, source_fps,
/// target_fps)`: see sql/install/loader.sql.
#[pg_extern(sql = false)]
fn motion_load_files(fcinfo: pg_sys::FunctionCallInfo) -> JsonB {
    // SAFETY: Postgres passes a valid fcinfo with the arguments the SQL declaration has.
    let (args, function) = unsafe {
        let nargs = (*fcinfo).nargs as usize;
        (
            (*fcinfo).args.as_slice(nargs).to_vec(),
            (*(*fcinfo).flinfo).fn_oid,
        )
    };
    if args.len() != 1 + ARRAYS + 1 {
        raise(MotionError::invalid(
            "motion.load_files takes a table, eight arrays and a frame rate",
        ));
    }
    if args[0].isnull {
        raise(MotionError::new(
            ErrorKind::NullValue,
            "motion.load_files needs a target table",
        ));
    }
    let target = pg_sys::Oid::from(args[0].value.value() as u32);
    // SAFETY: argument 1 is a text[] (or NULL), read only for its length.
    let files = unsafe { Array::<&str>::from_datum(args[1].value, args[1].isnull) }
        .map_or(0, |names| names.len());
    let mut values = [pg_sys::Datum::from(0usize); ARGS];
    let mut nulls = [b' ' as std::ffi::c_char; ARGS];
    for i in 0..ARRAYS {
        values[i] = args[1 + i].value;
        nulls[i] = if args[1 + i].isnull { b'n' } else { b' ' } as std::ffi::c_char;
    }
    nulls[ARRAYS] = b'n' as std::ffi::c_char;
    let target_fps = args[1 + ARRAYS];
    values[ARRAYS + 1] = target_fps.value;
    nulls[ARRAYS + 1] = if target_fps.isnull { b'n' } else { b' ' } as std::ffi::c_char;
    let extension = extension_schema(function);
    let (loaded, failed) = super::spi::connected(&[], || {
        // SAFETY: inside the SPI connection `connected` opened; the arguments are the caller's
        // datums, valid for the call.
        unsafe {
            let plan = plan(target, !target_fps.isnull, &extension);
            match attempt(plan, &mut values, &nulls) {
                Ok(loaded) => (loaded, Vec::new()),
                Err(_) => {
                    let mut loaded = 0;
                    let mut failed = Vec::new();
                    for k in 1..=files {
                        crate::interrupt::check();
                        values[ARRAYS] = pg_sys::Datum::from(k as i64);
                        nulls[ARRAYS] = b' ' as std::ffi::c_char;
                        match attempt(plan, &mut values, &nulls) {
                            Ok(n) => loaded += n,
                            Err((state, message)) => failed.push(json!([k, state, message])),
                        }
                    }
                    (loaded, failed)
                }
            }
        }
    });
    JsonB(json!({ "loaded": loaded, "failed": failed }))
}

//! Reading models from their tables, and the per-backend cache.
//!
//! A backend keeps the models it has read, keyed by model id. A statement asks once which model
//! is active (one SPI query, so a retrain that has not committed is never seen and one that has
//! is seen whole), keyed by the statement's start, and each call site pins the answer in its
//! `fn_extra`: every row of one statement uses the same model, even while a retrain commits
//! beside it, and the index's bounds and the `<~>` that rechecks them use the same tree.

use std::cell::RefCell;
use std::rc::Rc;

use pgrx::prelude::*;
use pgrx::PgSqlErrorCode;

use super::errors::OrRaise;
use crate::method::skeleton::{coded_joint, CODED_JOINT_COUNT};
use crate::method::tree::{Model, Node};

/// A model as the operator uses it.
pub struct LoadedModel {
    pub id: i32,
    pub model: Model,
    pub weights: [f64; CODED_JOINT_COUNT],
}

thread_local! {
    static CACHE: RefCell<Vec<Rc<LoadedModel>>> = const { RefCell::new(Vec::new()) };
}

/// Models kept per backend (the active one and a few recent ones).
const CACHE_SIZE: usize = 4;

fn error(code: PgSqlErrorCode, message: String, hint: &str) -> ! {
    pgrx::pg_sys::panic::ErrorReport::new(code, message, "pg_motion")
        .set_hint(hint)
        .report(PgLogLevel::ERROR);
    unreachable!()
}

fn spi_error(e: pgrx::spi::SpiError) -> ! {
    error(
        PgSqlErrorCode::ERRCODE_INTERNAL_ERROR,
        format!("reading the model tables failed: {e}"),
        "",
    )
}

/// The id of the active model, under the current snapshot.
fn active_model_id() -> i32 {
    let id: Option<i32> = Spi::connect(|client| {
        let rows = client.select(
            "SELECT model_id FROM motion.models WHERE is_active",
            Some(1),
            &[],
        )?;
        let mut id = None;
        for row in rows {
            id = row.get::<i32>(1)?;
        }
        Ok::<_, pgrx::spi::SpiError>(id)
    })
    .unwrap_or_else(|e| spi_error(e));
    id.unwrap_or_else(|| {
        error(
            PgSqlErrorCode::ERRCODE_OBJECT_NOT_IN_PREREQUISITE_STATE,
            "pg_motion has no active model".into(),
            "Train one with CALL motion_retrain('table', 'features', 'label'), or activate one: UPDATE motion.models SET is_active = (model_id = N).",
        )
    })
}

fn read_model(id: i32) -> LoadedModel {
    let (nodes, weights) = Spi::connect(|client| {
        let args = [id.into()];
        let mut weights = None;
        for row in client.select("SELECT joint_weights FROM motion.models WHERE model_id = $1", Some(1), &args)? {
            weights = row.get::<Vec<f64>>(1)?;
        }
        let mut nodes = Vec::new();
        let rows = client.select(
            "SELECT node_id, joint, threshold, similar_child, dissimilar_child, pairs, same_class_pairs, \
             coalesce(calls_similar, false), coalesce(gain, 0) \
             FROM motion.model_nodes WHERE model_id = $1 ORDER BY node_id",
            None,
            &args,
        )?;
        for row in rows {
            let node_id: i32 = row.get(1)?.unwrap_or(-1);
            let joint: Option<String> = row.get(2)?;
            let joint = joint.map(|name| coded_joint(&name).or_raise());
            if node_id != nodes.len() as i32 {
                error(
                    PgSqlErrorCode::ERRCODE_DATA_CORRUPTED,
                    format!("model {id} has node {node_id} where node {} was expected", nodes.len()),
                    "Node ids must run 0, 1, 2, ... with the root at 0.",
                );
            }
            nodes.push(Node {
                joint,
                threshold: row.get::<f64>(3)?.unwrap_or(0.0),
                similar: row.get::<i32>(4)?.unwrap_or(0) as u32,
                dissimilar: row.get::<i32>(5)?.unwrap_or(0) as u32,
                pairs: row.get::<i32>(6)?.unwrap_or(0) as u32,
                same_pairs: row.get::<i32>(7)?.unwrap_or(0) as u32,
                accepted: row.get::<bool>(8)?.unwrap_or(false),
                gain: row.get::<f64>(9)?.unwrap_or(0.0),
            });
        }
        Ok::<_, pgrx::spi::SpiError>((nodes, weights))
    })
    .unwrap_or_else(|e| spi_error(e));
    let model = Model::new(nodes);
    if let Err(why) = model.check() {
        error(
            PgSqlErrorCode::ERRCODE_DATA_CORRUPTED,
            format!("model {id} is not a valid tree: {why}"),
            "",
        );
    }
    let weights = match weights {
        Some(w) if w.len() == CODED_JOINT_COUNT => {
            let mut out = [0.0; CODED_JOINT_COUNT];
            out.copy_from_slice(&w);
            out
        }
        _ => model.joint_weights(),
    };
    LoadedModel { id, model, weights }
}

/// A model by id, from the cache or the tables.
pub fn model_by_id(id: i32) -> Rc<LoadedModel> {
    if let Some(m) = CACHE.with(|c| c.borrow().iter().find(|m| m.id == id).cloned()) {
        return m;
    }
    let exists = Spi::connect(|client| {
        let rows = client.select(
            "SELECT 1 FROM motion.models WHERE model_id = $1",
            Some(1),
            &[id.into()],
        )?;
        Ok::<_, pgrx::spi::SpiError>(!rows.is_empty())
    })
    .unwrap_or_else(|e| spi_error(e));
    if !exists {
        error(
            PgSqlErrorCode::ERRCODE_UNDEFINED_OBJECT,
            format!("pg_motion has no model {id}"),
            "The models are in motion.models.",
        );
    }
    let loaded = Rc::new(read_model(id));
    CACHE.with(|c| {
        let mut c = c.borrow_mut();
        c.insert(0, loaded.clone());
        c.truncate(CACHE_SIZE);
    });
    loaded
}

thread_local! {
    /// The model the current statement chose: (statement start, transaction start, model id).
    static STATEMENT_CHOICE: std::cell::Cell<(i64, i64, i32)> = const { std::cell::Cell::new((0, 0, 0)) };
}

/// The model of the statement now running: asked once per statement (keyed by the statement's
/// and the transaction's start), so every call site of one statement agrees, the GiST distance
/// function and the `<~>` it rechecks with included.
fn statement_choice() -> i32 {
    // SAFETY: plain reads of the backend's transaction state.
    let now = unsafe {
        (
            pg_sys::GetCurrentStatementStartTimestamp(),
            pg_sys::GetCurrentTransactionStartTimestamp(),
        )
    };
    let (statement, transaction, id) = STATEMENT_CHOICE.with(|c| c.get());
    if id != 0 && (statement, transaction) == now {
        return id;
    }
    let id = active_model_id();
    STATEMENT_CHOICE.with(|c| c.set((now.0, now.1, id)));
    id
}

/// The model this call site uses: the statement's choice, pinned in the call site's `fn_extra`
/// for as long as the expression lives (a cursor fetched in several steps keeps its model).
pub fn statement_model(fcinfo: pg_sys::FunctionCallInfo) -> Rc<LoadedModel> {
    // SAFETY: Postgres passes a valid fcinfo whose flinfo lives for the statement; fn_extra is
    // ours to use, allocated in fn_mcxt so it goes with the statement.
    unsafe {
        let flinfo = (*fcinfo).flinfo;
        if !flinfo.is_null() && !(*flinfo).fn_extra.is_null() {
            let id = *((*flinfo).fn_extra as *const i32);
            return model_by_id(id);
        }
        let model = model_by_id(statement_choice());
        if !flinfo.is_null() {
            let slot = pg_sys::MemoryContextAlloc((*flinfo).fn_mcxt, std::mem::size_of::<i32>())
                as *mut i32;
            *slot = model.id;
            (*flinfo).fn_extra = slot as *mut std::ffi::c_void;
        }
        model
    }
}

//! Reading models from their tables, and the per-backend cache.
//!
//! A backend keeps the models it has read, keyed by what changes with every model written: its
//! id, when it was trained and the table it lives in (so a model of a dropped and recreated
//! extension, or of a restored database, is never mistaken for another with the same id).
//! A statement asks once which model is active (one SPI query under its snapshot, so a retrain
//! that has not committed is never seen and one that has is seen whole), and each call site keeps
//! the answer in its `fn_extra` for as long as the snapshot it runs under stays the same: every
//! row of one statement uses the same model, the index's bounds and the `<~>` that rechecks them
//! agree, a cursor keeps its model from fetch to fetch, and inside a procedure or DO block the
//! next statement after a retrain (a new snapshot, or a new command id) sees the new model.
//!
//! Each part of the body has its own active model (`motion.models.part`); a part with none
//! compares by an untrained model of its joints (`Model::untrained_part`), kept in the same cache
//! under a key no stored model has.
//!
//! In a Citus cluster the model tables are reference tables (`CALL motion_scale_out()`): every
//! node holds a copy of their one shard, written together by each retrain. `<~>` then runs inside
//! queries on shards, where Citus refuses to start another distributed query, so a node reads its
//! own copies of the shards ([`ModelTables`]); a cluster whose model tables are still each node's
//! own is refused, since its nodes would rank with different models.

use std::cell::RefCell;
use std::rc::Rc;

use pgrx::prelude::*;
use pgrx::JsonB;

use super::errors::raise;
use crate::error::{ErrorKind, MotionError};
use crate::method::coding::skeleton::CODED_JOINT_COUNT;
use crate::method::distance::trajectory::CoordinateWeights;
use crate::method::parts::Part;
use crate::method::tree::model::NodeRow;
use crate::method::tree::Model;

/// A model as the operator uses it.
pub struct LoadedModel {
    /// Its `model_id`; `None` for a part's untrained model.
    pub id: Option<i32>,
    pub key: ModelKey,
    pub model: Model,
    pub weights: [f64; CODED_JOINT_COUNT],
}

thread_local! {
    static CACHE: RefCell<Vec<Rc<LoadedModel>>> = const { RefCell::new(Vec::new()) };
}

/// What identifies a stored model: its id, its training time (microseconds since 2000) and the
/// OID of the table that holds it. A part's untrained model has table 0 and the part's bits as
/// its id.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct ModelKey {
    pub id: i32,
    pub trained: i64,
    pub table: u32,
}

/// Models kept per backend: the whole body's and each named part's active one, with room for a
/// few recent ones (a model is a few kilobytes), so that a statement comparing every part never
/// reads a model twice.
const CACHE_SIZE: usize = 16;

fn error(kind: ErrorKind, message: String, hint: &str) -> ! {
    let error = MotionError::new(kind, message);
    raise(if hint.is_empty() {
        error
    } else {
        error.with_hint(hint)
    })
}

fn spi_error(e: pgrx::spi::SpiError) -> ! {
    error(
        ErrorKind::Corrupted,
        format!("the model tables cannot be read: {e}"),
        "motion.models and motion.model_nodes must keep the columns pg_motion made.",
    )
}

const KEY_COLUMNS: &str = "model_id, created_at, tableoid";

/// The relations this node reads the models from (already quoted, schema-qualified).
struct ModelTables {
    models: String,
    nodes: String,
}

/// Which model tables this node reads: `motion.models` and `motion.model_nodes`, or in a Citus
/// cluster this node's copies of their reference-table shards. Asked once a statement (one
/// catalog lookup without Citus, one SPI query with it).
fn model_tables() -> ModelTables {
    let plain = || ModelTables {
        models: "motion.models".into(),
        nodes: "motion.model_nodes".into(),
    };
    // SAFETY: get_extension_oid reads pg_extension under the current snapshot; with missing_ok it
    // returns InvalidOid instead of raising.
    let citus = unsafe { pg_sys::get_extension_oid(c"citus".as_ptr(), true) };
    if citus == pg_sys::InvalidOid {
        return plain();
    }
    // Workers in the cluster; whether both model tables are reference tables; and, for each, the
    // name of this node's copy of its shard (NULL when this node holds none).
    const QUERY: &str = "WITH t AS ( \
          SELECT t.name, pg_catalog.format('motion.%I', t.name OPERATOR(pg_catalog.||) '_' \
                     OPERATOR(pg_catalog.||) s.shardid::pg_catalog.text) AS shard \
          FROM (VALUES ('models'), ('model_nodes')) t(name) \
          JOIN pg_catalog.pg_dist_partition p \
            ON p.logicalrelid OPERATOR(pg_catalog.=) pg_catalog.to_regclass('motion.' OPERATOR(pg_catalog.||) t.name) \
           AND p.partmethod OPERATOR(pg_catalog.=) 'n' AND p.repmodel OPERATOR(pg_catalog.=) 't' \
          JOIN pg_catalog.pg_dist_shard s ON s.logicalrelid OPERATOR(pg_catalog.=) p.logicalrelid) \
        SELECT (SELECT pg_catalog.count(*) FROM pg_catalog.pg_dist_node n \
                WHERE n.noderole OPERATOR(pg_catalog.=) 'primary' AND n.groupid OPERATOR(pg_catalog.<>) 0), \
               (SELECT pg_catalog.count(*) FROM t) OPERATOR(pg_catalog.=) 2, \
               (SELECT t.shard FROM t WHERE t.name OPERATOR(pg_catalog.=) 'models' \
                  AND pg_catalog.to_regclass(t.shard) IS NOT NULL), \
               (SELECT t.shard FROM t WHERE t.name OPERATOR(pg_catalog.=) 'model_nodes' \
                  AND pg_catalog.to_regclass(t.shard) IS NOT NULL)";
    let (workers, shared, models, nodes) = super::spi::read(|client| {
        let row = client.select(QUERY, Some(1), &[])?.first();
        Ok::<_, pgrx::spi::SpiError>((
            row.get::<i64>(1)?.unwrap_or(0),
            row.get::<bool>(2)?.unwrap_or(false),
            row.get::<String>(3)?,
            row.get::<String>(4)?,
        ))
    })
    .unwrap_or_else(|e| spi_error(e));
    match (shared, models, nodes) {
        (true, Some(models), Some(nodes)) => ModelTables { models, nodes },
        (false, _, _) if workers > 0 => error(
            ErrorKind::NotReady,
            "pg_motion's model tables are not shared by the nodes of this Citus cluster".into(),
            "Each node would rank with its own model. Run CALL motion_scale_out() once on the coordinator: it makes motion.models and motion.model_nodes reference tables, so that every node has the same models and every retrain reaches all of them.",
        ),
        // One server with Citus installed, or a node without a copy of the shards (it reads them
        // through Citus, as any query would).
        _ => plain(),
    }
}

fn key_of(row: &pgrx::spi::SpiHeapTupleData<'_>) -> Result<Option<ModelKey>, pgrx::spi::SpiError> {
    let trained = row.get::<pgrx::datum::TimestampWithTimeZone>(2)?;
    Ok(
        match (row.get::<i32>(1)?, trained, row.get::<pg_sys::Oid>(3)?) {
            (Some(id), Some(trained), Some(table)) => Some(ModelKey {
                id,
                trained: pg_sys::TimestampTz::from(trained),
                table: table.to_u32(),
            }),
            _ => None,
        },
    )
}

/// The key of the model `condition` picks (a `WHERE` clause over motion.models), if any.
fn model_key_where(
    tables: &ModelTables,
    condition: &str,
    args: &[pgrx::datum::DatumWithOid],
) -> Option<ModelKey> {
    super::spi::read(|client| {
        let rows = client.select(
            &format!(
                "SELECT {KEY_COLUMNS} FROM {} WHERE {condition}",
                tables.models
            ),
            Some(1),
            args,
        )?;
        let mut key = None;
        for row in rows {
            key = key_of(&row)?;
        }
        Ok::<_, pgrx::spi::SpiError>(key)
    })
    .unwrap_or_else(|e| spi_error(e))
}

/// The key of the active model of `part` (`None`: the whole body), under the current snapshot;
/// a part without one has its untrained model's key.
fn active_model_key(part: Option<Part>) -> ModelKey {
    // A tracked query has no codes for a tree to split on: it always ranks by its trajectory.
    if let Some(part) = part.filter(|p| p.is_tracked()) {
        return ModelKey {
            id: part.bits() as i32,
            trained: 0,
            table: 0,
        };
    }
    let name = part.map(Part::name);
    let key = model_key_where(
        &model_tables(),
        "is_active AND (part OPERATOR(pg_catalog.=) $1 OR (part IS NULL AND $1 IS NULL))",
        &[name.clone().into()],
    );
    match (key, part) {
        (Some(key), _) => key,
        (None, Some(part)) => ModelKey {
            id: part.bits() as i32,
            trained: 0,
            table: 0,
        },
        (None, None) => error(
            ErrorKind::NotReady,
            "pg_motion has no active model".into(),
            "Train one with CALL motion_retrain('table', 'features', 'label'), or activate one: SELECT motion.activate_model(N).",
        ),
    }
}

/// The joint weights of the all-joint baseline for `model`: its tree's, zero outside its part.
fn joint_weights(
    model: &crate::method::tree::Model,
    stored: Option<Vec<f64>>,
) -> [f64; CODED_JOINT_COUNT] {
    let mut out = match stored {
        Some(w) if w.len() == CODED_JOINT_COUNT => {
            let mut out = [0.0; CODED_JOINT_COUNT];
            out.copy_from_slice(&w);
            out
        }
        _ => model.joint_weights(),
    };
    // A part's model stores its tree's weights (`Model::joint_weights`), zero outside the part
    // already; masked again so that a row edited by hand cannot weigh other joints.
    if let Some(part) = model.part {
        for (slot, w) in out.iter_mut().enumerate() {
            if part.coded_bits() & (1 << slot) == 0 {
                *w = 0.0;
            }
        }
    }
    out
}

fn read_model(key: ModelKey) -> LoadedModel {
    if key.table == 0 {
        let part = Part::from_bits(key.id as u32).expect("an untrained model's key holds its part");
        let model = crate::method::tree::Model::untrained_part(part);
        return LoadedModel {
            id: None,
            key,
            weights: joint_weights(&model, None),
            model,
        };
    }
    let id = key.id;
    let tables = model_tables();
    let (rows, weights, coordinates, part) = super::spi::read(|client| {
        let args = [id.into()];
        let (mut weights, mut coordinates, mut part) = (None, None, None);
        for row in client.select(
            &format!(
                "SELECT m.joint_weights, m.coordinate_weights, m.part FROM {} m WHERE m.model_id OPERATOR(pg_catalog.=) $1",
                tables.models
            ),
            Some(1),
            &args,
        )? {
            weights = row.get::<Vec<f64>>(1)?;
            coordinates = row.get::<Vec<Option<i16>>>(2)?;
            part = row.get::<String>(3)?;
        }
        let mut rows = Vec::new();
        for row in client.select(
            &format!(
                "SELECT pg_catalog.to_jsonb(n) FROM {} n WHERE n.model_id OPERATOR(pg_catalog.=) $1 ORDER BY n.node_id",
                tables.nodes
            ),
            None,
            &args,
        )? {
            if let Some(JsonB(value)) = row.get::<JsonB>(1)? {
                rows.push(serde_json::from_value::<NodeRow>(value).unwrap_or_else(|e| {
                    error(
                        ErrorKind::Corrupted,
                        format!("model {id} has a node row that does not read: {e}"),
                        "",
                    )
                }));
            }
        }
        Ok::<_, pgrx::spi::SpiError>((rows, weights, coordinates, part))
    })
    .unwrap_or_else(|e| spi_error(e));
    let mut model = Model::from_rows(&rows).unwrap_or_else(|why| {
        error(
            ErrorKind::Corrupted,
            format!("model {id} is not a valid tree: {why}"),
            "",
        )
    });
    // A model stored without coordinate weights (trained before they were learnt) keeps the
    // uniform ones it was trained with.
    if let Some(coordinates) = coordinates {
        let weights: Vec<i64> = coordinates
            .iter()
            .map(|w| w.map_or(-1, i64::from))
            .collect();
        model.coordinates = CoordinateWeights::new(&weights).unwrap_or_else(|why| {
            error(
                ErrorKind::Corrupted,
                format!("model {id} has coordinate weights that do not hold: {why}"),
                "motion.models.coordinate_weights holds what a retrain learnt, or NULL for uniform weights.",
            )
        });
    }
    let part = part.map(|name| {
        Part::parse(&name).unwrap_or_else(|e| {
            error(
                ErrorKind::Corrupted,
                format!(
                    "model {id} is of part \"{}\", which does not read: {}",
                    crate::error::short(&name),
                    e.message
                ),
                "",
            )
        })
    });
    let model = model.with_part(part).unwrap_or_else(|why| {
        error(
            ErrorKind::Corrupted,
            format!("model {id} is not a valid model of its part: {why}"),
            "",
        )
    });
    let weights = joint_weights(&model, weights);
    LoadedModel {
        id: Some(id),
        key,
        model,
        weights,
    }
}

/// A model from the cache, or read from the tables and cached.
fn model_by_key(key: ModelKey) -> Rc<LoadedModel> {
    if let Some(m) = CACHE.with(|c| c.borrow().iter().find(|m| m.key == key).cloned()) {
        return m;
    }
    let loaded = Rc::new(read_model(key));
    CACHE.with(|c| {
        let mut c = c.borrow_mut();
        c.insert(0, loaded.clone());
        c.truncate(CACHE_SIZE);
    });
    loaded
}

/// A model by id, as stored now.
pub fn model_by_id(id: i32) -> Rc<LoadedModel> {
    let key = model_key_where(
        &model_tables(),
        "model_id OPERATOR(pg_catalog.=) $1",
        &[id.into()],
    );
    match key {
        Some(key) => model_by_key(key),
        None => error(
            ErrorKind::UndefinedObject,
            format!("pg_motion has no model {id}"),
            "The models are in motion.models.",
        ),
    }
}

/// What identifies the statement now running: the snapshot it reads under (its horizon and
/// command id) and the transaction. Every row of one statement shares it, parallel workers
/// included; a procedure's next statement after a write has another.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct StatementKey {
    xmin: u32,
    xmax: u32,
    curcid: u32,
    transaction_start: i64,
}

fn statement_key() -> Option<StatementKey> {
    // SAFETY: GetActiveSnapshot is only called when a snapshot is active, and returns a pointer
    // to it that stays valid while we read three fields.
    unsafe {
        if !pg_sys::ActiveSnapshotSet() {
            return None;
        }
        let snapshot = pg_sys::GetActiveSnapshot();
        Some(StatementKey {
            xmin: (*snapshot).xmin.into_inner(),
            xmax: (*snapshot).xmax.into_inner(),
            curcid: (*snapshot).curcid,
            transaction_start: pg_sys::GetCurrentTransactionStartTimestamp(),
        })
    }
}

/// A statement, and the model it chose for each part it compared (`None`: the whole body).
type StatementChoice = (Option<StatementKey>, Vec<(Option<Part>, ModelKey)>);

thread_local! {
    /// The models the last statement chose, by part, so that every call site of one statement
    /// asks once for each part it compares.
    static STATEMENT_CHOICE: RefCell<StatementChoice> = const { RefCell::new((None, Vec::new())) };
}

/// The key of `part`'s active model as the statement with `key` sees it, asked once per
/// statement and part.
fn statement_choice(key: Option<StatementKey>, part: Option<Part>) -> ModelKey {
    if let Some(key) = key {
        let known = STATEMENT_CHOICE.with(|c| {
            let c = c.borrow();
            (c.0 == Some(key))
                .then(|| c.1.iter().find(|(p, _)| *p == part).map(|(_, m)| *m))
                .flatten()
        });
        if let Some(model) = known {
            return model;
        }
    }
    let model = active_model_key(part);
    if let Some(key) = key {
        STATEMENT_CHOICE.with(|c| {
            let mut c = c.borrow_mut();
            // Bounded: a statement comparing more than CACHE_SIZE parts starts the list anew.
            if c.0 != Some(key) || c.1.len() >= CACHE_SIZE {
                *c = (Some(key), Vec::new());
            }
            c.1.push((part, model));
        });
    }
    model
}

/// The model the running statement ranks `part` with, as `<~>` (`statement_model`) chooses it:
/// the index's bounds weigh by its coordinate weights and follow its tree, as the `<~>` that
/// rechecks them does.
pub fn statement_ranking_model(part: Option<Part>) -> Rc<LoadedModel> {
    model_by_key(statement_choice(statement_key(), part))
}

/// What a call site keeps in its `fn_extra`.
#[derive(Clone, Copy)]
struct CallSiteChoice {
    statement: StatementKey,
    part: Option<Part>,
    model: ModelKey,
}

/// The model this call site compares `part` with (`None`: the whole body): the statement's
/// choice, kept in the call site's `fn_extra` while the statement key and the part stay the same.
pub fn statement_model(fcinfo: pg_sys::FunctionCallInfo, part: Option<Part>) -> Rc<LoadedModel> {
    let key = statement_key();
    // SAFETY: Postgres passes a valid fcinfo whose flinfo (when set) lives as long as the
    // expression; fn_extra is ours, and we only ever store a CallSiteChoice there, allocated in
    // fn_mcxt so that it goes with the expression.
    unsafe {
        let flinfo = (*fcinfo).flinfo;
        if flinfo.is_null() {
            return model_by_key(statement_choice(key, part));
        }
        let slot = (*flinfo).fn_extra as *mut CallSiteChoice;
        if let (false, Some(key)) = (slot.is_null(), key) {
            if (*slot).statement == key && (*slot).part == part {
                return model_by_key((*slot).model);
            }
        }
        let model = model_by_key(statement_choice(key, part));
        if let Some(key) = key {
            let slot = if slot.is_null() {
                let fresh = pg_sys::MemoryContextAlloc(
                    (*flinfo).fn_mcxt,
                    std::mem::size_of::<CallSiteChoice>(),
                ) as *mut CallSiteChoice;
                (*flinfo).fn_extra = fresh as *mut std::ffi::c_void;
                fresh
            } else {
                slot
            };
            slot.write(CallSiteChoice {
                statement: key,
                part,
                model: model.key,
            });
        }
        model
    }
}

//! Long takes: `motion_segments(...)`, a take's searchable pieces row by row (the take is coded
//! once, each row's features are made when Postgres asks for the row), and
//! `motion_segments_trigger(...)`, which keeps a segments table in step with a takes table.

use std::ffi::{CStr, CString};

use pgrx::iter::TableIterator;
use pgrx::prelude::*;

use super::errors::{raise, OrRaise};
use super::feature_functions::{double_joints, real_arg, real_joints};
use super::rows::{base_type, mismatch, same_varlena, Column, Row, TriggerRows};
use crate::error::{short, ErrorKind, MotionError};
use crate::limits::Recorded;
use crate::method::segments::{Segments, WindowParams};
use crate::method::value::params::FeatureParams;

/// NULL joints or fps give no rows; a NULL ladder parameter (the SQL default) takes
/// `WindowParams::default()`'s value.
#[pg_extern(sql = false)]
fn motion_segments(
    joints: Option<Array<'_, f32>>,
    fps: Option<f32>,
    shortest_seconds: Option<f32>,
    longest_seconds: Option<f32>,
    step: Option<f32>,
    hop: Option<f32>,
) -> TableIterator<
    'static,
    (
        name!(start_frame, i32),
        name!(end_frame, i32),
        name!(features, Vec<u8>),
    ),
> {
    let ladder = ladder([shortest_seconds, longest_seconds, step, hop]);
    let (Some(joints), Some(fps)) = (joints, fps) else {
        return TableIterator::new(Vec::new());
    };
    segment_rows(real_joints(joints, Recorded::Take).0, fps, ladder)
}

/// `motion_segments` for `double precision` arguments, converted to `real` as Postgres' cast
/// converts them (the conversion checks for interrupts: a take may hold 51 million numbers).
#[pg_extern(sql = false)]
fn motion_segments_double(
    joints: Option<Array<'_, f64>>,
    fps: Option<f64>,
    shortest_seconds: Option<f64>,
    longest_seconds: Option<f64>,
    step: Option<f64>,
    hop: Option<f64>,
) -> TableIterator<
    'static,
    (
        name!(start_frame, i32),
        name!(end_frame, i32),
        name!(features, Vec<u8>),
    ),
> {
    let ladder = ladder([
        real_arg(shortest_seconds, "shortest_seconds"),
        real_arg(longest_seconds, "longest_seconds"),
        real_arg(step, "step"),
        real_arg(hop, "hop"),
    ]);
    let fps = real_arg(fps, "fps");
    let (Some(joints), Some(fps)) = (joints, fps) else {
        return TableIterator::new(Vec::new());
    };
    segment_rows(double_joints(joints, Recorded::Take).0, fps, ladder)
}

/// The ladder from its four optional parameters (shortest, longest, step, hop).
fn ladder([shortest, longest, step, hop]: [Option<f32>; 4]) -> WindowParams {
    let d = WindowParams::default();
    WindowParams {
        shortest: shortest.unwrap_or(d.shortest),
        longest: longest.unwrap_or(d.longest),
        step: step.unwrap_or(d.step),
        hop: hop.unwrap_or(d.hop),
    }
}

fn segment_rows(
    values: Vec<f32>,
    fps: f32,
    ladder: WindowParams,
) -> TableIterator<
    'static,
    (
        name!(start_frame, i32),
        name!(end_frame, i32),
        name!(features, Vec<u8>),
    ),
> {
    let segments = Segments::new(values, fps, FeatureParams::default(), ladder).or_raise();
    TableIterator::new(
        segments.map(|(window, bytes)| (window.start as i32, window.end as i32, bytes)),
    )
}

const TRIGGER: &str = "motion_segments_trigger";
const USAGE: &str = "Use it as: CREATE TRIGGER ... AFTER INSERT OR UPDATE OR DELETE ON takes FOR EACH ROW EXECUTE FUNCTION motion_segments_trigger('segments table', 'take id column', 'joints column', 'fps column' [, shortest_seconds, longest_seconds, step, hop])";

/// A NUL-free C string of `text` (trigger arguments and catalog names have no NUL).
fn c_string(text: &str) -> CString {
    CString::new(text).expect("no NUL in a name")
}

/// `schema.name`, each part quoted as SQL needs.
fn qualified(schema: &CStr, name: &CStr) -> String {
    // SAFETY: quote_identifier reads NUL-terminated strings and returns one (the same or a
    // palloc'd copy).
    unsafe {
        format!(
            "{}.{}",
            CStr::from_ptr(pg_sys::quote_identifier(schema.as_ptr())).to_string_lossy(),
            CStr::from_ptr(pg_sys::quote_identifier(name.as_ptr())).to_string_lossy()
        )
    }
}

/// The qualified, quoted name of a relation by OID (42P01 when there is none).
pub fn relation_name(oid: pg_sys::Oid) -> String {
    // SAFETY: catalog lookups by OID; both return NULL for an OID that names nothing.
    unsafe {
        let name = pg_sys::get_rel_name(oid);
        let schema = if name.is_null() {
            std::ptr::null_mut()
        } else {
            pg_sys::get_namespace_name(pg_sys::get_rel_namespace(oid))
        };
        if name.is_null() || schema.is_null() {
            raise(MotionError::new(
                ErrorKind::UndefinedTable,
                format!("no relation has OID {}", oid.to_u32()),
            ));
        }
        qualified(CStr::from_ptr(schema), CStr::from_ptr(name))
    }
}

/// The quoted name of the extension's schema (where its types, functions and operators live),
/// found from the extension function `function` through the extension's own type, for
/// qualifying the extension's objects in the queries it runs.
pub fn extension_schema(function: pg_sys::Oid) -> String {
    let features = super::motion_features_type::extension_type(function, c"motion_features");
    // SAFETY: a syscache look-up of a type that exists (the extension's own), released after its
    // namespace is read; quote_identifier returns a NUL-terminated string.
    unsafe {
        let tuple = pg_sys::SearchSysCache1(
            pg_sys::SysCacheIdentifier::TYPEOID as i32,
            pg_sys::Datum::from(features),
        );
        if tuple.is_null() {
            raise(MotionError::new(
                ErrorKind::UndefinedObject,
                "pg_motion's type motion_features is missing",
            ));
        }
        let namespace =
            (*(pg_sys::GETSTRUCT(tuple) as *const pg_sys::FormData_pg_type)).typnamespace;
        pg_sys::ReleaseSysCache(tuple);
        let schema = pg_sys::get_namespace_name(namespace);
        CStr::from_ptr(pg_sys::quote_identifier(schema))
            .to_string_lossy()
            .into_owned()
    }
}

/// The segments table a trigger argument names: `name` or `schema.name`, as SQL reads a
/// (possibly quoted) qualified name; an unqualified one is in the takes table's schema.
fn segments_table(argument: &str, takes_schema: pg_sys::Oid) -> String {
    // SAFETY: stringToQualifiedNameList parses the argument as SQL would (raising 42602 or
    // 22023 on a bad one) into a List of String nodes; makeRangeVarFromNameList reads it;
    // RangeVarGetRelid with a schema given never consults the search path, and raises 42P01 for
    // a missing relation.
    unsafe {
        let names = pg_sys::stringToQualifiedNameList(c_string(argument).as_ptr());
        let range = pg_sys::makeRangeVarFromNameList(names);
        if (*range).schemaname.is_null() {
            (*range).schemaname = pg_sys::get_namespace_name(takes_schema);
        }
        let oid = pg_sys::RangeVarGetRelidExtended(
            range,
            pg_sys::NoLock as i32,
            0,
            None,
            std::ptr::null_mut(),
        );
        relation_name(oid)
    }
}

/// A ladder parameter of the trigger, as `real` reads it; None where it is not given.
fn ladder_argument(args: &[String], at: usize) -> Option<f32> {
    let text = args.get(at)?;
    let value = text.trim();
    let parsed = match value.to_ascii_lowercase().as_str() {
        "infinity" | "+infinity" | "inf" | "+inf" => Some(f32::INFINITY),
        "-infinity" | "-inf" => Some(f32::NEG_INFINITY),
        _ => value.parse::<f32>().ok(),
    };
    Some(parsed.unwrap_or_else(|| {
        raise(
            MotionError::text(format!(
                "{TRIGGER}: argument {} is \"{}\", not a number of seconds or a share",
                at + 1,
                short(text)
            ))
            .with_hint(USAGE),
        )
    }))
}

/// The columns the trigger reads, checked against the takes table.
struct TakeColumns {
    id: (String, Column),
    joints: (String, Column),
    fps: (String, Column),
}

impl TakeColumns {
    fn of(row: &Row, args: &[String]) -> TakeColumns {
        let named =
            |at: usize, role: &str| (args[at].clone(), row.column(TRIGGER, role, &args[at]));
        let columns = TakeColumns {
            id: named(1, "take id"),
            joints: named(2, "joints"),
            fps: named(3, "fps"),
        };
        if base_type(columns.joints.1.type_oid) != pg_sys::FLOAT4ARRAYOID {
            mismatch(
                TRIGGER,
                "joints",
                &columns.joints.0,
                columns.joints.1.type_oid,
                "real[]",
            );
        }
        columns
    }

    fn id(&self, row: &Row) -> Option<i64> {
        row.id(TRIGGER, &self.id.0, self.id.1)
    }

    fn fps(&self, row: &Row) -> Option<f32> {
        row.fps(TRIGGER, &self.fps.0, self.fps.1)
    }
}

/// What the trigger does to the segments table for one change of a take.
struct Cutter {
    segments: String,
    extension: String,
    ladder: [Option<f32>; 4],
}

impl Cutter {
    fn delete(&self, client: &mut pgrx::spi::SpiClient<'_>, ids: &[i64]) {
        client
            .update(
                &format!(
                    "DELETE FROM {} s WHERE s.take_id OPERATOR(pg_catalog.=) ANY ($1::pg_catalog.int8[])",
                    self.segments
                ),
                None,
                &[ids.to_vec().into()],
            )
            .unwrap_or_else(|e| raise(MotionError::invalid(format!("{TRIGGER}: {e}"))));
    }

    fn rename(&self, client: &mut pgrx::spi::SpiClient<'_>, from: i64, to: i64) {
        client
            .update(
                &format!(
                    "UPDATE {} s SET take_id = $2 WHERE s.take_id OPERATOR(pg_catalog.=) $1",
                    self.segments
                ),
                None,
                &[from.into(), to.into()],
            )
            .unwrap_or_else(|e| raise(MotionError::invalid(format!("{TRIGGER}: {e}"))));
    }

    /// Cuts the take (joints as stored in the row, passed on without being copied) into the
    /// segments table.
    fn cut(
        &self,
        client: &mut pgrx::spi::SpiClient<'_>,
        id: i64,
        joints: Option<pg_sys::Datum>,
        fps: Option<f32>,
    ) {
        let (Some(joints), Some(fps)) = (joints, fps) else {
            return;
        };
        // SAFETY: the datum is the row's real[] value (or a domain over real[], whose values
        // are real[] values), valid for the trigger call.
        let joints = unsafe { pgrx::datum::DatumWithOid::new(joints, pg_sys::FLOAT4ARRAYOID) };
        let [shortest, longest, step, hop] = self.ladder;
        client
            .update(
                &format!(
                    "INSERT INTO {} (take_id, start_frame, end_frame, features) \
                     SELECT $1, s.start_frame, s.end_frame, s.features \
                     FROM {}.motion_segments($2, $3, $4, $5, $6, $7) s",
                    self.segments, self.extension
                ),
                None,
                &[
                    id.into(),
                    joints,
                    fps.into(),
                    shortest.into(),
                    longest.into(),
                    step.into(),
                    hop.into(),
                ],
            )
            .unwrap_or_else(|e| raise(MotionError::invalid(format!("{TRIGGER}: {e}"))));
    }
}

/// `AFTER INSERT OR UPDATE OR DELETE ... FOR EACH ROW EXECUTE FUNCTION
/// motion_segments_trigger('segments', 'id', 'joints', 'fps' [, ladder])`. A new take is cut; a
/// take whose joints or frame rate change is cut anew; one whose id alone changes has its
/// segments moved to the new id; one deleted loses its segments; any other update costs a
/// comparison of the raw columns and nothing else.
#[pg_trigger(sql = false)]
fn motion_segments_trigger<'a>(
    trigger: &'a pgrx::PgTrigger<'a>,
) -> Result<Option<PgHeapTuple<'a, impl pgrx::WhoAllocated>>, MotionError> {
    after_row(trigger)?;
    Ok(None::<PgHeapTuple<'a, pgrx::AllocatedByRust>>)
}

/// The work of `motion_segments_trigger`.
fn after_row(trigger: &pgrx::PgTrigger<'_>) -> Result<(), MotionError> {
    let args = trigger
        .extra_args()
        .map_err(|e| MotionError::invalid(e.to_string()))
        .or_raise();
    let is_after_row = matches!(trigger.when(), Ok(pgrx::PgTriggerWhen::After))
        && matches!(trigger.level(), pgrx::PgTriggerLevel::Row);
    if !is_after_row || !(4..=8).contains(&args.len()) {
        raise(
            MotionError::invalid(format!(
                "{TRIGGER} must run AFTER each row, with 4 to 8 arguments"
            ))
            .with_hint(USAGE),
        );
    }
    let data = trigger.trigger_data();
    // SAFETY: the TriggerData of this call.
    let rows = unsafe { TriggerRows::of(data) };
    let columns = TakeColumns::of(&rows.row, &args);
    let ladder = [
        ladder_argument(&args, 4),
        ladder_argument(&args, 5),
        ladder_argument(&args, 6),
        ladder_argument(&args, 7),
    ];
    let op = trigger
        .op()
        .map_err(|e| MotionError::invalid(e.to_string()))
        .or_raise();
    // The id, frame rate and joints of the row the trigger fired for, and of the new row.
    let old_id = columns.id(&rows.row);
    if let (pgrx::PgTriggerOperation::Update, Some(new)) = (&op, &rows.new) {
        let same_take = columns.fps(&rows.row) == columns.fps(new)
            && same_varlena(&rows.row, new, columns.joints.1);
        let new_id = columns.id(new);
        if same_take && old_id == new_id {
            return Ok(());
        }
        let cutter = cutter(data, &args, trigger, ladder);
        super::spi::write(&[], |client| {
            match (same_take, old_id, new_id) {
                (true, Some(from), Some(to)) => cutter.rename(client, from, to),
                _ => {
                    let ids: Vec<i64> = old_id.into_iter().chain(new_id).collect();
                    cutter.delete(client, &ids);
                    if let Some(id) = new_id {
                        cutter.cut(client, id, new.raw(columns.joints.1), columns.fps(new));
                    }
                }
            }
            Ok(())
        })
        .unwrap_or_else(|e: pgrx::spi::SpiError| raise(MotionError::invalid(e.to_string())));
        return Ok(());
    }
    let cutter = cutter(data, &args, trigger, ladder);
    super::spi::write(&[], |client| {
        match op {
            pgrx::PgTriggerOperation::Insert => {
                if let Some(id) = old_id {
                    cutter.cut(
                        client,
                        id,
                        rows.row.raw(columns.joints.1),
                        columns.fps(&rows.row),
                    );
                }
            }
            pgrx::PgTriggerOperation::Delete => {
                cutter.delete(client, &old_id.into_iter().collect::<Vec<_>>())
            }
            _ => {}
        }
        Ok(())
    })
    .unwrap_or_else(|e: pgrx::spi::SpiError| raise(MotionError::invalid(e.to_string())));
    Ok(())
}

fn cutter(
    data: &pg_sys::TriggerData,
    args: &[String],
    trigger: &pgrx::PgTrigger<'_>,
    ladder: [Option<f32>; 4],
) -> Cutter {
    // SAFETY: the trigger's relation lives for the call.
    let takes_schema = unsafe { pg_sys::get_rel_namespace((*data.tg_relation).rd_id) };
    Cutter {
        segments: segments_table(&args[0], takes_schema),
        extension: extension_schema(trigger.trigger().tgfoid),
        ladder,
    }
}

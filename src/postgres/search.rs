//! `motion_search(segments, query, k, takes, length_ratio)`: the best non-overlapping hits of a
//! query clip in a segments table, read in order of `<~>` through its GiST index.

use std::collections::{BTreeMap, HashMap};

use pgrx::iter::TableIterator;
use pgrx::prelude::*;

use super::errors::raise;
use super::motion_features_type::extension_type;
use super::segments::{extension_schema, relation_name};
use super::similarity::view;
use crate::error::{ErrorKind, MotionError};

const MAX_K: i32 = crate::limits::MAX_SEARCH_HITS as i32;
/// The most rows fetched from the cursor at a time, so that a search for many hits reads them in
/// few calls. Each fetch asks for about as many rows as the hits still missing need
/// (`next_fetch`), since every row a fetch asks for is read in order of score even past the k-th
/// hit: where the windows the tree accepts run out before the batch does, the rest are windows it
/// rejects, each reached only after every row whose trajectory bound lies below its score (39,750
/// exact evaluations instead of 26 for a query with a few accepted windows; bench/results/
/// index_tuning.md, "Takes of one performer each, and a search's batches").
const MAX_FETCH: usize = 256;

/// How many rows the next fetch asks for: the `missing` hits at the rows a hit has taken so far
/// (`read` rows for `found` hits; some 30 windows of fitting durations overlap one occurrence at
/// the default ladder), at least one and at most `MAX_FETCH`; the first fetch asks for one row a
/// hit.
fn next_fetch(missing: usize, read: usize, found: usize) -> i64 {
    let per_hit = if found == 0 { 1 } else { read.div_ceil(found) };
    missing.saturating_mul(per_hit).clamp(1, MAX_FETCH) as i64
}

/// The hits found so far, by take: start frame -> end frame, never overlapping, so that whether
/// a window clashes with one is a look-up in its take's map (one ordered neighbour), not a walk
/// over every hit.
#[derive(Default)]
struct HitMap {
    takes: HashMap<i64, BTreeMap<i32, i32>>,
}

impl HitMap {
    /// Whether `start..end` overlaps a hit of `take`. Hits of a take never overlap, so ordered by
    /// start they are ordered by end too: only the last one starting before `end` can reach past
    /// `start`.
    fn clashes(&self, take: i64, start: i32, end: i32) -> bool {
        self.takes
            .get(&take)
            .and_then(|hits| hits.range(..end).next_back())
            .is_some_and(|(_, &hit_end)| hit_end > start)
    }

    fn add(&mut self, take: i64, start: i32, end: i32) {
        self.takes.entry(take).or_default().insert(start, end);
    }
}

fn invalid(message: String) -> ! {
    raise(MotionError::invalid(message))
}

#[pg_extern(sql = false)]
fn motion_search(
    segments: Option<pg_sys::Oid>,
    query: Option<&[u8]>,
    k: Option<i32>,
    takes: Option<Array<'_, i64>>,
    length_ratio: Option<f64>,
    fcinfo: pg_sys::FunctionCallInfo,
) -> TableIterator<
    'static,
    (
        name!(take_id, i64),
        name!(start_frame, i32),
        name!(end_frame, i32),
        name!(score, f64),
    ),
> {
    let k = match k {
        Some(k) if (1..=MAX_K).contains(&k) => k as usize,
        other => invalid(format!(
            "k must be from 1 to {MAX_K}, not {}",
            other.map_or("NULL".into(), |k| k.to_string())
        )),
    };
    let length_ratio = match length_ratio {
        Some(r) if (1.0..=100.0).contains(&r) => r,
        other => invalid(format!(
            "length_ratio must be from 1 to 100, not {}",
            other.map_or("NULL".into(), |r| r.to_string())
        )),
    };
    let Some(segments) = segments else {
        raise(MotionError::new(
            ErrorKind::NullValue,
            "motion_search needs a segments table, not NULL",
        ));
    };
    let Some(query) = query else {
        return TableIterator::new(Vec::new());
    };
    let q = view(query);
    let seconds = q.frames as f64 / q.fps as f64;
    let takes: Option<Vec<i64>> = takes.map(|t| t.iter().flatten().collect());
    let table = relation_name(segments);
    // SAFETY: Postgres passes a valid fcinfo with the function's flinfo.
    let function = unsafe { (*(*fcinfo).flinfo).fn_oid };
    let extension = extension_schema(function);
    let features_type = extension_type(function, c"motion_features");
    let (lo, hi) = (seconds / length_ratio, seconds * length_ratio);
    let candidates = format!(
        "SELECT s.take_id::pg_catalog.int8, s.start_frame::pg_catalog.int4, s.end_frame::pg_catalog.int4,\
                s.features OPERATOR({extension}.<~>) $1 \
         FROM {table} s \
         WHERE ($2::pg_catalog.int8[] IS NULL OR s.take_id OPERATOR(pg_catalog.=) ANY ($2::pg_catalog.int8[])) \
           AND s.features OPERATOR({extension}.~@) ARRAY[$3, $4]::pg_catalog.float8[] \
           AND (s.end_frame OPERATOR(pg_catalog.-) s.start_frame)::pg_catalog.float8 \
               OPERATOR(pg_catalog./) {extension}.motion_fps(s.features)::pg_catalog.float8 \
               OPERATOR(pg_catalog.>=) $3 \
           AND (s.end_frame OPERATOR(pg_catalog.-) s.start_frame)::pg_catalog.float8 \
               OPERATOR(pg_catalog./) {extension}.motion_fps(s.features)::pg_catalog.float8 \
               OPERATOR(pg_catalog.<=) $4 \
         ORDER BY s.features OPERATOR({extension}.<~>) $1"
    );
    // The durations are asked twice: `~@` lets the index check each row's duration before its
    // score is computed (a window of another length costs no comparison), and the frame columns
    // keep what the function promises for a table filled by hand.
    // The candidates come in order of score, which only the index gives without scoring every
    // window; the planner cannot know that most windows near the query pass the length filter
    // (it guesses 0.5%) and would scan and sort instead (200,000 evaluations instead of 8,000 on
    // ten hours of takes, bench/results/takes_scale.md), or answer `~@` by a bitmap scan (every
    // row) and sort.
    let settings = [("enable_seqscan", "off"), ("enable_bitmapscan", "off")];
    let (hits, read) = super::spi::read_with(&settings, |client| {
        // SAFETY: the bytes are a motion_features value (a varlena, as bytea is).
        let query = unsafe { pgrx::datum::DatumWithOid::new(query, features_type) };
        let args = [query, takes.clone().into(), lo.into(), hi.into()];
        let mut cursor = client.open_cursor(&candidates, &args);
        let mut found: Vec<(i64, i32, i32, f64)> = Vec::with_capacity(k);
        let mut map = HitMap::default();
        let mut read = 0usize;
        'fetching: loop {
            let batch = cursor.fetch(next_fetch(k - found.len(), read, found.len()))?;
            if batch.is_empty() {
                break;
            }
            for row in batch {
                crate::interrupt::check();
                read += 1;
                let (Some(take), Some(start), Some(end), Some(score)) = (
                    row.get::<i64>(1)?,
                    row.get::<i32>(2)?,
                    row.get::<i32>(3)?,
                    row.get::<f64>(4)?,
                ) else {
                    continue;
                };
                if !map.clashes(take, start, end) {
                    map.add(take, start, end);
                    found.push((take, start, end, score));
                    if found.len() == k {
                        break 'fetching;
                    }
                }
            }
        }
        Ok::<_, pgrx::spi::SpiError>((found, read))
    })
    .unwrap_or_else(|e| raise(MotionError::invalid(e.to_string())));
    if read == 0 {
        say_why_nothing(&table, takes.as_deref(), seconds, length_ratio);
    }
    TableIterator::new(hits)
}

/// `features ~@ seconds`: whether the motion lasts from `seconds[1]` to `seconds[2]` seconds
/// (frames over frame rate, as `motion_search` measures a window), both included.
#[pg_extern(sql = false)]
fn motion_lasts_between(features: &[u8], seconds: Array<'_, f64>) -> bool {
    let v = view(features);
    let mut bounds = seconds.iter();
    let (Some(Some(shortest)), Some(Some(longest)), None) =
        (bounds.next(), bounds.next(), bounds.next())
    else {
        invalid(format!(
            "~@ takes two durations in seconds, shortest first, without NULLs: an array of 2, not of {}",
            seconds.len()
        ));
    };
    let lasts = v.frames as f64 / v.fps as f64;
    shortest <= lasts && lasts <= longest
}

/// The NOTICE of a search that found no candidate: no segments at all, none of the takes asked
/// for, or no window of a fitting duration.
fn say_why_nothing(table: &str, takes: Option<&[i64]>, seconds: f64, length_ratio: f64) {
    let any = super::spi::read(|client| {
        let sql = format!(
            "SELECT EXISTS (SELECT FROM {table} s WHERE $1::pg_catalog.int8[] IS NULL \
             OR s.take_id OPERATOR(pg_catalog.=) ANY ($1::pg_catalog.int8[]))"
        );
        client
            .select(&sql, Some(1), &[takes.map(|t| t.to_vec()).into()])?
            .first()
            .get::<bool>(1)
    })
    .unwrap_or_else(|e| raise(MotionError::invalid(e.to_string())))
    .unwrap_or(false);
    let (message, hint) = match (any, takes) {
        (false, Some(t)) => (
            format!(
                "no segment of {table} belongs to the {} take id(s) asked for",
                t.len()
            ),
            "Check the takes argument: it lists take ids of the segments table.",
        ),
        (false, None) => (
            format!("{table} holds no segments"),
            "Insert takes into the table whose trigger cuts them, or fill it with motion_segments.",
        ),
        (true, _) => (
            format!(
                "no segment of {table} lasts from {:.2} s to {:.2} s (the query's {:.2} s within a factor of {length_ratio})",
                seconds / length_ratio,
                seconds * length_ratio,
                seconds
            ),
            "Segment the takes with a ladder that covers the query's duration, or raise length_ratio.",
        ),
    };
    super::errors::notice(message, hint);
}

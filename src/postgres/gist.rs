//! The GiST operator class `motion_features_ops`: support functions over `method::index_key`
//! keys (a leaf keeps its value's trajectory, an inner entry a box around those below it). The
//! distance of an entry is a lower bound of `<~>` for everything below it, and leaf entries ask
//! for a recheck, so `ORDER BY features <~> q LIMIT k` through the index returns what a
//! sequential scan returns.
//!
//! Each function opens with the contract GiST holds it to (src/backend/access/gist/README and
//! gist.h of PostgreSQL 15). Pointers arrive as `internal`; the helpers below are the only places
//! that turn them into references, and `argument` reads the arguments of the two functions a scan
//! calls for every entry, which take the V1 calling convention directly.

use pgrx::prelude::*;
use pgrx::{FromDatum, Internal, IntoDatum, PgMemoryContexts};
use std::cell::RefCell;

use super::errors::{raise, OrRaise};
use super::model_tables::statement_ranking_model;
use crate::error::MotionError;
use crate::method::index::{
    build_order, growth_of, leaf_key, pick_split, union_of, IndexKey, OrderCache, PreparedQuery,
};
use crate::method::value::view::FeaturesView;

/// The strategy of the radius operator `<~|` (strategy 1, `<~>`, is the ordering operator).
const WITHIN_RADIUS: i16 = 2;
/// The strategy of `~@`, how long a motion lasts.
const LASTS_BETWEEN: i16 = 3;

/// The bytes of an index entry's key (or of distance's query, a motion_features value: any
/// varlena reads so).
///
/// # Safety
/// `datum` must be a non-null varlena datum (a key of the index's storage type,
/// `motion_index_key`, or a motion_features value), valid for `'a`: short, compressed or toasted
/// forms are fine, `from_datum` detoasts.
unsafe fn key_bytes<'a>(datum: pg_sys::Datum) -> &'a [u8] {
    use pgrx::varlena::{varatt_is_1b_e, varatt_is_4b_c, varlena_to_byte_slice};
    let varlena = datum.cast_mut_ptr::<pg_sys::varlena>();
    if varlena.is_null() {
        return &[];
    }
    // A value in place (a short or plain header: every key, `motion_index_key` being
    // `STORAGE = plain`, and most queries) is read where it lies, as `pg_detoast_datum_packed`
    // would return it, without the call into the server a scan would pay for each entry it
    // bounds; only a compressed or toasted one is detoasted.
    // SAFETY: the caller's contract: `varlena` points to a valid varlena, whose header these
    // read, and which lives for `'a`.
    unsafe {
        if varatt_is_4b_c(varlena) || varatt_is_1b_e(varlena) {
            <&[u8]>::from_datum(datum, false).unwrap_or(&[])
        } else {
            varlena_to_byte_slice(varlena)
        }
    }
}

/// The key of the entry GiST asks a scan's support function about (consistent or distance), with
/// the entry after it on the page fetched into the cache meanwhile (`prefetch_next_entry`).
///
/// # Safety
/// As for `key_bytes`, of the entry's key.
unsafe fn scanned_key<'a>(entry: &pg_sys::GISTENTRY) -> &'a [u8] {
    // SAFETY: the caller's contract.
    let key = unsafe { key_bytes(entry.key) };
    prefetch_next_entry(key);
    key
}

/// Asks the processor to bring into its caches the bytes just below `key`, as many as `key`
/// and a tuple's header take. A scan asks consistent or distance about a page's entries in
/// offset order, and a page stores its tuples from its end down, so the next entry is most
/// often just below this one and about as long (a page holds one kind of key). The first touch
/// of each key otherwise stalls on memory; fetching it while this one is bounded made the
/// new-clip top ten faster at every library size measured (bench/results/index_tuning.md,
/// "Fetching the next entry ahead"). A hint only: it reads nothing, cannot fault, and where
/// the guess is wrong costs a few cache lines.
#[inline]
fn prefetch_next_entry(key: &[u8]) {
    /// A cache line of the processors pg_motion is built for.
    const LINE: usize = 64;
    /// An index tuple's header and alignment, in front of its key.
    const TUPLE_HEADER: usize = 16;
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let lines = (key.len() + TUPLE_HEADER).div_ceil(LINE);
        for k in 1..=lines {
            // wrapping_sub: the address is only a hint, never dereferenced.
            let line = key.as_ptr().wrapping_sub(k * LINE) as *const i8;
            // SAFETY: prefetching is a hint that never faults and reads nothing into the
            // program, whatever the address; SSE, which it needs, is part of x86_64.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(line) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = key;
}

/// The box of an index entry's key (a leaf key reads as its value's box); a key that does not
/// decode covers everything (so a damaged key can cost time, never answers).
///
/// # Safety
/// As for `key_bytes`.
unsafe fn key_of(datum: pg_sys::Datum) -> IndexKey {
    // SAFETY: the caller's contract.
    IndexKey::decode(unsafe { key_bytes(datum) })
}

/// A scan's query, made ready once, with the bytes it was made from.
struct CachedQuery {
    bytes: Vec<u8>,
    prepared: PreparedQuery,
}

/// The prepared form of `query` for this call site, under the model the statement ranks the
/// query's part with (its coordinate weights, zero outside a part's joints, which the bound
/// allows, and its tree, which a coded leaf's bound follows). GiST calls distance (or
/// consistent) for every entry it looks at with the same query, so the query is made ready once
/// and kept in the function's `fn_extra`, keyed by its bytes (as pg_trgm's GiST distance keys
/// its query), and freed with the function's memory context. That `FmgrInfo` is the scan's own
/// copy (GiST makes it when the scan begins and keeps it across rescans, which may bring
/// another query), so every call it serves runs in the one statement that opened the scan, under
/// that statement's snapshot (a cursor's fetches under the cursor's): the model the statement
/// ranks with (`statement_ranking_model`) is the one `<~>` rechecks with, and stays so for the
/// scan's life. A call whose query has the bytes the slot was made from therefore reuses it
/// without reading the query's header or asking for the model again; comparing 1.5 kB of bytes
/// costs a small fraction of one bound.
///
/// # Safety
/// `fcinfo` must be the call's `FunctionCallInfo`; its `flinfo` (when set) lives as long as its
/// `fn_mcxt`, and nothing but this function stores into this support function's `fn_extra`.
/// The reference is valid until the next call of this function on the same `flinfo`.
unsafe fn prepared_query<'a>(fcinfo: pg_sys::FunctionCallInfo, query: &[u8]) -> &'a PreparedQuery {
    let fresh = || {
        let view = FeaturesView::parse(query).or_raise();
        let model = statement_ranking_model(view.part);
        CachedQuery {
            bytes: query.to_vec(),
            prepared: PreparedQuery::new(&view, &model.model.coordinates)
                .with_tree(&view, &model.model),
        }
    };
    // SAFETY: the caller's contract; the slot, when set, was made below by
    // leak_and_drop_on_delete in fn_mcxt and is dropped only when that context goes.
    unsafe {
        let flinfo = (*fcinfo).flinfo;
        if flinfo.is_null() {
            let leaked = PgMemoryContexts::CurrentMemoryContext.leak_and_drop_on_delete(fresh());
            return &(*leaked).prepared;
        }
        let slot = (*flinfo).fn_extra as *mut CachedQuery;
        if !slot.is_null() {
            if (*slot).bytes != query {
                *slot = fresh();
            }
            return &(*slot).prepared;
        }
        let leaked = PgMemoryContexts::For((*flinfo).fn_mcxt).leak_and_drop_on_delete(fresh());
        (*flinfo).fn_extra = leaked as *mut std::ffi::c_void;
        &(*leaked).prepared
    }
}

/// The `GISTENTRY` an `internal` argument points to.
///
/// # Safety
/// `internal` must be the `GISTENTRY *` GiST passes to a support function, valid for the call.
unsafe fn entry(internal: &Internal) -> &pg_sys::GISTENTRY {
    // SAFETY: the caller's contract.
    unsafe { internal.get::<pg_sys::GISTENTRY>() }.expect("GiST passes a GISTENTRY")
}

/// The key datums of a `GistEntryVector`, offsets 0..n (union uses them all; picksplit's entries
/// start at offset 1).
///
/// # Safety
/// `vector` must be the `GistEntryVector *` GiST passes to union or picksplit, whose `n` entries
/// are valid for the call.
unsafe fn entries(vector: &Internal) -> Vec<pg_sys::Datum> {
    // SAFETY: the caller's contract: `vector` points to a GistEntryVector of `n` entries, laid
    // out one after the other from `vector.vector`.
    unsafe {
        let v = vector
            .get::<pg_sys::GistEntryVector>()
            .expect("GiST passes a GistEntryVector");
        let base = v.vector.as_ptr();
        (0..v.n as usize).map(|i| (*base.add(i)).key).collect()
    }
}

/// Writes `value` where an `internal` out-argument points.
///
/// # Safety
/// `out` must point to a writable `T` for the call (GiST's `float *`, `bool *` or `int *`).
unsafe fn set<T>(out: &mut Internal, value: T) {
    // SAFETY: the caller's contract.
    if let Some(slot) = unsafe { out.get_mut::<T>() } {
        *slot = value;
    }
}

/// compress(GISTENTRY *entry) -> GISTENTRY *: a leaf entry carries a heap value, which becomes its
/// key (its trajectory); other entries already hold keys and pass through. The new entry is
/// palloc'd in the caller's memory context. A value restricted to a part is a query, never a
/// row of an index: its comparisons take its part's model, which the statement's bounds for
/// whole-body queries do not.
#[pg_extern(sql = false)]
fn motion_gist_compress(entry_in: Internal) -> Internal {
    // SAFETY: GiST passes a GISTENTRY.
    let e = unsafe { entry(&entry_in) };
    if !e.leafkey {
        return entry_in;
    }
    // SAFETY: a leaf entry's key is the indexed column's value, a motion_features varlena.
    let bytes = unsafe { <&[u8]>::from_datum(e.key, false) }.expect("a leaf holds a value");
    let view = FeaturesView::parse(bytes).or_raise();
    if let Some(part) = view.part {
        raise(
            MotionError::invalid(format!(
                "a motion_features value restricted to part {} cannot be indexed",
                part.name()
            ))
            .with_hint("motion_part makes a query; store and index the whole-body value."),
        );
    }
    let key = leaf_key(&view);
    let out = pg_sys::GISTENTRY {
        key: key.into_datum().expect("a key datum"),
        rel: e.rel,
        page: e.page,
        offset: e.offset,
        leafkey: false,
    };
    // SAFETY: palloc returns memory for one GISTENTRY (or raises), which we fill whole.
    unsafe {
        let slot =
            pg_sys::palloc(std::mem::size_of::<pg_sys::GISTENTRY>()) as *mut pg_sys::GISTENTRY;
        slot.write(out);
        Internal::from(Some(pg_sys::Datum::from(slot)))
    }
}

/// union(GistEntryVector *entries, int *size) -> key: the box covering every entry's key; its
/// size in bytes (varlena header included) goes to `*size`.
#[pg_extern(sql = false)]
fn motion_gist_union(vector: Internal, mut size: Internal) -> Vec<u8> {
    // SAFETY: GiST passes a GistEntryVector of keys of this class.
    let union = union_of(
        unsafe { entries(&vector) }
            .into_iter()
            .map(|d| unsafe { key_bytes(d) }),
    );
    // SAFETY: GiST passes an int * for the size.
    unsafe { set(&mut size, (union.len() + pg_sys::VARHDRSZ) as i32) };
    union
}

/// penalty(GISTENTRY *original, GISTENTRY *new, float *penalty): how much the original key would
/// grow to take in the new one, never negative; infinite growth is reported as the largest float.
#[pg_extern(sql = false)]
fn motion_gist_penalty(original: Internal, new: Internal, mut result: Internal) -> Internal {
    // SAFETY: GiST passes two GISTENTRYs holding keys of this class, and a float *.
    unsafe {
        let growth = growth_of(key_bytes(entry(&original).key), key_bytes(entry(&new).key));
        set(
            &mut result,
            if growth.is_finite() {
                growth as f32
            } else {
                f32::MAX
            },
        );
    }
    result
}

/// picksplit(GistEntryVector *entries, GIST_SPLITVEC *split): entries 1..n go left or right, every
/// one to exactly one side and neither side empty; the offset arrays and both sides' union keys
/// are palloc'd into `split`.
#[pg_extern(sql = false)]
fn motion_gist_picksplit(vector: Internal, mut split: Internal) -> Internal {
    // SAFETY: GiST passes a GistEntryVector of keys of this class.
    let datums = unsafe { entries(&vector) };
    let keys: Vec<IndexKey> = datums[1..].iter().map(|&d| unsafe { key_of(d) }).collect();
    let (left, right) = pick_split(&keys);
    let side = |group: &[usize]| -> (*mut pg_sys::OffsetNumber, pg_sys::Datum) {
        // SAFETY: palloc returns room for the group's offsets (at least one), all written below.
        let offsets = unsafe {
            pg_sys::palloc(std::mem::size_of::<pg_sys::OffsetNumber>() * group.len().max(1))
                as *mut pg_sys::OffsetNumber
        };
        for (k, &i) in group.iter().enumerate() {
            // SAFETY: k < group.len(), within the allocation.
            unsafe { *offsets.add(k) = (i + 1) as pg_sys::OffsetNumber };
        }
        // SAFETY: the group's entries are keys of this class, valid for the call.
        let union = union_of(group.iter().map(|&i| unsafe { key_bytes(datums[i + 1]) }));
        (offsets, union.into_datum().expect("a key datum"))
    };
    let (l, ld) = side(&left);
    let (r, rd) = side(&right);
    // SAFETY: GiST passes a GIST_SPLITVEC for us to fill.
    let s = unsafe { split.get_mut::<pg_sys::GIST_SPLITVEC>() }.expect("GiST passes a split");
    s.spl_left = l;
    s.spl_nleft = left.len() as i32;
    s.spl_ldatum = ld;
    s.spl_right = r;
    s.spl_nright = right.len() as i32;
    s.spl_rdatum = rd;
    split
}

/// same(key a, key b, bool *result): whether two keys are equal, byte for byte.
#[pg_extern(sql = false)]
fn motion_gist_same(a: &[u8], b: &[u8], mut result: Internal) -> Internal {
    // SAFETY: GiST passes a bool *.
    unsafe { set(&mut result, a == b) };
    result
}

/// consistent and distance are the two functions GiST calls for every entry a scan looks at, so
/// they take the V1 calling convention as it is: pgrx's argument handling, once per entry, was a
/// measurable share of an index scan's time (bench/results/index_tuning.md, "The scan's calls
/// without pgrx's argument handling").
static V1_CALL: pg_sys::Pg_finfo_record = pg_sys::Pg_finfo_record { api_version: 1 };

/// Argument `n` of a call of one of the five-argument support functions below.
///
/// # Safety
/// `fcinfo` must be the call's, as GiST makes it: five arguments, none null.
unsafe fn argument(fcinfo: pg_sys::FunctionCallInfo, n: usize) -> pg_sys::Datum {
    // SAFETY: the caller's contract.
    unsafe { (*fcinfo).args.as_slice(5)[n].value }
}

/// The calling convention of `motion_gist_consistent_wrapper`.
#[no_mangle]
pub extern "C" fn pg_finfo_motion_gist_consistent_wrapper() -> &'static pg_sys::Pg_finfo_record {
    &V1_CALL
}

/// consistent(GISTENTRY *entry, query, strategy, subtype, bool *recheck) -> bool: false only when
/// no value below the entry can match. For `<~|` (within a radius) that is when the entry's bound
/// of `<~>` is at least the radius; every match is rechecked on the heap row. For `~@` (how long
/// a motion lasts) a coded leaf knows its value's duration and answers exactly, without a
/// recheck; any other entry may hold values of any duration.
///
/// # Safety
/// `fcinfo` must be GiST's call of the class's consistent function: a GISTENTRY holding a key of
/// this class, the operator's right argument, the strategy, the subtype and a bool *.
#[no_mangle]
#[pg_guard]
pub unsafe extern "C-unwind" fn motion_gist_consistent_wrapper(
    fcinfo: pg_sys::FunctionCallInfo,
) -> pg_sys::Datum {
    // SAFETY: the caller's contract; a smallint argument is its value's low 16 bits.
    let (entry, query, strategy, recheck) = unsafe {
        (
            &*argument(fcinfo, 0).cast_mut_ptr::<pg_sys::GISTENTRY>(),
            argument(fcinfo, 1),
            argument(fcinfo, 2).value() as i16,
            &mut *argument(fcinfo, 4).cast_mut_ptr::<bool>(),
        )
    };
    *recheck = true;
    // SAFETY: the caller's contract, for what each strategy's query is.
    pg_sys::Datum::from(unsafe { consistent(entry, query, strategy, recheck, fcinfo) })
}

/// What consistent answers for `entry` (its recheck flag already set, cleared here where a
/// leaf answers `~@` exactly).
///
/// # Safety
/// As for `motion_gist_consistent_wrapper`, whose arguments these are.
unsafe fn consistent(
    entry: &pg_sys::GISTENTRY,
    query: pg_sys::Datum,
    strategy: i16,
    recheck: &mut bool,
    fcinfo: pg_sys::FunctionCallInfo,
) -> bool {
    if strategy == LASTS_BETWEEN {
        // SAFETY: for strategy 3 the query is the operator's right argument, a float8[]; the
        // entry holds a key of this class.
        let (seconds, key) =
            unsafe { (Array::<f64>::from_datum(query, false), scanned_key(entry)) };
        // The operator's own checks of its durations (and their errors) are the recheck's.
        let Some(seconds) = seconds.filter(|s| s.len() == 2 && !s.contains_nulls()) else {
            return true;
        };
        let (Some(Some(shortest)), Some(Some(longest))) = (seconds.get(0), seconds.get(1)) else {
            return true;
        };
        return match PreparedQuery::lasts_between(key, shortest, longest) {
            Some(lasts) => {
                *recheck = false;
                lasts
            }
            None => true,
        };
    }
    if strategy != WITHIN_RADIUS {
        return true;
    }
    super::similarity::count_index_entry();
    // SAFETY: for strategy 2 the query is the operator's right argument, a non-null
    // motion_radius; the entry holds a key of this class; fcinfo is the call's.
    unsafe {
        let (features, radius) = super::radius::radius_query(query);
        let key = scanned_key(entry);
        prepared_query(fcinfo, &features).score_lower_bound(key) < radius
    }
}

/// The calling convention of `motion_gist_distance_wrapper`.
#[no_mangle]
pub extern "C" fn pg_finfo_motion_gist_distance_wrapper() -> &'static pg_sys::Pg_finfo_record {
    &V1_CALL
}

/// distance(GISTENTRY *entry, query, strategy, subtype, bool *recheck) -> float8: a lower bound of
/// `value <~> query` for every value below the entry, under the statement's model (keys hold no
/// model, so a retrain never invalidates an index). Leaf distances are rechecked: the executor
/// computes the real `<~>` on the heap row and reorders.
///
/// # Safety
/// `fcinfo` must be GiST's call of the class's distance function: a GISTENTRY holding a key of
/// this class, a non-null motion_features query, the strategy, the subtype and a bool *.
#[no_mangle]
#[pg_guard]
pub unsafe extern "C-unwind" fn motion_gist_distance_wrapper(
    fcinfo: pg_sys::FunctionCallInfo,
) -> pg_sys::Datum {
    super::similarity::count_index_entry();
    // SAFETY: the caller's contract; the query is a motion_features varlena (`key_bytes`).
    let bound = unsafe {
        let entry = &*argument(fcinfo, 0).cast_mut_ptr::<pg_sys::GISTENTRY>();
        let query = key_bytes(argument(fcinfo, 1));
        *argument(fcinfo, 4).cast_mut_ptr::<bool>() = true;
        let key = scanned_key(entry);
        prepared_query(fcinfo, query).score_lower_bound(key)
    };
    bound.into_datum().expect("a float8 is a datum")
}

/// sortsupport(SortSupport ssup): how a sorted build (`CREATE INDEX`, `REINDEX`; PostgreSQL
/// builds a GiST index this way when every column's class has this function and no `buffering`
/// is asked for) orders the leaf keys before it packs them into pages and builds the levels
/// above from their unions. The order is `method::index::build_order`'s Morton code, kept as
/// each key's abbreviation, ties broken by the keys' bytes; it decides only how tight the boxes
/// are, never what a scan returns. Rows inserted later go down the tree by penalty, as before.
#[pg_extern(sql = false)]
fn motion_gist_sortsupport(mut ssup: Internal) {
    // SAFETY: GiST passes the SortSupport it fills, valid for the call.
    let s =
        unsafe { ssup.get_mut::<pg_sys::SortSupportData>() }.expect("GiST passes a SortSupport");
    if s.abbreviate {
        s.comparator = Some(compare_abbreviations);
        s.abbrev_converter = Some(abbreviate_key);
        s.abbrev_abort = Some(never_abort_abbreviation);
        s.abbrev_full_comparator = Some(compare_keys);
    } else {
        s.comparator = Some(compare_keys);
    }
}

thread_local! {
    /// The places of the keys this backend's sorts compared last (`OrderCache`).
    static PLACES: RefCell<OrderCache> = const { RefCell::new(OrderCache::new()) };
}

/// Two keys in build order: by their Morton codes, then by their bytes. Called on two keys whose
/// abbreviations (their codes) tie, it compares the bytes alone; called as the comparison itself
/// (no abbreviations, or a merge of runs, where PostgreSQL has dropped them), it takes the codes
/// from `PLACES`.
///
/// # Safety
/// `a` and `b` must be keys of this class (non-null varlena datums) and `ssup` the sort's
/// SortSupport, as the sort passes them.
#[pg_guard]
unsafe extern "C-unwind" fn compare_keys(
    a: pg_sys::Datum,
    b: pg_sys::Datum,
    ssup: pg_sys::SortSupport,
) -> std::ffi::c_int {
    // SAFETY: the caller's contract.
    let (a, b) = unsafe { (key_bytes(a), key_bytes(b)) };
    // SAFETY: the caller's contract; PostgreSQL clears `abbrev_converter` where it stops
    // abbreviating, and otherwise calls this only where two abbreviations tie.
    if unsafe { ssup.as_ref() }.is_some_and(|s| s.abbrev_converter.is_some()) {
        return a.cmp(b) as std::ffi::c_int;
    }
    let (pa, pb) = PLACES.with(|cache| {
        let mut cache = cache.borrow_mut();
        (cache.place(a), cache.place(b))
    });
    (pa, a).cmp(&(pb, b)) as std::ffi::c_int
}

/// A key's abbreviation: its Morton code.
///
/// # Safety
/// `key` must be a key of this class (a non-null varlena datum), as the sort passes it.
#[pg_guard]
unsafe extern "C-unwind" fn abbreviate_key(
    key: pg_sys::Datum,
    _ssup: pg_sys::SortSupport,
) -> pg_sys::Datum {
    // The whole code fits a datum, so abbreviations tie exactly where codes do.
    const { assert!(std::mem::size_of::<pg_sys::Datum>() == std::mem::size_of::<u64>()) };
    // SAFETY: the caller's contract.
    pg_sys::Datum::from(build_order(unsafe { key_bytes(key) }) as usize)
}

/// Two abbreviations (Morton codes) in order.
///
/// # Safety
/// None beyond the sort's: the datums are abbreviations made by `abbreviate_key`.
#[pg_guard]
unsafe extern "C-unwind" fn compare_abbreviations(
    a: pg_sys::Datum,
    b: pg_sys::Datum,
    _ssup: pg_sys::SortSupport,
) -> std::ffi::c_int {
    a.value().cmp(&b.value()) as std::ffi::c_int
}

/// The sort never gives up abbreviating: the codes are the order itself, not a prefix of it.
///
/// # Safety
/// None: it reads nothing.
#[pg_guard]
unsafe extern "C-unwind" fn never_abort_abbreviation(
    _count: std::ffi::c_int,
    _ssup: pg_sys::SortSupport,
) -> bool {
    false
}

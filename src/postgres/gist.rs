//! The GiST operator class `motion_features_ops`: support functions over `method::index_key`
//! boxes. The distance of an entry is a lower bound of `<~>` for everything below it, and leaf
//! entries ask for a recheck, so `ORDER BY features <~> q LIMIT k` through the index returns what a
//! sequential scan returns.

use pgrx::prelude::*;
use pgrx::{FromDatum, Internal, IntoDatum};

use super::errors::OrRaise;
use crate::method::features_view::FeaturesView;
use crate::method::index_key::{pick_split, IndexKey};

/// The key bytes of an entry's datum (index tuples may hold short or compressed varlenas).
unsafe fn key_of(datum: pg_sys::Datum) -> IndexKey {
    match unsafe { <&[u8]>::from_datum(datum, false) } {
        Some(bytes) => IndexKey::decode(bytes),
        None => IndexKey::everything(),
    }
}

unsafe fn entry(internal: &Internal) -> &pg_sys::GISTENTRY {
    unsafe { internal.get::<pg_sys::GISTENTRY>() }.expect("a GISTENTRY")
}

/// The entries of a GistEntryVector: offsets 1..n (offset 0 is unused).
unsafe fn entries(vector: &Internal) -> Vec<pg_sys::Datum> {
    unsafe {
        let v = vector
            .get::<pg_sys::GistEntryVector>()
            .expect("a GistEntryVector");
        let base = v.vector.as_ptr();
        (0..v.n as usize).map(|i| (*base.add(i)).key).collect()
    }
}

#[pg_extern(sql = false)]
fn motion_gist_compress(entry_in: Internal) -> Internal {
    unsafe {
        let e = entry(&entry_in);
        if !e.leafkey {
            return entry_in;
        }
        // A heap value: reduce it to its key.
        let bytes = <&[u8]>::from_datum(e.key, false).expect("a motion_features value");
        let key = IndexKey::of(&FeaturesView::parse(bytes).or_raise());
        let out =
            pg_sys::palloc(std::mem::size_of::<pg_sys::GISTENTRY>()) as *mut pg_sys::GISTENTRY;
        *out = pg_sys::GISTENTRY {
            key: key.encode().into_datum().expect("a key datum"),
            rel: e.rel,
            page: e.page,
            offset: e.offset,
            leafkey: false,
        };
        Internal::from(Some(pg_sys::Datum::from(out)))
    }
}

#[pg_extern(sql = false)]
fn motion_gist_union(vector: Internal, mut size: Internal) -> Vec<u8> {
    let keys: Vec<IndexKey> = unsafe { entries(&vector) }
        .into_iter()
        .map(|d| unsafe { key_of(d) })
        .collect();
    let union = keys
        .iter()
        .skip(1)
        .fold(keys[0].clone(), |acc, k| acc.union(k))
        .encode();
    unsafe {
        if let Some(s) = size.get_mut::<i32>() {
            *s = (union.len() + pg_sys::VARHDRSZ) as i32;
        }
    }
    union
}

#[pg_extern(sql = false)]
fn motion_gist_penalty(original: Internal, new: Internal, mut result: Internal) -> Internal {
    unsafe {
        let growth = key_of(entry(&original).key).growth(&key_of(entry(&new).key));
        if let Some(r) = result.get_mut::<f32>() {
            *r = if growth.is_finite() {
                growth as f32
            } else {
                f32::MAX
            };
        }
    }
    result
}

#[pg_extern(sql = false)]
fn motion_gist_picksplit(vector: Internal, mut split: Internal) -> Internal {
    unsafe {
        let datums = entries(&vector);
        // Offsets 1..n-1 hold the entries to split.
        let keys: Vec<IndexKey> = datums[1..].iter().map(|&d| key_of(d)).collect();
        let (left, right) = pick_split(&keys);
        let s = split
            .get_mut::<pg_sys::GIST_SPLITVEC>()
            .expect("a GIST_SPLITVEC");
        let side = |group: &[usize]| -> (*mut pg_sys::OffsetNumber, pg_sys::Datum) {
            let offsets =
                pg_sys::palloc(std::mem::size_of::<pg_sys::OffsetNumber>() * group.len().max(1))
                    as *mut pg_sys::OffsetNumber;
            for (k, &i) in group.iter().enumerate() {
                *offsets.add(k) = (i + 1) as pg_sys::OffsetNumber;
            }
            let union = group
                .iter()
                .skip(1)
                .fold(keys[group[0]].clone(), |acc, &i| acc.union(&keys[i]));
            (offsets, union.encode().into_datum().expect("a key datum"))
        };
        let (l, ld) = side(&left);
        let (r, rd) = side(&right);
        s.spl_left = l;
        s.spl_nleft = left.len() as i32;
        s.spl_ldatum = ld;
        s.spl_right = r;
        s.spl_nright = right.len() as i32;
        s.spl_rdatum = rd;
    }
    split
}

#[pg_extern(sql = false)]
fn motion_gist_same(a: &[u8], b: &[u8], mut result: Internal) -> Internal {
    unsafe {
        if let Some(r) = result.get_mut::<bool>() {
            *r = a == b;
        }
    }
    result
}

/// The strategy of the radius operator `<~|`.
const WITHIN_RADIUS: i16 = 2;

#[pg_extern(sql = false)]
fn motion_gist_consistent(
    entry_in: Internal,
    query: Internal,
    strategy: i16,
    _subtype: pg_sys::Oid,
    mut recheck: Internal,
) -> bool {
    unsafe {
        // Every match is rechecked on the heap row: the key only bounds the score.
        if let Some(r) = recheck.get_mut::<bool>() {
            *r = true;
        }
        if strategy != WITHIN_RADIUS {
            return true;
        }
        let (features, radius) = super::radius::radius_query(query.unwrap().expect("a query"));
        let key = key_of(entry(&entry_in).key);
        key.score_lower_bound(&FeaturesView::parse(&features).or_raise()) < radius
    }
}

#[pg_extern(sql = false)]
fn motion_gist_distance(
    entry_in: Internal,
    query: &[u8],
    _strategy: i16,
    _subtype: pg_sys::Oid,
    mut recheck: Internal,
) -> f64 {
    super::similarity::count_bound();
    unsafe {
        // Leaf keys bound their row's score from below too: the executor computes the real
        // <~> on the heap row and reorders.
        if let Some(r) = recheck.get_mut::<bool>() {
            *r = true;
        }
        // A bound under any model: walking the active tree with per-joint bounds from the boxes
        // was measured tighter (5,800 exact evaluations a query at 100k rows instead of 8,500,
        // with the path term in the score) but slower per entry (p50 119 ms against 106 ms).
        let key = key_of(entry(&entry_in).key);
        key.score_lower_bound(&FeaturesView::parse(query).or_raise())
    }
}

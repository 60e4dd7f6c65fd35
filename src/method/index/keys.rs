//! The keys' layout: a leaf's trajectory (with its value's codes and duration), an inner
//! entry's box (per sample, or per pair of samples where that costs it little), and what GiST
//! computes over them without allocating: the growth of a box (penalty) and the box covering
//! many keys (union).

use crate::method::coding::relations::CODE_BITS;
use crate::method::coding::skeleton::CODED_JOINT_COUNT;
use crate::method::value::format::{CODE_SAMPLES, TRAJECTORY_SAMPLES};
use crate::method::value::trajectory::SAMPLE_WIDTH;
use crate::method::value::view::FeaturesView;

pub const KEY_VERSION: u16 = 3;
pub(super) const HEADER: usize = 8;
/// The kind field of a leaf key (one value's trajectory), of a box, of a box of sample pairs,
/// and of a coded leaf key (one value's trajectory, codes and duration).
pub(super) const LEAF: usize = 0;
pub(super) const BOX: usize = 1;
pub(super) const PAIRS: usize = 2;
pub(super) const CODED_LEAF: usize = 3;
/// Codes a coded leaf keeps: every coded joint's code samples.
const CODES: usize = CODED_JOINT_COUNT * CODE_SAMPLES;
/// Bytes of a coded leaf's codes, `CODE_BITS` bits each, packed.
pub(super) const PACKED_CODES: usize = (CODES * CODE_BITS as usize).div_ceil(8);
/// Bytes of a coded leaf's duration: its value's frames (u32) and frame rate (f32).
pub(super) const DURATION: usize = 8;
/// Trajectory samples a row of a box of sample pairs covers.
pub const STRIDE: usize = 2;
/// A box is stored as a box of sample pairs when that widens it by at most this share of its
/// spread: 0.25 kept the insert of a take with the index present under three times the insert
/// without it, with most of 0.1's gain in search (bench/results/index_tuning.md, "Boxes of
/// sample pairs").
pub const COARSE_SLACK: f64 = 0.25;
/// Cells of a box's minima (or maxima) at the stored trajectory's sample count.
const CELLS: usize = TRAJECTORY_SAMPLES * SAMPLE_WIDTH;

/// A key's header fields, read without copying its body.
pub(super) struct Header {
    pub(super) samples: usize,
    pub(super) kind: usize,
}

impl Header {
    /// The header of a well-formed key of this build, or `None` (a key that covers everything).
    pub(super) fn read(bytes: &[u8]) -> Option<Header> {
        if bytes.len() < HEADER {
            return None;
        }
        let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]) as usize;
        let (samples, width, kind) = (u16_at(2), u16_at(4), u16_at(6));
        let body = match kind {
            LEAF => samples * SAMPLE_WIDTH,
            BOX => 2 * samples * SAMPLE_WIDTH,
            CODED_LEAF => samples * SAMPLE_WIDTH + PACKED_CODES + DURATION,
            _ => 2 * samples / STRIDE * SAMPLE_WIDTH,
        };
        (u16_at(0) == KEY_VERSION as usize
            && width == SAMPLE_WIDTH
            && kind <= CODED_LEAF
            && (1..=TRAJECTORY_SAMPLES).contains(&samples)
            && (kind != PAIRS || samples.is_multiple_of(STRIDE))
            && bytes.len() == HEADER + body)
            .then_some(Header { samples, kind })
    }
}

pub(super) fn header(samples: usize, kind: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER + 2 * samples * SAMPLE_WIDTH);
    out.extend_from_slice(&KEY_VERSION.to_le_bytes());
    out.extend_from_slice(&(samples as u16).to_le_bytes());
    out.extend_from_slice(&(SAMPLE_WIDTH as u16).to_le_bytes());
    out.extend_from_slice(&(kind as u16).to_le_bytes());
    out
}

/// Bytes read as the i8 they store.
pub(super) fn as_i8(bytes: &[u8]) -> &[i8] {
    // SAFETY: i8 and u8 have the same size and alignment, and every bit pattern is valid.
    unsafe { std::slice::from_raw_parts(bytes.as_ptr() as *const i8, bytes.len()) }
}

/// The key a leaf entry keeps for one value: its trajectory, then its codes and its duration
/// (frames and frame rate), so that a scan learns at the leaf, without reading the row, when the
/// tree must reject the pair (`PreparedQuery::score_lower_bound`) and whether the row lasts as
/// long as `~@` asks. A value restricted to a part (a query, never indexed), or whose speeds are
/// not all finite and non-negative (none that pg_motion computes), keeps its trajectory alone,
/// which bounds it by that alone.
pub fn leaf_key(value: &FeaturesView) -> Vec<u8> {
    let t = value.trajectory();
    let coded = value.part.is_none() && value.speed.iter().all(|v| v.is_finite() && *v >= 0.0);
    let kind = if coded { CODED_LEAF } else { LEAF };
    let mut out = header(t.len() / SAMPLE_WIDTH, kind);
    out.extend(t.iter().map(|&v| v as u8));
    if coded {
        let mut packed = [0u8; PACKED_CODES];
        for (i, &code) in (0..CODED_JOINT_COUNT)
            .flat_map(|slot| value.codes(slot))
            .enumerate()
        {
            let bit = i * CODE_BITS as usize;
            let word = ((code as u16) & ((1 << CODE_BITS) - 1)) << (bit % 8);
            packed[bit / 8] |= word as u8;
            if let Some(next) = packed.get_mut(bit / 8 + 1) {
                *next |= (word >> 8) as u8;
            }
        }
        out.extend_from_slice(&packed);
        out.extend_from_slice(&value.frames.to_le_bytes());
        out.extend_from_slice(&value.fps.to_le_bytes());
    }
    out
}

/// What a coded leaf key keeps besides its trajectory.
pub(super) struct LeafCodes<'a> {
    packed: &'a [u8],
    pub(super) frames: u32,
    pub(super) fps: f32,
}

impl<'a> LeafCodes<'a> {
    /// The codes and duration of a coded leaf key of `samples` trajectory samples (its header
    /// read and checked).
    pub(super) fn of(key: &'a [u8], samples: usize) -> LeafCodes<'a> {
        let at = HEADER + samples * SAMPLE_WIDTH;
        let (packed, duration) = key[at..].split_at(PACKED_CODES);
        let word = |o: usize| {
            [
                duration[o],
                duration[o + 1],
                duration[o + 2],
                duration[o + 3],
            ]
        };
        LeafCodes {
            packed,
            frames: u32::from_le_bytes(word(0)),
            fps: f32::from_le_bytes(word(4)),
        }
    }

    /// Joint slot `slot`'s code samples, as `FeaturesView::codes` gives them.
    pub(super) fn codes(&self, slot: usize) -> [u8; CODE_SAMPLES] {
        let mut out = [0u8; CODE_SAMPLES];
        for (k, code) in out.iter_mut().enumerate() {
            let bit = (slot * CODE_SAMPLES + k) * CODE_BITS as usize;
            let low = self.packed[bit / 8] as u16;
            let high = self.packed.get(bit / 8 + 1).copied().unwrap_or(0) as u16;
            *code = (((high << 8 | low) >> (bit % 8)) & ((1 << CODE_BITS) - 1)) as u8;
        }
        out
    }
}

/// A box on the stack: its rows (one a sample, or one a pair of samples when `stride` is 2) of
/// minima and maxima, in the first `cells()` cells.
#[derive(Clone)]
struct Rows {
    samples: usize,
    stride: usize,
    min: [i8; CELLS],
    max: [i8; CELLS],
}

impl Rows {
    fn cells(&self) -> usize {
        self.samples / self.stride * SAMPLE_WIDTH
    }

    /// The same box at half the time resolution (itself when it already is).
    fn paired(&self) -> Rows {
        if self.stride == STRIDE {
            return self.clone();
        }
        let mut out = Rows {
            samples: self.samples,
            stride: STRIDE,
            min: [0; CELLS],
            max: [0; CELLS],
        };
        let cells = out.cells();
        let pairs = (self.min[..self.cells()].chunks_exact(STRIDE * SAMPLE_WIDTH))
            .zip(self.max[..self.cells()].chunks_exact(STRIDE * SAMPLE_WIDTH));
        for (row, (lo, hi)) in pairs.enumerate() {
            let at = row * SAMPLE_WIDTH;
            for c in 0..SAMPLE_WIDTH {
                out.min[at + c] = lo[c].min(lo[SAMPLE_WIDTH + c]);
                out.max[at + c] = hi[c].max(hi[SAMPLE_WIDTH + c]);
            }
        }
        debug_assert!(cells <= CELLS);
        out
    }

    /// Sum of the widths over the samples the box covers (a row of pairs counts for each).
    fn spread(&self) -> i64 {
        let c = self.cells();
        union_spread(
            &self.min[..c],
            &self.max[..c],
            &self.min[..c],
            &self.max[..c],
        ) as i64
            * self.stride as i64
    }

    /// Widens this box to cover `other` too (a box of the same resolution).
    fn cover(&mut self, other: &Rows) {
        let c = self.cells();
        let lows = self.min[..c].iter_mut().zip(&other.min[..c]);
        lows.for_each(|(x, &y)| *x = (*x).min(y));
        let highs = self.max[..c].iter_mut().zip(&other.max[..c]);
        highs.for_each(|(x, &y)| *x = (*x).max(y));
    }

    /// This box and `other` at one resolution (pairs where either is).
    fn common(self, other: Rows) -> (Rows, Rows) {
        if self.stride == other.stride {
            (self, other)
        } else {
            (self.paired(), other.paired())
        }
    }

    /// The box as it is stored: as a box of sample pairs where that widens it by at most
    /// `COARSE_SLACK` of its spread.
    fn encode(&self) -> Vec<u8> {
        let kept = if self.stride == 1 {
            let paired = self.paired();
            let fine = self.spread();
            if fine > 0 && paired.spread() as f64 <= fine as f64 * (1.0 + COARSE_SLACK) {
                paired
            } else {
                self.clone()
            }
        } else {
            self.clone()
        };
        let mut out = header(kept.samples, if kept.stride == 1 { BOX } else { PAIRS });
        let c = kept.cells();
        out.extend(kept.min[..c].iter().map(|&v| v as u8));
        out.extend(kept.max[..c].iter().map(|&v| v as u8));
        out
    }
}

/// The box of a key (a leaf key as the box of zero size around its trajectory), or `None` for a
/// key that covers everything.
fn rows_of(bytes: &[u8]) -> Option<Rows> {
    let h = Header::read(bytes)?;
    let body = as_i8(&bytes[HEADER..]);
    let mut rows = Rows {
        samples: h.samples,
        stride: if h.kind == PAIRS { STRIDE } else { 1 },
        min: [0; CELLS],
        max: [0; CELLS],
    };
    let cells = rows.cells();
    // A leaf's box has no size: its trajectory is both its minima and its maxima.
    let highs = if h.kind == LEAF || h.kind == CODED_LEAF {
        0
    } else {
        cells
    };
    rows.min[..cells].copy_from_slice(&body[..cells]);
    rows.max[..cells].copy_from_slice(&body[highs..highs + cells]);
    Some(rows)
}

/// A box key, decoded: what picksplit works on (a leaf key reads as the box of zero size around
/// its trajectory).
#[derive(Clone, Debug, PartialEq)]
pub struct IndexKey {
    /// Trajectory samples of the values below.
    pub samples: usize,
    /// Samples a row covers: 1, or `STRIDE` for a box of sample pairs.
    pub stride: usize,
    pub min: Vec<i8>,
    pub max: Vec<i8>,
}

impl IndexKey {
    /// The key that covers everything.
    pub fn everything() -> Self {
        IndexKey {
            samples: 0,
            stride: 1,
            min: Vec::new(),
            max: Vec::new(),
        }
    }

    /// The box of zero size around one value's trajectory.
    pub fn of(value: &FeaturesView) -> Self {
        IndexKey::decode(&leaf_key(value))
    }

    pub fn covers_everything(&self) -> bool {
        self.samples == 0
    }

    fn rows(&self) -> Rows {
        let mut r = Rows {
            samples: self.samples,
            stride: self.stride,
            min: [0; CELLS],
            max: [0; CELLS],
        };
        r.min[..self.min.len()].copy_from_slice(&self.min);
        r.max[..self.max.len()].copy_from_slice(&self.max);
        r
    }

    fn from_rows(r: &Rows) -> Self {
        IndexKey {
            samples: r.samples,
            stride: r.stride,
            min: r.min[..r.cells()].to_vec(),
            max: r.max[..r.cells()].to_vec(),
        }
    }

    /// The same box at half the time resolution.
    pub fn paired(&self) -> Self {
        if self.covers_everything() {
            return self.clone();
        }
        Self::from_rows(&self.rows().paired())
    }

    /// The box as it is stored (at half the time resolution where that costs it little).
    pub fn encode(&self) -> Vec<u8> {
        if self.covers_everything() {
            return header(0, BOX);
        }
        self.rows().encode()
    }

    /// Decodes a key (a leaf key as its box); anything malformed reads as the key that covers
    /// everything, which keeps every answer correct (only slower).
    pub fn decode(bytes: &[u8]) -> Self {
        rows_of(bytes).map_or_else(Self::everything, |r| Self::from_rows(&r))
    }

    /// The smallest key covering both (at the coarser of their resolutions).
    pub fn union(&self, other: &IndexKey) -> IndexKey {
        if self.covers_everything() || other.covers_everything() || self.samples != other.samples {
            return Self::everything();
        }
        let (mut u, b) = self.rows().common(other.rows());
        u.cover(&b);
        Self::from_rows(&u)
    }

    /// Sum of the box's widths over the samples it covers: how much the key spreads.
    pub fn spread(&self) -> f64 {
        if self.covers_everything() {
            return f64::INFINITY;
        }
        self.rows().spread() as f64
    }

    /// How much covering `other` too would widen this key (GiST's penalty).
    pub fn growth(&self, other: &IndexKey) -> f64 {
        if self.covers_everything() {
            return 0.0;
        }
        let grown = self.union(other);
        if grown.covers_everything() {
            return f64::INFINITY;
        }
        grown.spread() - self.paired_like(&grown).spread()
    }

    /// This key at the resolution of `like`.
    fn paired_like(&self, like: &IndexKey) -> IndexKey {
        if like.stride == self.stride {
            self.clone()
        } else {
            self.paired()
        }
    }
}

/// `IndexKey::decode(original).growth(&IndexKey::decode(new))`, read straight from the keys'
/// bytes: GiST asks it of every entry on every page an insert passes, so it allocates nothing.
/// The growth of a box is how far the new key reaches below its minima and above its maxima,
/// over the samples they cover.
pub fn growth_of(original: &[u8], new: &[u8]) -> f64 {
    let Some(o) = rows_of(original) else {
        return 0.0;
    };
    let Some(n) = rows_of(new).filter(|n| n.samples == o.samples) else {
        return f64::INFINITY;
    };
    let (o, n) = o.common(n);
    let c = o.cells();
    ((excess(&o.min[..c], &n.min[..c]) + excess(&n.max[..c], &o.max[..c])) as i64 * o.stride as i64)
        as f64
}

/// `sum(max(0, a - b))` over two byte rows of one key layout (at most 1,632 cells of at most
/// 255 each, so an i32 holds it).
fn excess(a: &[i8], b: &[i8]) -> i32 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above (the check is cached after the first).
        return unsafe { excess_avx2(a, b) };
    }
    excess_portable(a, b)
}

/// The same code compiled for AVX2: GiST's penalty, which an insert asks of every entry of every
/// page it passes, is most of this sum (perf over one-hour takes cut with the index present).
///
/// # Safety
/// The CPU must have AVX2 (`is_x86_feature_detected!("avx2")`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn excess_avx2(a: &[i8], b: &[i8]) -> i32 {
    excess_portable(a, b)
}

#[inline(always)]
fn excess_portable(a: &[i8], b: &[i8]) -> i32 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (x as i16 - y as i16).max(0) as i32)
        .sum()
}

/// `sum(max(a, b) - min(c, d))` over four byte rows: the spread of the union of two boxes.
pub(super) fn union_spread(amin: &[i8], amax: &[i8], bmin: &[i8], bmax: &[i8]) -> i32 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { union_spread_avx2(amin, amax, bmin, bmax) };
    }
    union_spread_portable(amin, amax, bmin, bmax)
}

/// The same code compiled for AVX2 (a page split compares every pair of its keys).
///
/// # Safety
/// The CPU must have AVX2 (`is_x86_feature_detected!("avx2")`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn union_spread_avx2(amin: &[i8], amax: &[i8], bmin: &[i8], bmax: &[i8]) -> i32 {
    union_spread_portable(amin, amax, bmin, bmax)
}

#[inline(always)]
fn union_spread_portable(amin: &[i8], amax: &[i8], bmin: &[i8], bmax: &[i8]) -> i32 {
    amin.iter()
        .zip(bmin)
        .zip(amax.iter().zip(bmax))
        .map(|((&lo1, &lo2), (&hi1, &hi2))| (hi1.max(hi2) as i16 - lo1.min(lo2) as i16) as i32)
        .sum()
}

/// The encoded box covering every key of `keys` (as `IndexKey::union` of their decodings, folded,
/// and stored as `IndexKey::encode` stores it), made in one pass over their bytes.
pub fn union_of<'a>(keys: impl IntoIterator<Item = &'a [u8]>) -> Vec<u8> {
    let mut keys = keys.into_iter();
    let Some(mut acc) = keys.next().and_then(rows_of) else {
        return IndexKey::everything().encode();
    };
    for key in keys {
        let Some(k) = rows_of(key).filter(|k| k.samples == acc.samples) else {
            return IndexKey::everything().encode();
        };
        let (a, k) = acc.common(k);
        acc = a;
        acc.cover(&k);
    }
    acc.encode()
}

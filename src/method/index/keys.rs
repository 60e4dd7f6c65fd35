//! The keys' layout: a leaf's trajectory (with its value's codes and duration), an inner
//! entry's box (per sample, or per pair of samples where that costs it little), and what GiST
//! computes over them without allocating: the growth of a box (penalty) and the box covering
//! many keys (union).

use crate::method::coding::relations::CODE_BITS;
use crate::method::coding::skeleton::CODED_JOINT_COUNT;
use crate::method::value::format::{CODE_SAMPLES, TRAJECTORY_SAMPLES};
use crate::method::value::recording::VectorUnit;
use crate::method::value::trajectory::SAMPLE_WIDTH;
use crate::method::value::view::FeaturesView;

pub const KEY_VERSION: u16 = 3;
pub(super) const HEADER: usize = 8;
/// The kind field of a leaf key (one value's trajectory), of a box, of a box of sample pairs,
/// of a coded leaf key (one value's trajectory, codes and duration), and of a packed leaf key (a
/// coded leaf whose trajectory keeps, for each coordinate, its least value and each sample's
/// offset from it in as few bits as the coordinate's range needs).
pub(super) const LEAF: usize = 0;
pub(super) const BOX: usize = 1;
pub(super) const PAIRS: usize = 2;
pub(super) const CODED_LEAF: usize = 3;
pub(super) const PACKED_LEAF: usize = 4;
/// Codes a coded leaf keeps: every coded joint's code samples.
const CODES: usize = CODED_JOINT_COUNT * CODE_SAMPLES;
/// Bytes of a coded leaf's codes, `CODE_BITS` bits each, packed.
pub(super) const PACKED_CODES: usize = (CODES * CODE_BITS as usize).div_ceil(8);
/// Bytes of a coded leaf's duration: its value's frames (u32) and frame rate (f32).
pub(super) const DURATION: usize = 8;
/// A packed leaf's widest offset: 8 bits, an i8 coordinate's whole range.
const WIDEST: usize = 8;
/// Trajectory samples a row of a box of sample pairs covers.
pub const STRIDE: usize = 2;
/// A box is stored as a box of sample pairs when that widens it by at most this share of its
/// spread: 0.25 kept the insert of a take with the index present under three times the insert
/// without it, with most of 0.1's gain in search (bench/results/index_tuning.md, "Boxes of
/// sample pairs").
pub const COARSE_SLACK: f64 = 0.25;
/// Cells of a box's minima (or maxima) at the stored trajectory's sample count.
const CELLS: usize = TRAJECTORY_SAMPLES * SAMPLE_WIDTH;
/// Room for a leaf's trajectory decoded and the padding after it that a DTW reading it in place
/// needs (`PADDING`), which also holds the padding lanes of its last sample's row as a packed
/// leaf is unpacked (`unpack_sixteen`).
pub(super) type LeafBuffer = [i8; LEAF_BUFFER];
pub(super) const LEAF_BUFFER: usize = CELLS + crate::method::distance::trajectory::PADDING;
/// Lanes a packed leaf's row is unpacked in: the coordinates padded to whole vectors of 16, as
/// the DTWs that read it compare them.
const UNPACK_LANES: usize = crate::method::distance::trajectory::LANES;

/// Bytes of a packed leaf's coordinate widths: a nibble each.
const WIDTHS: usize = SAMPLE_WIDTH.div_ceil(2);

/// Width in bits of coordinate `c`'s offsets in a packed leaf's `widths` bytes.
fn width_of(widths: &[u8], c: usize) -> usize {
    ((widths[c / 2] >> (4 * (c % 2))) & 15) as usize
}

/// Bytes of a packed leaf's trajectory whose widths bytes are `widths` (`None` for a width
/// over `WIDEST` or a padding nibble that is not 0, a damaged key). The header reads it for
/// every packed leaf a scan bounds, so the widths are summed byte by byte.
fn packed_size(widths: &[u8], samples: usize) -> Option<usize> {
    let (mut sum, mut widest) = (0usize, 0u8);
    for &byte in widths {
        let (low, high) = (byte & 15, byte >> 4);
        widest = widest.max(low).max(high);
        sum += (low + high) as usize;
    }
    let padding = if SAMPLE_WIDTH % 2 == 1 {
        widths[WIDTHS - 1] >> 4
    } else {
        0
    };
    if widest as usize > WIDEST || padding != 0 {
        return None;
    }
    let offsets = if samples.is_multiple_of(8) {
        sum * samples / 8
    } else {
        (0..SAMPLE_WIDTH)
            .map(|c| (samples * width_of(widths, c)).div_ceil(8))
            .sum()
    };
    Some(SAMPLE_WIDTH + WIDTHS + offsets)
}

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
            PACKED_LEAF => {
                let widths = bytes.get(HEADER + SAMPLE_WIDTH..HEADER + SAMPLE_WIDTH + WIDTHS)?;
                packed_size(widths, samples)? + PACKED_CODES + DURATION
            }
            _ => 2 * samples / STRIDE * SAMPLE_WIDTH,
        };
        (u16_at(0) == KEY_VERSION as usize
            && width == SAMPLE_WIDTH
            && kind <= PACKED_LEAF
            && (1..=TRAJECTORY_SAMPLES).contains(&samples)
            && (kind != PAIRS || samples.is_multiple_of(STRIDE))
            && bytes.len() == HEADER + body)
            .then_some(Header { samples, kind })
    }

    /// Whether the key is a leaf's (one value), of any of the leaf layouts.
    pub(super) fn is_leaf(&self) -> bool {
        matches!(self.kind, LEAF | CODED_LEAF | PACKED_LEAF)
    }

    /// Whether the key is a leaf's that keeps its value's codes and duration.
    pub(super) fn has_codes(&self) -> bool {
        matches!(self.kind, CODED_LEAF | PACKED_LEAF)
    }
}

/// The lanes of each trajectory sample a reader of a leaf needs: `width` lanes (16, 32, 48 or
/// 64) from `start`, within the 64 a sample is unpacked in. A part query's bound reads only its
/// joints' coordinates, and unpacking only those costs a packed leaf's scan less.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Lanes {
    pub start: usize,
    pub width: usize,
}

impl Lanes {
    /// Every coordinate.
    pub const ALL: Lanes = Lanes {
        start: 0,
        width: UNPACK_LANES,
    };

    /// The fewest whole vectors of 16 lanes that hold every coordinate `needed` sets, as the
    /// DTWs window their weights (every lane where none is).
    pub fn covering(needed: &[bool; SAMPLE_WIDTH]) -> Lanes {
        let mut lanes = [false; UNPACK_LANES];
        lanes[..SAMPLE_WIDTH].copy_from_slice(needed);
        let (start, width) = crate::method::distance::trajectory::lanes_holding(&lanes);
        Lanes { start, width }
    }
}

/// How many cells of `buffer` leaf key `key`'s trajectory (header `h`) fills there: a packed
/// leaf's decoded as `leaf_trajectory` decodes it, a leaf of the layouts before packing copied,
/// so that the `PADDING` bytes after it let a DTW read it in place. `None` as for
/// `leaf_trajectory`.
pub(super) fn leaf_trajectory_in(
    key: &[u8],
    h: &Header,
    buffer: &mut LeafBuffer,
    lanes: Lanes,
) -> Option<usize> {
    let n = h.samples * SAMPLE_WIDTH;
    if h.kind != PACKED_LEAF {
        buffer[..n].copy_from_slice(as_i8(&key[HEADER..HEADER + n]));
        return Some(n);
    }
    leaf_trajectory(key, h, buffer, lanes).map(<[i8]>::len)
}

/// The trajectory of leaf key `key` (header `h`, read from it by `Header::read`): its bytes as
/// they are, or a packed leaf's decoded into `buffer`; `None` for a packed leaf whose offsets
/// reach past an i8 (a damaged key). A packed leaf of sixteen samples is decoded in `lanes`
/// alone: each sample's other coordinates are then left as they were or zero, never read by a
/// caller that asked for those lanes.
pub(super) fn leaf_trajectory<'a>(
    key: &'a [u8],
    h: &Header,
    buffer: &'a mut LeafBuffer,
    lanes: Lanes,
) -> Option<&'a [i8]> {
    debug_assert!(h.is_leaf());
    let (samples, n) = (h.samples, h.samples * SAMPLE_WIDTH);
    let body = &key[HEADER..];
    if h.kind != PACKED_LEAF {
        return Some(as_i8(&body[..n]));
    }
    let (least, rest) = body.split_at(SAMPLE_WIDTH);
    let (widths, offsets) = rest.split_at(WIDTHS);
    let least: &[u8; SAMPLE_WIDTH] = least.try_into().ok()?;
    // The header checked the key's length, so the codes and duration (more than eight bytes)
    // follow the offsets: eight bytes read from any offset stay within the key.
    const { assert!(PACKED_CODES + DURATION >= 8) };
    let unpacked = if samples == TRAJECTORY_SAMPLES {
        unpack_sixteen(least, widths, offsets, lanes, buffer)
    } else {
        unpack_any(least, widths, offsets, samples, buffer)
    };
    unpacked.then_some(&buffer[..n])
}

/// Unpacks a packed leaf's offsets of `samples` samples into `buffer`, one bit field at a time;
/// false where a value reaches past 127.
pub(super) fn unpack_any(
    least: &[u8; SAMPLE_WIDTH],
    widths: &[u8],
    mut offsets: &[u8],
    samples: usize,
    buffer: &mut LeafBuffer,
) -> bool {
    let mut fits = true;
    for (c, &base) in least.iter().enumerate() {
        let w = width_of(widths, c);
        let (these, more) = offsets.split_at((samples * w).div_ceil(8));
        offsets = more;
        for t in 0..samples {
            let bit = t * w;
            let byte = |k: usize| these.get(k).copied().unwrap_or(0) as u32;
            let offset = ((byte(bit / 8) | byte(bit / 8 + 1) << 8) >> (bit % 8)) & ((1 << w) - 1);
            let value = base as i8 as i32 + offset as i32;
            fits &= value <= i8::MAX as i32;
            buffer[t * SAMPLE_WIDTH + c] = value as i8;
        }
    }
    fits
}

/// `unpack_any` for sixteen samples, in `lanes` of each sample alone: the lanes' coordinates'
/// four quarters are read first, then each sample's row is made from them lane by lane, which
/// compiles to vector shifts (the fields' widths differ from lane to lane). Needs eight readable
/// bytes past the offsets (a packed leaf's codes and duration follow them). False where a value
/// in the lanes reaches past 127.
fn unpack_sixteen(
    least: &[u8; SAMPLE_WIDTH],
    widths: &[u8],
    offsets: &[u8],
    lanes: Lanes,
    buffer: &mut LeafBuffer,
) -> bool {
    // SAFETY: `detected` gives a unit the processor has.
    unsafe {
        unpack_sixteen_with(
            VectorUnit::detected(),
            least,
            widths,
            offsets,
            lanes,
            buffer,
        )
    }
}

/// `unpack_sixteen` by the code compiled for `unit`, with the lane count a constant the
/// compiler unrolls.
///
/// # Safety
/// The processor must have `unit` (`VectorUnit::available`).
pub(super) unsafe fn unpack_sixteen_with(
    unit: VectorUnit,
    least: &[u8; SAMPLE_WIDTH],
    widths: &[u8],
    offsets: &[u8],
    lanes: Lanes,
    buffer: &mut LeafBuffer,
) -> bool {
    assert!(
        lanes.width >= 16
            && lanes.width.is_multiple_of(16)
            && lanes.start + lanes.width <= UNPACK_LANES,
        "whole vectors within a sample's lanes"
    );
    let start = lanes.start;
    macro_rules! by_unit {
        ($L:expr) => {
            match unit {
                // SAFETY: the caller's contract: the processor has the unit.
                #[cfg(target_arch = "x86_64")]
                VectorUnit::Avx512 => unsafe {
                    unpack_sixteen_avx512::<$L>(least, widths, offsets, start, buffer)
                },
                // SAFETY: as above.
                #[cfg(target_arch = "x86_64")]
                VectorUnit::Avx2 => unsafe {
                    unpack_sixteen_avx2::<$L>(least, widths, offsets, start, buffer)
                },
                VectorUnit::Baseline => {
                    unpack_sixteen_portable::<$L>(least, widths, offsets, start, buffer)
                }
            }
        };
    }
    match lanes.width {
        16 => by_unit!(16),
        32 => by_unit!(32),
        48 => by_unit!(48),
        _ => by_unit!(UNPACK_LANES),
    }
}

/// The same code compiled for AVX-512, whose lanes are twice as many and which narrows 32-bit
/// lanes to bytes in one instruction.
///
/// # Safety
/// The CPU must have the AVX-512 subsets `VectorUnit::Avx512` names.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq")]
unsafe fn unpack_sixteen_avx512<const L: usize>(
    least: &[u8; SAMPLE_WIDTH],
    widths: &[u8],
    offsets: &[u8],
    start: usize,
    buffer: &mut LeafBuffer,
) -> bool {
    unpack_sixteen_portable::<L>(least, widths, offsets, start, buffer)
}

/// The same code compiled for AVX2, whose shifts take a count per lane.
///
/// # Safety
/// The CPU must have AVX2 (`is_x86_feature_detected!("avx2")`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn unpack_sixteen_avx2<const L: usize>(
    least: &[u8; SAMPLE_WIDTH],
    widths: &[u8],
    offsets: &[u8],
    start: usize,
    buffer: &mut LeafBuffer,
) -> bool {
    unpack_sixteen_portable::<L>(least, widths, offsets, start, buffer)
}

/// The lanes `start..start + L` (within `UNPACK_LANES`) of each of the sixteen samples.
#[inline(always)]
fn unpack_sixteen_portable<const L: usize>(
    least: &[u8; SAMPLE_WIDTH],
    widths: &[u8],
    offsets: &[u8],
    start: usize,
    buffer: &mut LeafBuffer,
) -> bool {
    // Four samples' fields make a quarter of a coordinate's offsets, at most 4 x 8 bits: each
    // quarter is a u32 lane (eight or sixteen to a vector).
    const QUARTER: usize = TRAJECTORY_SAMPLES / 4;
    let mut quarters = [[0u32; L]; 4];
    let mut width = [0u32; L];
    let mut base = [0i32; L];
    // The coordinates before the lanes: their offsets' bytes are passed over.
    let mut at: usize = (0..start).map(|c| 2 * width_of(widths, c)).sum();
    for (lane, c) in (start..SAMPLE_WIDTH.min(start + L)).enumerate() {
        let w = width_of(widths, c);
        // Samples 0 to 7 take the coordinate's first w bytes, 8 to 15 the next w.
        let word = |o: usize| u64::from_le_bytes(offsets[o..o + 8].try_into().unwrap());
        let (first, second) = (word(at), word(at + w));
        let half = 4 * w as u32;
        quarters[0][lane] = first as u32;
        quarters[1][lane] = (first >> half) as u32;
        quarters[2][lane] = second as u32;
        quarters[3][lane] = (second >> half) as u32;
        (width[lane], base[lane]) = (w as u32, least[c] as i8 as i32);
        at += 2 * w;
    }
    let mut highest = [i32::MIN; L];
    for (q, quarter) in quarters.iter().enumerate() {
        for k in 0..QUARTER {
            // A row of the lanes: those past the coordinates (zero) run into the next sample's
            // cells (or the buffer's spare room), which the next row then writes where they are
            // its lanes too.
            let out = &mut buffer[(q * QUARTER + k) * SAMPLE_WIDTH + start..][..L];
            for c in 0..L {
                let mask = (1u32 << width[c]) - 1;
                let value = base[c] + ((quarter[c] >> (k as u32 * width[c])) & mask) as i32;
                highest[c] = highest[c].max(value);
                out[c] = value as i8;
            }
        }
    }
    let highest = highest.iter().fold(i32::MIN, |a, &b| a.max(b));
    highest <= i8::MAX as i32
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
    let samples = t.len() / SAMPLE_WIDTH;
    let coded = value.part.is_none() && value.speed.iter().all(|v| v.is_finite() && *v >= 0.0);
    let packed = coded.then(|| packed_trajectory(t)).flatten();
    let kind = match (coded, &packed) {
        (false, _) => LEAF,
        (true, None) => CODED_LEAF,
        (true, Some(_)) => PACKED_LEAF,
    };
    let mut out = header(samples, kind);
    match packed {
        Some(bytes) => out.extend_from_slice(&bytes),
        None => out.extend(t.iter().map(|&v| v as u8)),
    }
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

/// A trajectory as a packed leaf keeps it: each coordinate's least value (i8), each
/// coordinate's width in bits (a nibble: the fewest that hold its range), then each coordinate's
/// offsets from its least value, sample after sample, in that many bits each; or `None` where
/// that would not be smaller than the trajectory itself. A trajectory has at most 16 samples.
fn packed_trajectory(t: &[i8]) -> Option<Vec<u8>> {
    let samples = t.len() / SAMPLE_WIDTH;
    // Each coordinate's least and greatest value, a sample's row at a time (the loop vectorises).
    let (mut least, mut most) = ([i8::MAX; SAMPLE_WIDTH], [i8::MIN; SAMPLE_WIDTH]);
    for row in t.chunks_exact(SAMPLE_WIDTH) {
        for c in 0..SAMPLE_WIDTH {
            (least[c], most[c]) = (least[c].min(row[c]), most[c].max(row[c]));
        }
    }
    let widths: [usize; SAMPLE_WIDTH] = std::array::from_fn(|c| {
        let range = (most[c] as i16 - least[c] as i16) as u16;
        (u16::BITS - range.leading_zeros()) as usize
    });
    let size = SAMPLE_WIDTH
        + WIDTHS
        + widths
            .iter()
            .map(|w| (samples * w).div_ceil(8))
            .sum::<usize>();
    if samples == 0 || size >= t.len() {
        return None;
    }
    let mut out = Vec::with_capacity(size);
    out.extend(least.iter().map(|&v| v as u8));
    out.extend((0..WIDTHS).map(|k| {
        let high = widths.get(2 * k + 1).copied().unwrap_or(0);
        (widths[2 * k] | high << 4) as u8
    }));
    for (c, &w) in widths.iter().enumerate() {
        // Samples 0 to 7 fill one word, 8 to 15 the next (at most 8 x 8 bits each), joined once.
        let mut halves = [0u64; 2];
        for (s, row) in t.chunks_exact(SAMPLE_WIDTH).enumerate() {
            halves[s / 8] |= ((row[c] as i16 - least[c] as i16) as u64) << (s % 8 * w);
        }
        let bits = halves[0] as u128 | (halves[1] as u128) << (8 * w);
        out.extend_from_slice(&bits.to_le_bytes()[..(samples * w).div_ceil(8)]);
    }
    Some(out)
}

/// What a coded leaf key keeps besides its trajectory.
pub(super) struct LeafCodes<'a> {
    packed: &'a [u8],
    pub(super) frames: u32,
    pub(super) fps: f32,
}

impl<'a> LeafCodes<'a> {
    /// The codes and duration of a coded or packed leaf key (its header read and checked): the
    /// key's last bytes.
    pub(super) fn of(key: &'a [u8]) -> LeafCodes<'a> {
        let at = key.len() - PACKED_CODES - DURATION;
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
    if h.is_leaf() {
        // A leaf's box has no size: its trajectory is both its minima and its maxima.
        let mut buffer: LeafBuffer = [0; LEAF_BUFFER];
        let t = leaf_trajectory(bytes, &h, &mut buffer, Lanes::ALL)?;
        rows.min[..cells].copy_from_slice(t);
        rows.max[..cells].copy_from_slice(t);
    } else {
        rows.min[..cells].copy_from_slice(&body[..cells]);
        rows.max[..cells].copy_from_slice(&body[cells..2 * cells]);
    }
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

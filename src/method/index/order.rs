//! The order a sorted build lays leaves out in (`CREATE INDEX` and `REINDEX` through the class's
//! sort support): rows next to each other in it share a page, and pages next to each other share
//! a parent, so the order should keep together what moves alike. Any order gives a valid index
//! (every key still bounds every row below it); a good one gives tight boxes.
//!
//! A row's place is a Morton code (bits interleaved, most significant first) of eight numbers:
//! its trajectory's projections on the eight directions along which the development clips'
//! trajectories vary most, each source of them weighing alike (their principal components,
//! `order_basis.rs`, which tools/learn_build_order.py learns). Rows close in those directions
//! are close in the whole trajectory the bound reads, so a page of consecutive rows holds motions
//! alike. Against the order before it (eight summaries of posture and travel), new clips bound a
//! third fewer entries at p95 over a million rows, and a sixth fewer over a library of one source
//! alone; directions learnt from one source served a library of the other as well
//! (bench/results/index_tuning.md, "The order of principal components").

use super::keys::{leaf_trajectory, Header, Lanes, LeafBuffer, LEAF_BUFFER};
use super::order_basis::{COMPONENTS, MEAN, SPREAD};
use crate::method::value::format::TRAJECTORY_SAMPLES;
use crate::method::value::trajectory::SAMPLE_WIDTH;

/// Bits each of the eight numbers gives the code: eight times eight fill the 64-bit abbreviation
/// a sort compares in one instruction.
const BITS: u32 = 8;

/// The place of a leaf key in a sorted build's order; inner keys (never sorted), keys that do not
/// decode and leaves of another number of samples than a value's come first.
pub fn build_order(key: &[u8]) -> u64 {
    let mut buffer: LeafBuffer = [0; LEAF_BUFFER];
    let Some(t) = Header::read(key)
        .filter(|h| h.is_leaf() && h.samples == TRAJECTORY_SAMPLES)
        .and_then(|h| leaf_trajectory(key, &h, &mut buffer, Lanes::ALL))
    else {
        return 0;
    };
    morton(&projections(t))
}

/// Keys whose places an `OrderCache` keeps: a merge holds one key a run at once, and 64 runs of
/// 512 MB of sort memory are 32 GB of keys, some fifty million rows.
const CACHED_KEYS: usize = 64;
/// The longest key an `OrderCache` copies (a packed leaf takes about 560 bytes, a coded one 1 kB).
const CACHED_KEY_BYTES: usize = 2048;

/// The places of the keys a sort has compared last, each with a copy of its bytes. A sort that
/// spills to disk merges its runs by the full comparison alone (PostgreSQL drops the
/// abbreviations when it reads runs back), comparing the head of every run with the others at
/// every step: with each head's place kept here, a merge computes a key's place about once
/// instead of at every comparison. A key is found by its address and taken only where its bytes
/// are still the copy's (a sort reuses its memory), so a place is always the key's own.
pub struct OrderCache {
    entries: Vec<(usize, u64, Vec<u8>)>,
    next: usize,
}

impl OrderCache {
    pub const fn new() -> Self {
        OrderCache {
            entries: Vec::new(),
            next: 0,
        }
    }

    /// `build_order(key)`, from the cache where it holds the key.
    pub fn place(&mut self, key: &[u8]) -> u64 {
        let address = key.as_ptr() as usize;
        let found = self.entries.iter().position(|e| e.0 == address);
        if let Some(at) = found {
            if self.entries[at].2 == key {
                return self.entries[at].1;
            }
        }
        let place = build_order(key);
        if key.len() > CACHED_KEY_BYTES {
            return place;
        }
        let at = found.unwrap_or_else(|| {
            if self.entries.len() < CACHED_KEYS {
                self.entries.push((0, 0, Vec::new()));
                self.entries.len() - 1
            } else {
                self.next = (self.next + 1) % CACHED_KEYS;
                self.next
            }
        });
        let entry = &mut self.entries[at];
        (entry.0, entry.1) = (address, place);
        entry.2.clear();
        entry.2.extend_from_slice(key);
        place
    }
}

impl Default for OrderCache {
    fn default() -> Self {
        Self::new()
    }
}

/// A trajectory's eight numbers: each direction's projection of it less the mean, from its
/// spread below the mean (0) to its spread above (255), in 256 steps.
fn projections(t: &[i8]) -> [u32; 8] {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above (the check is cached after the first).
        return unsafe { projections_avx2(t) };
    }
    projections_portable(t)
}

/// The same code compiled for AVX2, whose 16-bit multiply-adds over 256 bits made a key's place
/// 2.8 times faster than baseline x86-64's (700 against 1,950 ns with the unpacking, over 64
/// walks' keys); a build computes it for every row, and again in a spilled sort's merges.
///
/// # Safety
/// The CPU must have AVX2 (`is_x86_feature_detected!("avx2")`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn projections_avx2(t: &[i8]) -> [u32; 8] {
    projections_portable(t)
}

/// `projections` for the build's target processor, inlined into each function above.
#[inline(always)]
fn projections_portable(t: &[i8]) -> [u32; 8] {
    debug_assert_eq!(t.len(), TRAJECTORY_SAMPLES * SAMPLE_WIDTH);
    // Each centred coordinate and direction byte fits an i16 (|x - m| <= 254), so the products
    // are the vector units' widening multiply-adds; their sum, at most 254 x 127 x 816 in
    // magnitude, fits an i32.
    let mut centred = [0i16; TRAJECTORY_SAMPLES * SAMPLE_WIDTH];
    for ((c, &x), &m) in centred.iter_mut().zip(t).zip(&MEAN) {
        *c = x as i16 - m as i16;
    }
    let (half, top) = (1i64 << (BITS - 1), (1i64 << BITS) - 1);
    let mut numbers = [0u32; 8];
    for ((n, direction), &spread) in numbers.iter_mut().zip(&COMPONENTS).zip(&SPREAD) {
        let p: i32 = centred
            .iter()
            .zip(direction)
            .map(|(&c, &d)| c as i32 * d as i32)
            .sum();
        *n = (half + p as i64 * half / spread.max(1) as i64).clamp(0, top) as u32;
    }
    numbers
}

/// The numbers' bits interleaved, the most significant bit of each first.
fn morton(numbers: &[u32; 8]) -> u64 {
    let mut code = 0u64;
    for bit in (0..BITS).rev() {
        for n in numbers {
            code = (code << 1) | ((n >> bit) & 1) as u64;
        }
    }
    code
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_code_interleaves_the_numbers_bits_most_significant_first() {
        assert_eq!(morton(&[0; 8]), 0);
        assert_eq!(morton(&[0x80, 0, 0, 0, 0, 0, 0, 0]), 1 << 63);
        assert_eq!(morton(&[0, 0, 0, 0, 0, 0, 0, 1]), 1);
        assert_eq!(morton(&[1, 0, 0, 0, 0, 0, 0, 0]), 1 << 7);
        assert_eq!(morton(&[0xff; 8]), u64::MAX);
    }

    /// A leaf key of a value's samples holding `trajectory`.
    fn leaf_of(trajectory: &[i8]) -> Vec<u8> {
        let mut key = super::super::keys::header(TRAJECTORY_SAMPLES, super::super::keys::LEAF);
        key.extend(trajectory.iter().map(|&x| x as u8));
        key
    }

    /// The mean trajectory moved along the first direction by `steps` times that direction.
    fn along_first(steps: i32) -> Vec<i8> {
        MEAN.iter()
            .zip(&COMPONENTS[0])
            .map(|(&m, &d)| (m as i32 + steps * d as i32 / 127).clamp(-127, 127) as i8)
            .collect()
    }

    #[test]
    fn the_mean_sits_mid_code_and_the_first_direction_leads_it() {
        assert_eq!(projections(&MEAN), [128; 8]);
        let steps = [-30, -10, -2, 2, 10, 30];
        let firsts: Vec<u32> = steps
            .iter()
            .map(|&s| projections(&along_first(s))[0])
            .collect();
        assert!(firsts.windows(2).all(|w| w[0] < w[1]), "{firsts:?}");
        assert!(firsts[..3].iter().all(|&n| n < 128) && firsts[3..].iter().all(|&n| n > 128));
        // The first direction's number leads the code: below the mean its top bit is clear.
        for &s in &steps {
            let code = build_order(&leaf_of(&along_first(s)));
            assert_eq!(code >= 1 << 63, s > 0, "{s}: {code:x}");
        }
    }

    #[test]
    fn a_value_sorts_by_its_trajectory_whichever_kind_of_leaf_keeps_it() {
        use crate::method::test_poses::walk_clip;
        use crate::method::value::features::MotionFeatures;
        use crate::method::value::view::FeaturesView;
        for seed in 0..4 {
            let clip = walk_clip(40 + 10 * seed as usize, 30.0, seed);
            let value = FeaturesView::owned(
                MotionFeatures::compute(&clip, 30.0, Default::default()).unwrap(),
            );
            let expected = morton(&projections(value.trajectory()));
            let packed = super::super::leaf_key(&value);
            assert_eq!(
                Header::read(&packed).map(|h| h.kind),
                Some(super::super::keys::PACKED_LEAF)
            );
            assert_eq!(build_order(&packed), expected);
            assert_eq!(build_order(&leaf_of(value.trajectory())), expected);
        }
    }

    #[test]
    fn the_cache_gives_each_key_its_own_place_even_where_its_memory_is_reused() {
        let (a, b) = (leaf_of(&along_first(-20)), leaf_of(&along_first(20)));
        let (place_a, place_b) = (build_order(&a), build_order(&b));
        assert_ne!(place_a, place_b);
        let mut cache = OrderCache::new();
        let mut slot = a.clone();
        assert_eq!(cache.place(&slot), place_a);
        assert_eq!(cache.place(&slot), place_a);
        // The same memory now holding another key, as a sort reuses a slot.
        slot.copy_from_slice(&b);
        assert_eq!(cache.place(&slot), place_b);
        // More keys than the cache holds, each still placed as build_order places it.
        let keys: Vec<Vec<u8>> = (0..3 * CACHED_KEYS as i32)
            .map(|s| leaf_of(&along_first(s - CACHED_KEYS as i32)))
            .collect();
        for _ in 0..2 {
            for k in &keys {
                assert_eq!(cache.place(k), build_order(k));
            }
        }
        assert!(cache.entries.len() <= CACHED_KEYS);
    }

    #[test]
    fn the_basis_is_what_the_code_expects() {
        for (direction, &spread) in COMPONENTS.iter().zip(&SPREAD) {
            assert_eq!(direction.iter().map(|d| d.unsigned_abs()).max(), Some(127));
            assert!(spread > 0);
        }
    }

    #[test]
    fn keys_that_are_not_leaves_come_first() {
        assert_eq!(build_order(&[]), 0);
        assert_eq!(build_order(&[3, 0, 16, 0]), 0);
    }
}

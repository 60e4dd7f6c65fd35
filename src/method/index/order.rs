//! The order a sorted build lays leaves out in (`CREATE INDEX` and `REINDEX` through the class's
//! sort support): rows next to each other in it share a page, and pages next to each other share
//! a parent, so the order should keep together what moves alike. Any order gives a valid index
//! (every key still bounds every row below it); a good one gives tight boxes.
//!
//! A row's place is a Morton code (bits interleaved, most significant first) of eight numbers
//! its trajectory gives: where the hands, elbows and toes are on average (their heights over
//! the clip, the posture: standing, crouching, arms raised), how far the root travels to the
//! front (walking, running or standing), and how far the wrists rise and fall (the arms' work).
//! Of the simple summaries tried on the development takes, these made the tightest boxes for
//! groups of consecutive rows; on the development library they come within a quarter of the
//! boxes a Morton code of the trajectories' eight principal components makes at a page's eight
//! rows, and match it at 512 (`bench/build_order.py`; bench/results/index_tuning.md, "The order
//! of a sorted build").

use super::keys::{leaf_trajectory, Header, Lanes, LeafBuffer, LEAF_BUFFER};
use crate::method::coding::skeleton::{coded_slot, LELBOW, LTOE, LWRIST, RELBOW, RTOE, RWRIST};
use crate::method::value::trajectory::{ROOT_ROW, SAMPLE_WIDTH};

/// The up and front coordinates within a joint's row of a sample (left, up, front).
const UP: usize = 1;
const FRONT: usize = 2;
/// The joints whose mean height places a row (the posture).
const POSTURE: [usize; 6] = [RWRIST, LWRIST, RELBOW, LELBOW, LTOE, RTOE];
/// Bits each of the eight numbers gives the code.
const BITS: u32 = 8;
/// A mean height's step in the code, as a shift of the sum over the samples: with 16 samples,
/// half a quantum of the mean (1/80 of a leg length), over +-64 quanta, which holds nearly every
/// joint's mean height; a quarter of a quantum made looser boxes at every group size, a whole
/// quantum looser ones at a page's eight rows (`bench/build_order.py`).
const MEAN_SHIFT: u32 = 3;

/// The place of a leaf key in a sorted build's order; inner keys (never sorted) and keys that do
/// not decode come first.
pub fn build_order(key: &[u8]) -> u64 {
    let mut buffer: LeafBuffer = [0; LEAF_BUFFER];
    let Some(t) = Header::read(key)
        .filter(Header::is_leaf)
        .and_then(|h| leaf_trajectory(key, &h, &mut buffer, Lanes::ALL))
    else {
        return 0;
    };
    let at = |s: &[i8], row: usize, axis: usize| s[row * 3 + axis] as i32;
    let mut sums = [0i32; POSTURE.len()];
    let (mut front_low, mut front_high) = (i32::MAX, i32::MIN);
    let (mut wrists_low, mut wrists_high) = (i32::MAX, i32::MIN);
    for s in t.chunks_exact(SAMPLE_WIDTH) {
        for (sum, &joint) in sums.iter_mut().zip(&POSTURE) {
            *sum += at(s, coded_slot(joint), UP);
        }
        let front = at(s, ROOT_ROW, FRONT);
        let wrists = at(s, coded_slot(LWRIST), UP) + at(s, coded_slot(RWRIST), UP);
        (front_low, front_high) = (front_low.min(front), front_high.max(front));
        (wrists_low, wrists_high) = (wrists_low.min(wrists), wrists_high.max(wrists));
    }
    let top = (1i32 << BITS) - 1;
    let mut numbers = [0u32; 8];
    for (n, sum) in numbers.iter_mut().zip(sums) {
        *n = ((sum >> MEAN_SHIFT) + (1 << (BITS - 1))).clamp(0, top) as u32;
    }
    numbers[6] = (front_high - front_low).clamp(0, top) as u32;
    numbers[7] = (wrists_high - wrists_low).clamp(0, top) as u32;
    morton(&numbers)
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

    /// A leaf key of 16 samples whose every coordinate is 0 but the right wrist's height.
    fn leaf_with_right_wrist_at(height: i8) -> Vec<u8> {
        let mut key = super::super::keys::header(16, super::super::keys::LEAF);
        let mut sample = [0u8; SAMPLE_WIDTH];
        sample[coded_slot(RWRIST) * 3 + UP] = height as u8;
        (0..16).for_each(|_| key.extend_from_slice(&sample));
        key
    }

    #[test]
    fn a_raised_hand_sorts_after_every_lowered_one_and_the_code_follows_its_height() {
        let codes: Vec<u64> = [-40i8, -10, -1, 0, 1, 10, 40]
            .iter()
            .map(|&h| build_order(&leaf_with_right_wrist_at(h)))
            .collect();
        assert!(codes.windows(2).all(|w| w[0] < w[1]), "{codes:x?}");
        // The right wrist's mean height leads the code: raised (from 0) sets its top bit.
        assert!(codes[..3].iter().all(|&c| c < 1 << 63));
        assert!(codes[3..].iter().all(|&c| c >= 1 << 63));
    }

    #[test]
    fn keys_that_are_not_leaves_come_first() {
        assert_eq!(build_order(&[]), 0);
        assert_eq!(build_order(&[3, 0, 16, 0]), 0);
    }
}

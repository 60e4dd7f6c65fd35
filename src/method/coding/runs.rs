//! Time properties (docs/method.md, "Time properties"): runs of a joint's code sequence, noise spaces, and the
//! space transformation speed.

/// One run of a code sequence: the joint stays in `space` for `frames` frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Run {
    pub space: u8,
    pub frames: u32,
    pub is_noise: bool,
}

/// Shortest run, in frames, that is not noise: `epsilon * frames`, clamped to 0.1 s .. 0.5 s of
/// frames (a bound relative to the clip's length alone would erase whole gait phases of a long
/// take). `epsilon = 0` turns noise removal off (every run is kept).
pub fn noise_min_frames(frames: usize, fps: f64, epsilon: f64) -> u32 {
    if epsilon <= 0.0 {
        return 0;
    }
    let relative = epsilon * frames as f64;
    let bounded = relative.clamp(0.1 * fps, 0.5 * fps);
    // A run is noise when its length is below the real-valued bound; for whole frames that is
    // "below its ceiling".
    bounded.ceil() as u32
}

/// The runs of a sequence, each flagged as noise when shorter than `min_frames`.
pub fn runs(codes: &[u8], min_frames: u32) -> Vec<Run> {
    let mut out: Vec<Run> = Vec::new();
    for &code in codes {
        match out.last_mut() {
            Some(run) if run.space == code => run.frames += 1,
            _ => out.push(Run {
                space: code,
                frames: 1,
                is_noise: false,
            }),
        }
    }
    for run in &mut out {
        run.is_noise = run.frames < min_frames;
    }
    out
}

/// The runs of one joint over a whole recording with where each starts, so that the runs of any
/// span of it cost as many steps as the span has runs, not frames.
pub struct RunIndex {
    runs: Vec<Run>,
    starts: Vec<u32>,
}

impl RunIndex {
    pub fn new(codes: &[u8]) -> Self {
        let runs = runs(codes, 0);
        let mut starts = Vec::with_capacity(runs.len());
        let mut at = 0u32;
        for r in &runs {
            starts.push(at);
            at += r.frames;
        }
        RunIndex { runs, starts }
    }

    /// The same as `runs(&codes[start..end], min_frames)`.
    pub fn span(&self, start: usize, end: usize, min_frames: u32) -> Vec<Run> {
        let (start, end) = (start as u32, end as u32);
        let first = self
            .starts
            .partition_point(|&s| s <= start)
            .saturating_sub(1);
        let mut out = Vec::new();
        for (r, &s) in self.runs[first..].iter().zip(&self.starts[first..]) {
            if s >= end {
                break;
            }
            let frames = (s + r.frames).min(end) - s.max(start);
            out.push(Run {
                space: r.space,
                frames,
                is_noise: frames < min_frames,
            });
        }
        out
    }
}

/// The runs with noise merged into their neighbours: a noise run takes the space of the kept run
/// before it (the one after it at the start). Where every run is noise, the longest run's space
/// (the first of equals) fills the clip. Run lengths stay; no run is noise any more.
pub fn cleaned_runs(all: &[Run]) -> Vec<Run> {
    let fill_all = if all.iter().all(|r| r.is_noise) {
        let mut best: Option<Run> = None;
        for r in all {
            if best.is_none_or(|b| r.frames > b.frames) {
                best = Some(*r);
            }
        }
        best.map(|r| r.space)
    } else {
        None
    };
    let first_kept = all.iter().find(|r| !r.is_noise).map(|r| r.space);
    let mut current = fill_all.or(first_kept).unwrap_or(0);
    all.iter()
        .map(|r| {
            if fill_all.is_none() && !r.is_noise {
                current = r.space;
            }
            Run {
                space: current,
                frames: r.frames,
                is_noise: false,
            }
        })
        .collect()
}

/// The code sequence with noise runs merged into their neighbours (`cleaned_runs`, frame by
/// frame).
pub fn cleaned_codes(codes: &[u8], min_frames: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity(codes.len());
    for r in cleaned_runs(&runs(codes, min_frames)) {
        out.extend(std::iter::repeat_n(r.space, r.frames as usize));
    }
    out
}

/// The space transformation speed (the paper's V_space): transitions between spaces per second of
/// the cleaned sequence (`cleaned_runs`, `frames` frames in all).
pub fn transformation_speed(cleaned: &[Run], frames: usize, fps: f64) -> f64 {
    if frames < 2 {
        return 0.0;
    }
    let transitions = cleaned
        .windows(2)
        .filter(|w| w[0].space != w[1].space)
        .count();
    transitions as f64 / (frames as f64 / fps)
}

/// Share of the frames that fell in noise runs (the paper's N_space, kept as a feature).
pub fn noise_fraction(codes: &[u8], min_frames: u32) -> f64 {
    noise_fraction_of_runs(&runs(codes, min_frames), codes.len())
}

/// `noise_fraction` of the sequence whose runs are `all` (`frames` frames in all).
pub fn noise_fraction_of_runs(all: &[Run], frames: usize) -> f64 {
    if frames == 0 {
        return 0.0;
    }
    let noisy: u32 = all.iter().filter(|r| r.is_noise).map(|r| r.frames).sum();
    noisy as f64 / frames as f64
}

/// The frames `samples` samples pick over normalised time from `frames` frames (the nearest
/// frame: codes are categories, not numbers to interpolate).
pub fn sample_frames(frames: usize, samples: usize) -> Vec<usize> {
    (0..samples)
        .map(|k| {
            let t = if samples > 1 {
                (k as f64 * (frames - 1) as f64 / (samples - 1) as f64).round() as usize
            } else {
                0
            };
            t.min(frames - 1)
        })
        .collect()
}

/// The codes at frames `picks` (ascending, `sample_frames`) of the sequence whose runs are `all`.
pub fn sample_runs<'a>(all: &'a [Run], picks: &'a [usize]) -> impl Iterator<Item = u8> + 'a {
    let (mut run, mut run_end) = (0usize, all.first().map_or(0, |r| r.frames as usize));
    picks.iter().map(move |&t| {
        while t >= run_end && run + 1 < all.len() {
            run += 1;
            run_end += all[run].frames as usize;
        }
        all[run].space
    })
}

/// Speed and noise fraction of one joint from its runs (noise flagged) over `frames` frames; its
/// codes at frames `picks` (`sample_frames`) go to `samples`.
pub fn joint_properties(
    all: &[Run],
    frames: usize,
    fps: f32,
    picks: &[usize],
    samples: &mut Vec<u8>,
) -> (f32, f32) {
    let cleaned = cleaned_runs(all);
    samples.extend(sample_runs(&cleaned, picks));
    (
        transformation_speed(&cleaned, frames, fps as f64) as f32,
        noise_fraction_of_runs(all, frames) as f32,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_collapse_equal_neighbours() {
        let r = runs(&[1, 1, 2, 2, 2, 1], 0);
        let spaces: Vec<(u8, u32)> = r.iter().map(|r| (r.space, r.frames)).collect();
        assert_eq!(spaces, vec![(1, 2), (2, 3), (1, 1)]);
        assert!(r.iter().all(|r| !r.is_noise));
    }

    #[test]
    fn short_runs_are_noise_and_merge_into_the_previous_space() {
        let codes = [5, 5, 5, 5, 9, 5, 5, 5, 5, 7, 7, 7, 7];
        let r = runs(&codes, 2);
        assert_eq!(r.iter().filter(|r| r.is_noise).count(), 1);
        assert_eq!(
            cleaned_codes(&codes, 2),
            vec![5, 5, 5, 5, 5, 5, 5, 5, 5, 7, 7, 7, 7]
        );
        assert!((noise_fraction(&codes, 2) - 1.0 / 13.0).abs() < 1e-12);
    }

    #[test]
    fn leading_noise_takes_the_next_kept_space() {
        assert_eq!(cleaned_codes(&[3, 8, 8, 8], 2), vec![8, 8, 8, 8]);
    }

    #[test]
    fn all_noise_is_filled_with_the_longest_run() {
        assert_eq!(cleaned_codes(&[1, 2, 2, 3], 5), vec![2, 2, 2, 2]);
    }

    #[test]
    fn noise_bound_is_clamped_to_a_tenth_and_half_a_second() {
        // 100 frames at 30 fps: 3% is 3 frames, the floor of 0.1 s is 3 frames.
        assert_eq!(noise_min_frames(100, 30.0, 0.03), 3);
        // A long take: 3% of 3000 frames would be 90; capped at 0.5 s = 15 frames.
        assert_eq!(noise_min_frames(3000, 30.0, 0.03), 15);
        // A short clip at 120 fps: at least 0.1 s = 12 frames.
        assert_eq!(noise_min_frames(60, 120.0, 0.03), 12);
        assert_eq!(noise_min_frames(60, 120.0, 0.0), 0);
    }

    #[test]
    fn speed_counts_transitions_per_second() {
        // 30 frames at 30 fps with two transitions: 2 per second.
        let mut codes = vec![1u8; 10];
        codes.extend([2u8; 10]);
        codes.extend([3u8; 10]);
        let cleaned = cleaned_runs(&runs(&codes, 0));
        assert!((transformation_speed(&cleaned, 30, 30.0) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn the_runs_of_a_span_are_those_of_its_codes() {
        let mut state = 7u64;
        let codes: Vec<u8> = (0..2000)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 60) % 3) as u8 + if (state >> 40) % 5 == 0 { 4 } else { 0 }
            })
            .collect();
        let index = RunIndex::new(&codes);
        for (start, end) in [
            (0, 2000),
            (0, 1),
            (5, 6),
            (13, 400),
            (1999, 2000),
            (700, 1650),
        ] {
            for min in [0, 2, 5] {
                assert_eq!(
                    index.span(start, end, min),
                    runs(&codes[start..end], min),
                    "{start}..{end}"
                );
            }
        }
    }

    #[test]
    fn samples_pick_the_nearest_frame_of_the_runs() {
        let codes = [1u8, 1, 2, 2, 2, 3, 4, 4, 4, 4];
        assert_eq!(sample_frames(10, 4), vec![0, 3, 6, 9]);
        let picked: Vec<u8> = sample_runs(&runs(&codes, 0), &sample_frames(10, 4)).collect();
        assert_eq!(picked, vec![1, 2, 4, 4]);
        let picked: Vec<u8> = sample_runs(&runs(&codes, 0), &sample_frames(10, 10)).collect();
        assert_eq!(picked, codes.to_vec());
    }
}

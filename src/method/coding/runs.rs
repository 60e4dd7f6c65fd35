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
        let mut out = Vec::new();
        let mut first = usize::MAX;
        self.span_into(start, end, min_frames, &mut first, &mut out);
        out
    }

    /// `span(start, end, min_frames)` appended to `out`. `first` is where the last span's first
    /// run was (`usize::MAX` for none), and becomes this span's: a take's windows of one length
    /// come in order of their start, a few runs apart, so the run is found by a few steps from
    /// there rather than by a search over the whole take.
    pub fn span_into(
        &self,
        start: usize,
        end: usize,
        min_frames: u32,
        first: &mut usize,
        out: &mut Vec<Run>,
    ) {
        let (start, end) = (start as u32, end as u32);
        if *first >= self.starts.len() || self.starts[*first] > start {
            *first = self
                .starts
                .partition_point(|&s| s <= start)
                .saturating_sub(1);
        }
        while *first + 1 < self.starts.len() && self.starts[*first + 1] <= start {
            *first += 1;
        }
        let first = *first;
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
    }
}

/// Where cleaning runs starts: the space that fills them all when every run is noise (the longest
/// run's, the first of equals), and the space the runs before the first kept one take (that
/// run's, or the fill).
fn cleaning_start(all: &[Run]) -> (Option<u8>, u8) {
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
    (fill_all, fill_all.or(first_kept).unwrap_or(0))
}

/// The runs with noise merged into their neighbours: a noise run takes the space of the kept run
/// before it (the one after it at the start). Where every run is noise, the longest run's space
/// (the first of equals) fills the clip. Run lengths stay; no run is noise any more.
pub fn cleaned_runs(all: &[Run]) -> Vec<Run> {
    let (fill_all, mut current) = cleaning_start(all);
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
    let transitions = cleaned
        .windows(2)
        .filter(|w| w[0].space != w[1].space)
        .count();
    per_second(transitions as u32, frames, fps)
}

/// Transitions per second over `frames` frames at `fps` (none for fewer than two frames).
fn per_second(transitions: u32, frames: usize, fps: f64) -> f64 {
    if frames < 2 {
        return 0.0;
    }
    transitions as f64 / (frames as f64 / fps)
}

/// Share of the frames that fell in noise runs (the paper's N_space, kept as a feature).
pub fn noise_fraction(codes: &[u8], min_frames: u32) -> f64 {
    noise_fraction_of_runs(&runs(codes, min_frames), codes.len())
}

/// `noise_fraction` of the sequence whose runs are `all` (`frames` frames in all).
pub fn noise_fraction_of_runs(all: &[Run], frames: usize) -> f64 {
    share(
        all.iter().filter(|r| r.is_noise).map(|r| r.frames).sum(),
        frames,
    )
}

/// `noisy` frames as a share of `frames` (none of none).
fn share(noisy: u32, frames: usize) -> f64 {
    if frames == 0 {
        return 0.0;
    }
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
/// codes at frames `picks` (`sample_frames`) go to `samples`. The same as `transformation_speed`
/// and `sample_runs` of `cleaned_runs(all)` with `noise_fraction_of_runs(all)`, in one pass that
/// allocates nothing: a long take's every window asks it of every joint.
pub fn joint_properties(
    all: &[Run],
    frames: usize,
    fps: f32,
    picks: &[usize],
    samples: &mut Vec<u8>,
) -> (f32, f32) {
    // The cleaned space of each run, as `cleaned_runs` gives it.
    let (fill_all, mut current) = cleaning_start(all);
    let (mut transitions, mut noisy) = (0u32, 0u32);
    let mut pick = 0;
    let mut run_end = 0usize;
    for (k, r) in all.iter().enumerate() {
        let previous = current;
        if fill_all.is_none() && !r.is_noise {
            current = r.space;
        }
        if k > 0 && current != previous {
            transitions += 1;
        }
        if r.is_noise {
            noisy += r.frames;
        }
        run_end += r.frames as usize;
        // A pick falls in the run that holds its frame (past the last run: the last run).
        let last = k + 1 == all.len();
        while pick < picks.len() && (picks[pick] < run_end || last) {
            samples.push(current);
            pick += 1;
        }
    }
    (
        per_second(transitions, frames, fps as f64) as f32,
        share(noisy, frames) as f32,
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
                ((state >> 60) % 3) as u8
                    + if (state >> 40).is_multiple_of(5) {
                        4
                    } else {
                        0
                    }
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
        // Spans in the order a take's windows come, length by length, each from where the last
        // one's first run was.
        let mut first = usize::MAX;
        for length in [7, 300, 40] {
            for start in (0..2000 - length).step_by(length / 3 + 1) {
                let mut out = Vec::new();
                index.span_into(start, start + length, 3, &mut first, &mut out);
                assert_eq!(out, runs(&codes[start..start + length], 3), "{start}");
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

    #[test]
    fn joint_properties_are_those_of_the_cleaned_runs() {
        let mut rng = crate::rng::Rng::new(11);
        for case in 0..400 {
            let frames = 2 + rng.below(300);
            // Long runs of a few spaces with short ones between, as real codes go; every tenth
            // case all noise.
            let codes: Vec<u8> = (0..frames)
                .scan(0u8, |space, _| {
                    if rng.below(if case % 10 == 0 { 2 } else { 12 }) == 0 {
                        *space = rng.below(6) as u8;
                    }
                    Some(*space)
                })
                .collect();
            let min = if case % 10 == 0 {
                frames as u32
            } else {
                rng.below(6) as u32
            };
            let all = runs(&codes, min);
            let picks = sample_frames(frames, 1 + rng.below(20));
            let mut samples = Vec::new();
            let (speed, noise) = joint_properties(&all, frames, 30.0, &picks, &mut samples);
            let cleaned = cleaned_runs(&all);
            let expected: Vec<u8> = sample_runs(&cleaned, &picks).collect();
            assert_eq!(samples, expected, "case {case}");
            assert_eq!(speed, transformation_speed(&cleaned, frames, 30.0) as f32);
            assert_eq!(noise, noise_fraction_of_runs(&all, frames) as f32);
        }
    }
}

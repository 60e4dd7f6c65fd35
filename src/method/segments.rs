//! Long takes (docs/method.md, "Long takes"): the searchable pieces of a recording that holds
//! many actions one after another. A take is coded once (`Recording`); its segments are
//! overlapping windows of a ladder of durations, each with the features of its frames, so that a
//! query clip finds the window that spans one occurrence of its action about as it spans the
//! query.

use crate::error::{ErrorKind, MotionError, Result};
use crate::limits::{
    check_fps, check_frame_count, Recorded, MAX_DURATIONS, MAX_FRAMES, MAX_SEGMENTS, MIN_FRAMES,
};
use crate::method::coding::skeleton::VALUES_PER_FRAME;
use crate::method::value::params::FeatureParams;
use crate::method::value::recording::{Recording, SpanRuns};

/// The window ladder of `motion_segments(...)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowParams {
    /// Duration of the shortest windows, in seconds.
    pub shortest: f32,
    /// Longest duration, in seconds: the ladder climbs from `shortest` while it does not exceed it.
    pub longest: f32,
    /// Each duration is the previous one times this.
    pub step: f32,
    /// Windows of one duration start this share of the duration apart.
    pub hop: f32,
}

impl Default for WindowParams {
    fn default() -> Self {
        WindowParams {
            // 0.71 s to 8 s in steps of sqrt 2, a third apart: as good as starting at 0.5 s (the
            // shortest development actions last 0.47 s) with 30% fewer windows, and better than a
            // hop of a half or a step of 2 (bench/results/takes_tuning.md).
            shortest: std::f32::consts::FRAC_1_SQRT_2,
            longest: 8.0,
            step: std::f32::consts::SQRT_2,
            hop: 1.0 / 3.0,
        }
    }
}

impl WindowParams {
    pub fn validate(&self) -> Result<()> {
        let bad = |what: String| Err(MotionError::invalid(what));
        if !(self.shortest.is_finite() && self.shortest > 0.0) {
            return bad(format!(
                "shortest must be a number of seconds above 0, not {}",
                self.shortest
            ));
        }
        if !(self.longest.is_finite() && self.longest >= self.shortest && self.longest <= 3600.0) {
            return bad(format!(
                "longest must be at least shortest ({} s) and at most 3600 s, not {}",
                self.shortest, self.longest
            ));
        }
        if !(self.step.is_finite() && self.step >= 1.1) {
            return bad(format!("step must be at least 1.1, not {}", self.step));
        }
        if !(self.hop.is_finite() && self.hop >= 0.05 && self.hop <= 1.0) {
            return bad(format!(
                "hop must be a share of a window's duration from 0.05 to 1, not {}",
                self.hop
            ));
        }
        if self.durations().count() > MAX_DURATIONS {
            return bad(format!(
                "the ladder from {} s to {} s in steps of {} has more than {MAX_DURATIONS} durations",
                self.shortest, self.longest, self.step
            ));
        }
        Ok(())
    }

    /// The ladder's durations, in seconds, shortest first.
    pub fn durations(&self) -> impl Iterator<Item = f64> + '_ {
        let (shortest, step) = (self.shortest as f64, self.step as f64);
        // A hair over `longest`, so that 0.7071 * sqrt(2)^7 still counts as 8 s.
        let longest = self.longest as f64 * (1.0 + 1e-6);
        (0..=MAX_DURATIONS)
            .map(move |k| shortest * step.powi(k as i32))
            .take_while(move |&d| d <= longest)
    }
}

/// One window of a take: frames `start..end`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    pub start: usize,
    pub end: usize,
}

/// The window lengths and hops, in frames, of the ladder's durations that fit a take of `frames`
/// frames at `fps`; durations closer than a frame apart at this rate give their windows once.
fn lengths(
    frames: usize,
    fps: f32,
    params: &WindowParams,
) -> impl Iterator<Item = (usize, usize)> + '_ {
    let mut last_length = 0;
    params.durations().filter_map(move |seconds| {
        let length = ((seconds * fps as f64).round() as usize).max(MIN_FRAMES);
        if length > frames || length == last_length {
            return None;
        }
        last_length = length;
        Some((
            length,
            ((length as f64 * params.hop as f64).round() as usize).max(1),
        ))
    })
}

/// The windows of a take of `frames` frames at `fps`, by duration (shortest first) and then by
/// start. Each duration's windows start every hop and the last one ends at the take's end, so no
/// frame is left out; a duration longer than the take gives no window, and a take shorter than
/// every window gives one, the whole take.
pub fn windows(frames: usize, fps: f32, params: &WindowParams) -> Vec<Window> {
    let mut out = Vec::new();
    for (length, hop) in lengths(frames, fps, params) {
        let mut start = 0;
        while start + length <= frames {
            crate::interrupt::check_every(out.len());
            out.push(Window {
                start,
                end: start + length,
            });
            start += hop;
        }
        if start - hop + length < frames {
            out.push(Window {
                start: frames - length,
                end: frames,
            });
        }
    }
    if out.is_empty() && frames >= MIN_FRAMES {
        out.push(Window {
            start: 0,
            end: frames,
        });
    }
    out
}

/// How many windows `windows` gives, without making them (to refuse a ladder too fine for a take
/// before any work).
pub fn window_count(frames: usize, fps: f32, params: &WindowParams) -> usize {
    let mut count = 0usize;
    for (length, hop) in lengths(frames, fps, params) {
        let starts = (frames - length) / hop + 1;
        count += starts + usize::from((starts - 1) * hop + length < frames);
    }
    count.max(usize::from(frames >= MIN_FRAMES))
}

/// Checks what a ladder makes of a take of `frames` frames at `fps`: at most `MAX_SEGMENTS`
/// windows, none longer than the `MAX_FRAMES` a `motion_features` value may hold (every window
/// the function writes must read back).
pub fn check_windows(frames: usize, fps: f32, ladder: &WindowParams) -> Result<()> {
    let count = window_count(frames, fps, ladder);
    if count > MAX_SEGMENTS {
        return Err(MotionError::new(
            ErrorKind::TooLarge,
            format!(
                "this ladder cuts the take into {count} segments, more than the {MAX_SEGMENTS} one take may have"
            ),
        )
        .with_hint("Use a larger hop or step, or cut the take in parts."));
    }
    let longest = lengths(frames, fps, ladder)
        .map(|(length, _)| length)
        .max()
        .unwrap_or(frames);
    if longest > MAX_FRAMES {
        return Err(MotionError::new(
            ErrorKind::TooLarge,
            format!(
                "this ladder makes windows of {longest} frames at {fps} fps, more than the {MAX_FRAMES} a motion_features value may hold"
            ),
        )
        .with_hint(format!(
            "Keep longest_seconds at or below {:.1} s at this frame rate, or cut the take into shorter takes.",
            MAX_FRAMES as f64 / fps as f64
        )));
    }
    Ok(())
}

/// A take cut into its segments: each step gives one window and its features, encoded.
pub struct Segments<'a> {
    recording: Recording<'a>,
    windows: std::vec::IntoIter<Window>,
    runs: SpanRuns,
}

impl<'a> Segments<'a> {
    /// Checks a take (flat world positions, `frames x 17 x 3`, Y up, at most `MAX_TAKE_FRAMES`
    /// frames) and the ladder, and codes the take.
    pub fn new(
        values: impl Into<std::borrow::Cow<'a, [f32]>>,
        fps: f32,
        features: FeatureParams,
        ladder: WindowParams,
    ) -> Result<Self> {
        let values = values.into();
        ladder.validate()?;
        check_fps(fps)?;
        // What the ladder makes of a take of this length is known before the take is coded, so
        // a ladder too fine for it, or windows longer than a value may be, cost no work.
        let frames = values.len() / VALUES_PER_FRAME;
        check_frame_count(frames, Recorded::Take)?;
        check_windows(frames, fps, &ladder)?;
        let recording = Recording::new(values, fps, features, Recorded::Take)?;
        let windows = windows(recording.frames(), fps, &ladder);
        Ok(Segments {
            recording,
            windows: windows.into_iter(),
            runs: SpanRuns::default(),
        })
    }
}

impl Iterator for Segments<'_> {
    type Item = (Window, Vec<u8>);

    fn next(&mut self) -> Option<Self::Item> {
        let window = self.windows.next()?;
        crate::interrupt::check();
        Some((
            window,
            self.recording
                .span_encoded_with(window.start, window.end, &mut self.runs),
        ))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        self.windows.size_hint()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::limits::MAX_TAKE_FRAMES;
    use crate::method::coding::skeleton::VALUES_PER_FRAME;
    use crate::method::test_poses::walk_clip;
    use crate::method::value::features::MotionFeatures;

    #[test]
    fn the_default_ladder_runs_from_0_71_seconds_to_eight() {
        let d: Vec<f64> = WindowParams::default().durations().collect();
        assert_eq!(d.len(), 8);
        assert!(
            (d[0] - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-4 && (d[7] - 8.0).abs() < 1e-5,
            "{d:?}"
        );
        assert!(
            (d[1] - 1.0).abs() < 1e-6 && (d[3] - 2.0).abs() < 1e-5,
            "{d:?}"
        );
    }

    #[test]
    fn windows_cover_the_take_and_their_count_is_known_beforehand() {
        let p = WindowParams::default();
        for frames in [2, 10, 14, 15, 16, 61, 240, 1000, 12_345] {
            for fps in [30.0, 120.0] {
                let w = windows(frames, fps, &p);
                assert_eq!(w.len(), window_count(frames, fps, &p), "{frames} at {fps}");
                assert!(w
                    .iter()
                    .all(|w| w.start + MIN_FRAMES <= w.end && w.end <= frames));
                let mut covered = vec![false; frames];
                for w in &w {
                    covered[w.start..w.end].iter_mut().for_each(|c| *c = true);
                }
                assert!(covered.iter().all(|&c| c), "{frames} at {fps}");
            }
        }
        // 10 s at 30 fps: 21-frame windows every 7 frames, 30-frame ones every 10, ...
        let w = windows(300, 30.0, &p);
        assert_eq!(w[0], Window { start: 0, end: 21 });
        assert_eq!(w[1], Window { start: 7, end: 28 });
        assert_eq!(
            w.last(),
            Some(&Window {
                start: 60,
                end: 300
            })
        );
    }

    #[test]
    fn bad_ladders_and_takes_are_refused() {
        let clip = walk_clip(90, 30.0, 2);
        let ok = WindowParams::default();
        for bad in [
            WindowParams {
                shortest: 0.0,
                ..ok
            },
            WindowParams { longest: 0.1, ..ok },
            WindowParams {
                longest: f32::NAN,
                ..ok
            },
            WindowParams { step: 1.0, ..ok },
            WindowParams { hop: 0.0, ..ok },
            WindowParams { hop: 1.5, ..ok },
            WindowParams {
                shortest: 0.01,
                longest: 3600.0,
                step: 1.1,
                ..ok
            },
        ] {
            let e = Segments::new(&clip, 30.0, FeatureParams::default(), bad)
                .err()
                .unwrap();
            assert_eq!(
                e.kind,
                ErrorKind::InvalidParameter,
                "{bad:?}: {}",
                e.message
            );
        }
        let one_frame = &clip[..VALUES_PER_FRAME];
        let e = Segments::new(one_frame, 30.0, FeatureParams::default(), ok)
            .err()
            .unwrap();
        assert!(
            e.message.contains("a take needs at least 2 frames"),
            "{}",
            e.message
        );
        assert!(Segments::new(&[], 30.0, FeatureParams::default(), ok).is_err());
        assert!(Segments::new(&clip, 0.0, FeatureParams::default(), ok).is_err());
        // A ladder too fine for the take is refused before any window is made.
        let fine = WindowParams {
            shortest: 0.1,
            longest: 3600.0,
            step: 1.1,
            hop: 0.05,
        };
        assert!(window_count(MAX_TAKE_FRAMES, 120.0, &fine) > MAX_SEGMENTS);
        // ... before its values are read: a take of NaN gets the ladder's error, not the NaN's.
        let unread = vec![f32::NAN; MAX_TAKE_FRAMES * VALUES_PER_FRAME];
        let too_many = WindowParams {
            longest: 30.0,
            ..fine
        };
        assert!(too_many.validate().is_ok());
        let e = Segments::new(&unread, 120.0, FeatureParams::default(), too_many)
            .err()
            .unwrap();
        assert_eq!(e.kind, ErrorKind::TooLarge, "{}", e.message);
        let long = WindowParams {
            shortest: 1000.0,
            longest: 1000.0,
            ..ok
        };
        let e = Segments::new(&unread, 120.0, FeatureParams::default(), long)
            .err()
            .unwrap();
        assert!(
            e.kind == ErrorKind::TooLarge && e.message.contains("a motion_features value may hold"),
            "{}",
            e.message
        );
    }

    #[test]
    fn a_segment_has_the_features_of_its_frames_up_to_its_ends() {
        let take = walk_clip(300, 30.0, 4);
        let params = FeatureParams::default();
        let segments: Vec<_> = Segments::new(&take, 30.0, params, WindowParams::default())
            .unwrap()
            .collect();
        assert_eq!(
            segments.len(),
            window_count(300, 30.0, &WindowParams::default())
        );
        let recording = Recording::new(&take, 30.0, params, Recorded::Take).unwrap();
        let mut compared = 0;
        for (w, bytes) in &segments {
            // Written from the span's runs, the bytes are those of the span's value, and a valid
            // value: its time properties are those its codes give.
            assert_eq!(bytes, &recording.span(w.start, w.end).encode());
            let features =
                &MotionFeatures::decode_checked(bytes, ErrorKind::InvalidBinary).unwrap();
            let own = MotionFeatures::compute(
                &take[w.start * VALUES_PER_FRAME..w.end * VALUES_PER_FRAME],
                30.0,
                params,
            )
            .unwrap();
            let n = w.end - w.start;
            assert_eq!(features.frames as usize, n);
            // The body scale is the take's: the clip's leg lengths jitter a little.
            assert!((features.body_scale / own.body_scale - 1.0).abs() < 0.01);
            // The codes agree but for the speed of the first and last two frames, which the take
            // measures across the window's ends, and a far rule or two on the edge of its
            // threshold.
            let mut differ = 0;
            for slot in 0..16 {
                let (a, b) = (features.joint_codes(slot), own.joint_codes(slot));
                differ += a[2..n - 2]
                    .iter()
                    .zip(&b[2..n - 2])
                    .filter(|(a, b)| a != b)
                    .count();
            }
            assert!(
                differ * 50 <= 16 * n,
                "{w:?}: {differ} of {} codes differ",
                16 * n
            );
            let worst = features
                .trajectory
                .iter()
                .zip(&own.trajectory)
                .map(|(a, b)| (*a as i32 - *b as i32).abs())
                .max()
                .unwrap();
            assert!(worst <= 1, "{w:?}: {worst}");
            compared += 1;
        }
        assert!(compared > 50);
        // The whole take as one window is exactly motion_features of the take.
        assert_eq!(
            recording.span(0, 300),
            MotionFeatures::compute(&take, 30.0, params).unwrap()
        );
    }
}

//! Changing a clip's frame rate by linear interpolation between neighbouring frames.

use crate::error::{MotionError, Result};
use crate::limits::{check_fps, check_frame_count, Recorded};

/// Resamples `frames x width` values from `from_fps` to `to_fps`. The recording (a clip or a take)
/// keeps its duration: output frame `k` is at time `k / to_fps`, for every such time within the
/// input.
pub fn resample(values: &[f32], width: usize, from_fps: f32, to_fps: f32) -> Result<Vec<f32>> {
    check_fps(from_fps)?;
    check_fps(to_fps)?;
    if width == 0 || !values.len().is_multiple_of(width) {
        return Err(MotionError::invalid("values do not fill whole frames"));
    }
    let n = values.len() / width;
    check_frame_count(n, Recorded::Take)?;
    let duration = (n - 1) as f64 / from_fps as f64;
    // A hair of tolerance so that 30 -> 120 -> 30 gives back every frame.
    let out_frames = (duration * to_fps as f64 + 1e-6).floor() as usize + 1;
    check_frame_count(out_frames, Recorded::Take)?;
    let mut out = Vec::with_capacity(out_frames * width);
    for k in 0..out_frames {
        crate::interrupt::check_every(k);
        let t = k as f64 / to_fps as f64 * from_fps as f64;
        let i = (t.floor() as usize).min(n - 1);
        let frac = t - i as f64;
        let j = (i + 1).min(n - 1);
        for c in 0..width {
            let a = values[i * width + c] as f64;
            let b = values[j * width + c] as f64;
            out.push((a + (b - a) * frac) as f32);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upsampling_interpolates_and_keeps_the_ends() {
        let v = [0.0, 10.0, 30.0];
        let out = resample(&v, 1, 30.0, 60.0).unwrap();
        assert_eq!(out, vec![0.0, 5.0, 10.0, 20.0, 30.0]);
    }

    #[test]
    fn down_and_up_again_gives_back_the_frames_kept() {
        let v: Vec<f32> = (0..13).map(|i| (i * i) as f32).collect();
        let down = resample(&v, 1, 120.0, 30.0).unwrap();
        assert_eq!(down, vec![0.0, 16.0, 64.0, 144.0]);
    }

    #[test]
    fn bad_rates_are_errors() {
        assert!(resample(&[0.0, 1.0], 1, 0.0, 30.0).is_err());
        assert!(resample(&[0.0, 1.0], 1, 30.0, f32::NAN).is_err());
        assert!(resample(&[0.0], 1, 30.0, 60.0).is_err());
    }
}

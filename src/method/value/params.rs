//! The optional parameters of `motion_features(...)`, their defaults and ranges: one home, which
//! the SQL functions, the ingest trigger and the stored values' header all read.

use crate::error::{MotionError, Result};

/// The optional parameters of `motion_features(...)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeatureParams {
    pub lambda_scale: f32,
    pub speed_threshold_scale: f32,
    pub noise_epsilon: f32,
}

impl Default for FeatureParams {
    fn default() -> Self {
        FeatureParams {
            lambda_scale: 1.0,
            speed_threshold_scale: 1.0,
            // The method's default share; noise removal measured about neutral (bench/results/tuning.md).
            noise_epsilon: 0.03,
        }
    }
}

impl FeatureParams {
    pub fn validate(&self) -> Result<()> {
        if !(self.lambda_scale.is_finite() && self.lambda_scale > 0.0) {
            return Err(MotionError::invalid(format!(
                "lambda_scale must be a finite number above 0, not {}",
                self.lambda_scale
            )));
        }
        if !(self.speed_threshold_scale.is_finite() && self.speed_threshold_scale > 0.0) {
            return Err(MotionError::invalid(format!(
                "speed_threshold_scale must be a finite number above 0, not {}",
                self.speed_threshold_scale
            )));
        }
        if !(self.noise_epsilon.is_finite() && (0.0..1.0).contains(&self.noise_epsilon)) {
            return Err(MotionError::invalid(format!(
                "noise_epsilon must be at least 0 and below 1, not {}",
                self.noise_epsilon
            )));
        }
        Ok(())
    }
}

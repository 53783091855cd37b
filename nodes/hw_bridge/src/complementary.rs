//! Complementary filter for tilt: gyro integration high-passed, accelerometer tilt low-passed.
//!
//! `θ ← α·(θ + (ω − b)·dt) + (1 − α)·θ_accel` with `α = τ/(τ + dt)`: the crossover time constant
//! `τ` is the parameter, so the filter behaves the same at any sample rate. The gyro bias `b`
//! is the calibrated one and stays fixed (this filter cannot observe it; the Kalman filter can).

use crate::estimator::{TiltEstimate, tilt_from_accel_rad};
use crate::units::ImuSampleSi;
use params::{ParamError, Validate, require_positive};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ComplementaryConfig {
    /// Crossover time constant τ, s: below 1/(2πτ) the accelerometer wins, above it the gyro.
    pub time_constant_s: f64,
}

impl Default for ComplementaryConfig {
    fn default() -> Self {
        // 0.5 s: accelerations of a balancing robot last ~0.1 s and average out, while a gyro
        // bias residual of 0.005 rad/s only leaves τ·b = 2.5 mrad of tilt error
        ComplementaryConfig {
            time_constant_s: 0.5,
        }
    }
}

impl Validate for ComplementaryConfig {
    fn validate(&self) -> Result<(), ParamError> {
        require_positive("time_constant_s", self.time_constant_s)
    }
}

#[derive(Clone, Debug)]
pub struct ComplementaryFilter {
    config: ComplementaryConfig,
    gyro_bias_rad_s: f64,
    tilt_rad: f64,
    tilt_rate_rad_s: f64,
}

impl ComplementaryFilter {
    pub fn new(config: ComplementaryConfig, initial_tilt_rad: f64, gyro_bias_rad_s: f64) -> Self {
        ComplementaryFilter {
            config,
            gyro_bias_rad_s,
            tilt_rad: initial_tilt_rad,
            tilt_rate_rad_s: 0.0,
        }
    }

    /// `α` for a step of `dt_s`.
    pub fn alpha(&self, dt_s: f64) -> f64 {
        self.config.time_constant_s / (self.config.time_constant_s + dt_s)
    }

    /// One sample, `dt_s` after the previous one (> 0 and finite, the caller checks).
    pub fn update(&mut self, sample: &ImuSampleSi, dt_s: f64) -> TiltEstimate {
        self.tilt_rate_rad_s = sample.gyro_rad_s[1] - self.gyro_bias_rad_s;
        let alpha = self.alpha(dt_s);
        let predicted = self.tilt_rad + self.tilt_rate_rad_s * dt_s;
        self.tilt_rad = alpha * predicted + (1.0 - alpha) * tilt_from_accel_rad(sample.accel_m_s2);
        self.estimate()
    }

    pub fn estimate(&self) -> TiltEstimate {
        TiltEstimate {
            tilt_rad: self.tilt_rad,
            tilt_rate_rad_s: self.tilt_rate_rad_s,
            gyro_bias_rad_s: self.gyro_bias_rad_s,
        }
    }
}

//! Gyro-bias calibration at start: average N samples while the robot is held still.
//!
//! A MEMS gyro's zero-rate offset (up to ±20 °/s on an MPU-6050 by datasheet, a few °/s
//! typically) would integrate into a tilt drift of degrees per second, so the bridge measures it
//! before arming. Stillness is checked twice: every sample's rate and the accelerometer norm must
//! be plausible (else the collection restarts at once), and at the end the per-axis standard
//! deviation of the rates must be small (else it restarts too: someone was moving the robot).

use crate::estimator::tilt_from_accel_rad;
use crate::units::{ImuSampleSi, STANDARD_GRAVITY_M_S2};
use params::{ParamError, Validate, require_positive};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationConfig {
    /// Samples to average (at 1 kHz, 500 = 0.5 s; the bias error falls as noise/√N).
    pub sample_count: usize,
    /// Largest plausible |rate| of a still robot on any axis, rad/s (bias included).
    pub max_abs_rate_rad_s: f64,
    /// Largest per-axis rate standard deviation over the window, rad/s.
    pub max_rate_std_rad_s: f64,
    /// Largest |‖accel‖ − g| of a still robot, m/s².
    pub max_accel_norm_error_m_s2: f64,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        CalibrationConfig {
            sample_count: 500,
            max_abs_rate_rad_s: 0.5,
            max_rate_std_rad_s: 0.02,
            max_accel_norm_error_m_s2: 1.0,
        }
    }
}

impl Validate for CalibrationConfig {
    fn validate(&self) -> Result<(), ParamError> {
        if self.sample_count < 10 {
            return Err(ParamError::new(
                "sample_count",
                format!("must be ≥ 10 (got {})", self.sample_count),
            ));
        }
        require_positive("max_abs_rate_rad_s", self.max_abs_rate_rad_s)?;
        require_positive("max_rate_std_rad_s", self.max_rate_std_rad_s)?;
        require_positive("max_accel_norm_error_m_s2", self.max_accel_norm_error_m_s2)
    }
}

/// The result of a successful calibration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibration {
    /// Mean rate per axis while still, rad/s: subtract it from every later sample.
    pub gyro_bias_rad_s: [f64; 3],
    /// Per-axis standard deviation of the rates, rad/s (a measured noise level).
    pub gyro_noise_std_rad_s: [f64; 3],
    /// Tilt from the mean accelerometer reading, rad: the estimator's starting tilt.
    pub initial_tilt_rad: f64,
    pub sample_count: usize,
}

/// Why a collection started over.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CalibrationRestart {
    /// A rate beyond `max_abs_rate_rad_s` (or a non-finite value).
    RateTooHigh { rate_rad_s: f64 },
    /// ‖accel‖ too far from g: the robot is being moved or the accelerometer is wrong.
    AccelNormOff { norm_m_s2: f64 },
    /// The window's rate scatter exceeded `max_rate_std_rad_s`.
    NotStill { rate_std_rad_s: f64 },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CalibrationProgress {
    Collecting { collected: usize, needed: usize },
    Restarted(CalibrationRestart),
    Done(Calibration),
}

/// Welford accumulation of gyro and accel samples.
#[derive(Clone, Debug)]
pub struct GyroBiasCalibrator {
    config: CalibrationConfig,
    count: usize,
    gyro_mean: [f64; 3],
    gyro_m2: [f64; 3],
    accel_sum: [f64; 3],
}

impl GyroBiasCalibrator {
    pub fn new(config: CalibrationConfig) -> GyroBiasCalibrator {
        GyroBiasCalibrator {
            config,
            count: 0,
            gyro_mean: [0.0; 3],
            gyro_m2: [0.0; 3],
            accel_sum: [0.0; 3],
        }
    }

    pub fn restart(&mut self) {
        *self = GyroBiasCalibrator::new(self.config);
    }

    pub fn push(&mut self, sample: &ImuSampleSi) -> CalibrationProgress {
        if let Some(rate) = sample
            .gyro_rad_s
            .iter()
            .find(|r| !(r.is_finite() && r.abs() <= self.config.max_abs_rate_rad_s))
        {
            self.restart();
            return CalibrationProgress::Restarted(CalibrationRestart::RateTooHigh {
                rate_rad_s: *rate,
            });
        }
        let a = sample.accel_m_s2;
        let norm = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        if !within(
            (norm - STANDARD_GRAVITY_M_S2).abs(),
            self.config.max_accel_norm_error_m_s2,
        ) {
            self.restart();
            return CalibrationProgress::Restarted(CalibrationRestart::AccelNormOff {
                norm_m_s2: norm,
            });
        }
        self.count += 1;
        let n = self.count as f64;
        let axes = self
            .gyro_mean
            .iter_mut()
            .zip(&mut self.gyro_m2)
            .zip(&mut self.accel_sum)
            .zip(sample.gyro_rad_s.into_iter().zip(a));
        for (((mean, m2), accel_sum), (rate, accel)) in axes {
            let delta = rate - *mean;
            *mean += delta / n;
            *m2 += delta * (rate - *mean);
            *accel_sum += accel;
        }
        if self.count < self.config.sample_count {
            return CalibrationProgress::Collecting {
                collected: self.count,
                needed: self.config.sample_count,
            };
        }
        let std = self.gyro_m2.map(|m2| (m2 / (n - 1.0)).sqrt());
        let worst_std = std.iter().copied().fold(0.0, f64::max);
        if worst_std > self.config.max_rate_std_rad_s {
            self.restart();
            return CalibrationProgress::Restarted(CalibrationRestart::NotStill {
                rate_std_rad_s: worst_std,
            });
        }
        let mean_accel = self.accel_sum.map(|s| s / n);
        let calibration = Calibration {
            gyro_bias_rad_s: self.gyro_mean,
            gyro_noise_std_rad_s: std,
            initial_tilt_rad: tilt_from_accel_rad(mean_accel),
            sample_count: self.count,
        };
        self.restart();
        CalibrationProgress::Done(calibration)
    }
}

/// `value ≤ limit`, false for NaN (so a NaN reading never passes a check).
fn within(value: f64, limit: f64) -> bool {
    value <= limit
}

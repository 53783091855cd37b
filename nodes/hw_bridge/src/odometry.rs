//! Wheel odometry: axle position `x` and velocity `ẋ` from the two encoders and the tilt.
//!
//! The encoders sit between the motor (fixed to the body) and the wheel, so they count the wheel
//! angle *relative to the body*, `φ_enc = x/r − θ` (both rotations right-handed about `+y`).
//! Hence `x = r·(φ̄_enc + θ)` with `φ̄` the mean of the wheels, and
//! `ẋ = r·dφ̄_enc/dt + r·θ̇`. One count is `2π·r/CPR` (0.29 mm at 1320 CPR), i.e. 0.29 m/s of
//! velocity per count over a 1 ms sample, so the encoder part of `ẋ` is differenced over each
//! sample and low-passed (first order, `velocity_cutoff_hz`), while `r·θ̇` comes from the gyro
//! unfiltered. Counts are wrapping i32: differences are taken modulo 2³².

use crate::units::EncoderScale;
use params::{ParamError, Validate, require_positive};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryConfig {
    pub encoder: EncoderScale,
    /// Cutoff of the low-pass on the differenced encoder velocity, Hz.
    pub velocity_cutoff_hz: f64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        // 10 Hz: 16 ms of delay, far below the ~1 s position/velocity poles, and quantisation
        // noise on ẋ of ~0.02 m/s rms at 1 kHz and 1320 CPR
        OdometryConfig {
            encoder: EncoderScale::default(),
            velocity_cutoff_hz: 10.0,
        }
    }
}

impl Validate for OdometryConfig {
    fn validate(&self) -> Result<(), ParamError> {
        self.encoder.validate().map_err(|e| e.within("encoder"))?;
        require_positive("velocity_cutoff_hz", self.velocity_cutoff_hz)
    }
}

/// Position and velocity of the axle, project convention.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OdometryEstimate {
    pub position_m: f64,
    pub velocity_m_s: f64,
}

#[derive(Clone, Debug)]
pub struct WheelOdometry {
    config: OdometryConfig,
    last: Option<(f64, i32, i32)>,
    /// Accumulated counts since the first sample (i64: no wrap within any realistic run).
    left_counts: i64,
    right_counts: i64,
    /// Low-passed `r·dφ̄_enc/dt`, m/s.
    rolling_velocity_m_s: f64,
    estimate: OdometryEstimate,
}

impl WheelOdometry {
    pub fn new(config: OdometryConfig) -> WheelOdometry {
        WheelOdometry {
            config,
            last: None,
            left_counts: 0,
            right_counts: 0,
            rolling_velocity_m_s: 0.0,
            estimate: OdometryEstimate::default(),
        }
    }

    /// An encoder sample at `time_s` (device clock) with the current tilt estimate. The first
    /// sample defines `x = r·θ` (the axle's origin is where it was then); a sample not after
    /// the previous one updates nothing.
    pub fn update(
        &mut self,
        time_s: f64,
        left_counts: i32,
        right_counts: i32,
        tilt_rad: f64,
        tilt_rate_rad_s: f64,
    ) -> OdometryEstimate {
        let enc = self.config.encoder;
        match self.last {
            None => {}
            Some((last_time_s, last_left, last_right)) => {
                let dt_s = time_s - last_time_s;
                if !(dt_s > 0.0 && dt_s.is_finite()) {
                    return self.estimate;
                }
                let d_left = i64::from(left_counts.wrapping_sub(last_left));
                let d_right = i64::from(right_counts.wrapping_sub(last_right));
                self.left_counts += d_left;
                self.right_counts += d_right;
                let raw_velocity_m_s = enc.counts_to_m(d_left + d_right) / 2.0 / dt_s;
                let tau_s = 1.0 / (std::f64::consts::TAU * self.config.velocity_cutoff_hz);
                let beta = dt_s / (tau_s + dt_s);
                self.rolling_velocity_m_s += beta * (raw_velocity_m_s - self.rolling_velocity_m_s);
            }
        }
        self.last = Some((time_s, left_counts, right_counts));
        let r = enc.wheel_radius_m;
        let mean_angle_rad = enc.counts_to_rad(self.left_counts + self.right_counts) / 2.0;
        self.estimate = OdometryEstimate {
            position_m: r * (mean_angle_rad + tilt_rad),
            velocity_m_s: self.rolling_velocity_m_s + r * tilt_rate_rad_s,
        };
        self.estimate
    }

    pub fn estimate(&self) -> OdometryEstimate {
        self.estimate
    }
}

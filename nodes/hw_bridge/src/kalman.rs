//! Kalman filter on `[tilt, gyro bias]`: the gyro drives the prediction, the accelerometer tilt corrects it.
//!
//! Model: `θₖ₊₁ = θₖ + (ωₖ − bₖ)·dt + w_θ`, `bₖ₊₁ = bₖ + w_b`, measurement `z = θ_accel = θ + v`.
//! `w_θ` has variance `σ_g²·dt` (gyro white noise of density `σ_g`, rad/s/√Hz, integrated),
//! `w_b` has `σ_bw²·dt` (bias random walk), `v` has `σ_a²`, inflated by `1 + (e/gate)²` where
//! `e = |‖a‖ − g|` so that samples taken while the body accelerates count less. An innovation
//! beyond `innovation_gate_sigma` standard deviations is not used (the body's own acceleration
//! at the IMU can reach tens of m/s² when the motors jerk, and ‖a‖ may still be near g then);
//! the covariance keeps growing meanwhile, so the gate reopens if the filter itself is wrong.
//! The initial covariance is small on purpose: the filter starts from a calibration that
//! averaged hundreds of still samples, and a large `P₀` would make the first samples after the
//! release trust the accelerometer most exactly when the motors start to push.

use crate::estimator::{TiltEstimate, tilt_from_accel_rad};
use crate::units::{ImuSampleSi, STANDARD_GRAVITY_M_S2};
use params::{ParamError, Validate, require_positive};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct KalmanConfig {
    /// Gyro rate noise density σ_g, rad/s/√Hz.
    pub gyro_noise_density_rad_s_sqrt_hz: f64,
    /// Gyro bias random walk σ_bw, rad/s²/√Hz.
    pub bias_random_walk_rad_s2_sqrt_hz: f64,
    /// Standard deviation of the accelerometer tilt σ_a, rad (sensor noise plus the typical
    /// effect of the body's own accelerations).
    pub accel_tilt_noise_rad: f64,
    /// |‖a‖ − g| at which σ_a² is doubled, m/s².
    pub acceleration_gate_m_s2: f64,
    /// Initial standard deviation of the bias state, rad/s (the calibration's residual).
    pub initial_bias_std_rad_s: f64,
    /// Initial standard deviation of the tilt state, rad (the calibration's residual).
    pub initial_tilt_std_rad: f64,
    /// Innovations beyond this many standard deviations are discarded.
    pub innovation_gate_sigma: f64,
}

impl Default for KalmanConfig {
    fn default() -> Self {
        KalmanConfig {
            // MPU-6050 datasheet: 0.005 °/s/√Hz; tripled for motor vibration
            gyro_noise_density_rad_s_sqrt_hz: 0.000_3,
            bias_random_walk_rad_s2_sqrt_hz: 0.000_1,
            // ≈ 0.5 m/s² of unmodelled acceleration over g
            accel_tilt_noise_rad: 0.05,
            acceleration_gate_m_s2: 0.5,
            // 500 still samples at 0.003 rad/s noise average to 1.3e-4 rad/s; the margin covers
            // temperature drift between calibration and release
            initial_bias_std_rad_s: 0.002,
            // accelerometer bias of ~0.05 m/s² is ~5 mrad of tilt, invisible to the calibration
            initial_tilt_std_rad: 0.005,
            innovation_gate_sigma: 5.0,
        }
    }
}

impl Validate for KalmanConfig {
    fn validate(&self) -> Result<(), ParamError> {
        require_positive(
            "gyro_noise_density_rad_s_sqrt_hz",
            self.gyro_noise_density_rad_s_sqrt_hz,
        )?;
        require_positive(
            "bias_random_walk_rad_s2_sqrt_hz",
            self.bias_random_walk_rad_s2_sqrt_hz,
        )?;
        require_positive("accel_tilt_noise_rad", self.accel_tilt_noise_rad)?;
        require_positive("acceleration_gate_m_s2", self.acceleration_gate_m_s2)?;
        require_positive("initial_bias_std_rad_s", self.initial_bias_std_rad_s)?;
        require_positive("initial_tilt_std_rad", self.initial_tilt_std_rad)?;
        require_positive("innovation_gate_sigma", self.innovation_gate_sigma)
    }
}

#[derive(Clone, Debug)]
pub struct TiltKalmanFilter {
    config: KalmanConfig,
    tilt_rad: f64,
    bias_rad_s: f64,
    /// Covariance `[[p_θθ, p_θb], [p_θb, p_bb]]`.
    p: [[f64; 2]; 2],
    tilt_rate_rad_s: f64,
    rejected_updates: u64,
}

impl TiltKalmanFilter {
    pub fn new(config: KalmanConfig, initial_tilt_rad: f64, initial_bias_rad_s: f64) -> Self {
        let st = config.initial_tilt_std_rad;
        let sb = config.initial_bias_std_rad_s;
        TiltKalmanFilter {
            config,
            tilt_rad: initial_tilt_rad,
            bias_rad_s: initial_bias_rad_s,
            p: [[st * st, 0.0], [0.0, sb * sb]],
            tilt_rate_rad_s: 0.0,
            rejected_updates: 0,
        }
    }

    /// Accelerometer updates discarded by the innovation gate (or non-finite).
    pub fn rejected_updates(&self) -> u64 {
        self.rejected_updates
    }

    /// One sample, `dt_s` after the previous one (> 0 and finite, the caller checks).
    pub fn update(&mut self, sample: &ImuSampleSi, dt_s: f64) -> TiltEstimate {
        let c = &self.config;
        // predict with F = [[1, −dt], [0, 1]]
        self.tilt_rate_rad_s = sample.gyro_rad_s[1] - self.bias_rad_s;
        self.tilt_rad += self.tilt_rate_rad_s * dt_s;
        let [[p00, p01], [_, p11]] = self.p;
        let q_tilt = c.gyro_noise_density_rad_s_sqrt_hz.powi(2) * dt_s;
        let q_bias = c.bias_random_walk_rad_s2_sqrt_hz.powi(2) * dt_s;
        let p00 = p00 - 2.0 * dt_s * p01 + dt_s * dt_s * p11 + q_tilt;
        let p01 = p01 - dt_s * p11;
        let p11 = p11 + q_bias;

        // correct with H = [1, 0]
        let a = sample.accel_m_s2;
        let norm_error = ((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt() - STANDARD_GRAVITY_M_S2)
            / c.acceleration_gate_m_s2;
        let r = c.accel_tilt_noise_rad.powi(2) * (1.0 + norm_error * norm_error);
        let innovation = tilt_from_accel_rad(a) - self.tilt_rad;
        let s = p00 + r;
        let (k0, k1) = (p00 / s, p01 / s);
        let within_gate = innovation * innovation <= c.innovation_gate_sigma.powi(2) * s;
        if innovation.is_finite() && s.is_finite() && s > 0.0 && within_gate {
            self.tilt_rad += k0 * innovation;
            self.bias_rad_s += k1 * innovation;
            self.p = [
                [(1.0 - k0) * p00, (1.0 - k0) * p01],
                [(1.0 - k0) * p01, p11 - k1 * p01],
            ];
        } else {
            self.p = [[p00, p01], [p01, p11]];
            self.rejected_updates += 1;
        }
        self.estimate()
    }

    pub fn estimate(&self) -> TiltEstimate {
        TiltEstimate {
            tilt_rad: self.tilt_rad,
            tilt_rate_rad_s: self.tilt_rate_rad_s,
            gyro_bias_rad_s: self.bias_rad_s,
        }
    }

    /// Standard deviations of tilt (rad) and bias (rad/s) the filter believes in.
    pub fn std_devs(&self) -> (f64, f64) {
        (self.p[0][0].sqrt(), self.p[1][1].sqrt())
    }
}

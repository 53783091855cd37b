//! State estimator: raw IMU and encoder frames to the state `[x, ẋ, θ, θ̇]`, with calibration first.
//!
//! Sequence: [`GyroBiasCalibrator`] collects still samples, then the selected tilt filter
//! ([`ComplementaryFilter`] or [`TiltKalmanFilter`]) starts from the calibrated bias and tilt;
//! [`WheelOdometry`] turns encoder counts into `x`, `ẋ` using the latest tilt. Sample intervals
//! come from the device timestamps (unwrapped); a gap longer than `max_sample_gap_s` is not
//! integrated across (the filter restarts from the accelerometer tilt and the gap is counted).

use crate::calibration::{
    Calibration, CalibrationConfig, CalibrationProgress, CalibrationRestart, GyroBiasCalibrator,
};
use crate::complementary::{ComplementaryConfig, ComplementaryFilter};
use crate::kalman::{KalmanConfig, TiltKalmanFilter};
use crate::odometry::{OdometryConfig, WheelOdometry};
use crate::protocol::{EncoderSample, ImuSample};
use crate::units::{ImuSampleSi, ImuScale, TimestampUnwrapper};
use params::{ParamError, Validate, require_positive};
use plant_sim::State;
use serde::{Deserialize, Serialize};

/// Tilt from the accelerometer alone, rad: `atan2(−a_x, a_z)`.
///
/// A still IMU tilted forward by `θ` about `+y` reads `a = g·(−sin θ, 0, cos θ)`
/// (docs/protocol.md, "Axes"), hence the formula; it is exact for any `θ` in (−π, π] and
/// independent of the accelerometer's scale.
pub fn tilt_from_accel_rad(accel_m_s2: [f64; 3]) -> f64 {
    (-accel_m_s2[0]).atan2(accel_m_s2[2])
}

/// Output of a tilt filter.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TiltEstimate {
    pub tilt_rad: f64,
    pub tilt_rate_rad_s: f64,
    /// The bias subtracted from the pitch gyro, rad/s.
    pub gyro_bias_rad_s: f64,
}

/// Which tilt filter runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TiltFilterKind {
    Complementary,
    #[default]
    Kalman,
}

/// The estimator's parameters (the `hw_bridge` node's `estimator` section later).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorConfig {
    pub filter: TiltFilterKind,
    pub imu: ImuScale,
    pub complementary: ComplementaryConfig,
    pub kalman: KalmanConfig,
    pub odometry: OdometryConfig,
    pub calibration: CalibrationConfig,
    /// Longest interval between IMU samples that is integrated, s.
    pub max_sample_gap_s: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            filter: TiltFilterKind::default(),
            imu: ImuScale::default(),
            complementary: ComplementaryConfig::default(),
            kalman: KalmanConfig::default(),
            odometry: OdometryConfig::default(),
            calibration: CalibrationConfig::default(),
            max_sample_gap_s: 0.05,
        }
    }
}

impl Validate for EstimatorConfig {
    fn validate(&self) -> Result<(), ParamError> {
        self.complementary
            .validate()
            .map_err(|e| e.within("complementary"))?;
        self.kalman.validate().map_err(|e| e.within("kalman"))?;
        self.odometry.validate().map_err(|e| e.within("odometry"))?;
        self.calibration
            .validate()
            .map_err(|e| e.within("calibration"))?;
        require_positive("max_sample_gap_s", self.max_sample_gap_s)
    }
}

/// Either tilt filter behind one interface.
#[derive(Clone, Debug)]
pub enum TiltFilter {
    Complementary(ComplementaryFilter),
    Kalman(TiltKalmanFilter),
}

impl TiltFilter {
    pub fn new(config: &EstimatorConfig, initial_tilt_rad: f64, gyro_bias_rad_s: f64) -> Self {
        match config.filter {
            TiltFilterKind::Complementary => TiltFilter::Complementary(ComplementaryFilter::new(
                config.complementary,
                initial_tilt_rad,
                gyro_bias_rad_s,
            )),
            TiltFilterKind::Kalman => TiltFilter::Kalman(TiltKalmanFilter::new(
                config.kalman,
                initial_tilt_rad,
                gyro_bias_rad_s,
            )),
        }
    }

    pub fn update(&mut self, sample: &ImuSampleSi, dt_s: f64) -> TiltEstimate {
        match self {
            TiltFilter::Complementary(f) => f.update(sample, dt_s),
            TiltFilter::Kalman(f) => f.update(sample, dt_s),
        }
    }

    pub fn estimate(&self) -> TiltEstimate {
        match self {
            TiltFilter::Complementary(f) => f.estimate(),
            TiltFilter::Kalman(f) => f.estimate(),
        }
    }
}

/// What one IMU sample did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ImuUpdate {
    Calibrating(CalibrationProgress),
    /// Calibration finished with this sample; the filter now runs.
    Calibrated(Calibration),
    Estimated(TiltEstimate),
    /// Not after the previous sample (duplicate or out of order): ignored.
    Ignored,
    /// The interval exceeded `max_sample_gap_s`: the filter restarted from the accelerometer.
    Gap {
        gap_s: f64,
    },
}

/// Counters of the estimator's anomalies.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EstimatorStats {
    pub calibration_restarts: u64,
    pub ignored_samples: u64,
    pub sample_gaps: u64,
}

#[derive(Clone, Debug)]
enum Phase {
    Calibrating(GyroBiasCalibrator),
    Running {
        filter: TiltFilter,
        calibration: Calibration,
    },
}

/// Calibration, tilt filter and odometry in one place, fed with decoded frames.
#[derive(Clone, Debug)]
pub struct StateEstimator {
    config: EstimatorConfig,
    phase: Phase,
    odometry: WheelOdometry,
    imu_clock: TimestampUnwrapper,
    encoder_clock: TimestampUnwrapper,
    last_imu_time_s: Option<f64>,
    last_restart: Option<CalibrationRestart>,
    stats: EstimatorStats,
}

impl StateEstimator {
    /// A validated estimator, calibrating first.
    pub fn new(config: EstimatorConfig) -> Result<StateEstimator, ParamError> {
        config.validate()?;
        Ok(StateEstimator {
            config,
            phase: Phase::Calibrating(GyroBiasCalibrator::new(config.calibration)),
            odometry: WheelOdometry::new(config.odometry),
            imu_clock: TimestampUnwrapper::default(),
            encoder_clock: TimestampUnwrapper::default(),
            last_imu_time_s: None,
            last_restart: None,
            stats: EstimatorStats::default(),
        })
    }

    /// Starts over: calibration, clocks and odometry (e.g. after the MCU rebooted).
    pub fn reset(&mut self) {
        let stats = self.stats;
        if let Ok(fresh) = StateEstimator::new(self.config) {
            *self = fresh;
        }
        self.stats = stats;
    }

    pub fn on_imu(&mut self, sample: &ImuSample) -> ImuUpdate {
        let time_s = self.imu_clock.unwrap(sample.timestamp_us) as f64 * 1e-6;
        let si = self.config.imu.to_si(sample.accel_lsb, sample.gyro_lsb);
        let dt_s = match self.last_imu_time_s {
            Some(last) => time_s - last,
            None => 0.0,
        };
        if self.last_imu_time_s.is_some() && dt_s <= 0.0 {
            self.stats.ignored_samples += 1;
            return ImuUpdate::Ignored;
        }
        self.last_imu_time_s = Some(time_s);
        match &mut self.phase {
            Phase::Calibrating(calibrator) => match calibrator.push(&si) {
                CalibrationProgress::Done(calibration) => {
                    let filter = TiltFilter::new(
                        &self.config,
                        calibration.initial_tilt_rad,
                        calibration.gyro_bias_rad_s[1],
                    );
                    self.phase = Phase::Running {
                        filter,
                        calibration,
                    };
                    ImuUpdate::Calibrated(calibration)
                }
                progress => {
                    if let CalibrationProgress::Restarted(why) = progress {
                        self.stats.calibration_restarts += 1;
                        self.last_restart = Some(why);
                    }
                    ImuUpdate::Calibrating(progress)
                }
            },
            Phase::Running { filter, .. } => {
                if dt_s > self.config.max_sample_gap_s {
                    self.stats.sample_gaps += 1;
                    let bias = filter.estimate().gyro_bias_rad_s;
                    *filter =
                        TiltFilter::new(&self.config, tilt_from_accel_rad(si.accel_m_s2), bias);
                    return ImuUpdate::Gap { gap_s: dt_s };
                }
                ImuUpdate::Estimated(filter.update(&si, dt_s))
            }
        }
    }

    pub fn on_encoders(&mut self, sample: &EncoderSample) {
        let time_s = self.encoder_clock.unwrap(sample.timestamp_us) as f64 * 1e-6;
        let tilt = self.tilt().unwrap_or_default();
        self.odometry.update(
            time_s,
            sample.left_counts,
            sample.right_counts,
            tilt.tilt_rad,
            tilt.tilt_rate_rad_s,
        );
    }

    /// The tilt estimate, once calibrated.
    pub fn tilt(&self) -> Option<TiltEstimate> {
        match &self.phase {
            Phase::Calibrating(_) => None,
            Phase::Running { filter, .. } => Some(filter.estimate()),
        }
    }

    /// The full state, once calibrated.
    pub fn state(&self) -> Option<State> {
        let tilt = self.tilt()?;
        let odo = self.odometry.estimate();
        Some(State {
            position_m: odo.position_m,
            velocity_m_s: odo.velocity_m_s,
            tilt_rad: tilt.tilt_rad,
            tilt_rate_rad_s: tilt.tilt_rate_rad_s,
        })
    }

    pub fn calibration(&self) -> Option<Calibration> {
        match &self.phase {
            Phase::Calibrating(_) => None,
            Phase::Running { calibration, .. } => Some(*calibration),
        }
    }

    pub fn is_ready(&self) -> bool {
        matches!(self.phase, Phase::Running { .. })
    }

    pub fn last_calibration_restart(&self) -> Option<CalibrationRestart> {
        self.last_restart
    }

    pub fn stats(&self) -> EstimatorStats {
        self.stats
    }

    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }
}

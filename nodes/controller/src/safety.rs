//! Safety cutoff: the explicit error path that stops the motors when the robot has fallen or the
//! state estimate cannot be trusted.
//!
//! [`SafetyConfig::check`] returns `Err(SafetyCutoff)` when the tilt leaves
//! `±fall_tilt_limit_rad` (past that angle no controller here can recover and driving the wheels
//! only makes the fall worse), when an optional tilt-rate or position limit is exceeded, or when
//! any state component is NaN/∞ (a broken estimator must never reach the motor). The caller is
//! expected to command 0 V and latch the cutoff; [`SafetyGate`] does that.
//!
//! Sign convention: limits are symmetric, so they hold in any tilt convention; the state is the
//! project's (`plant_sim::conventions`).

use params::{ParamError, Validate};
use plant_sim::State;
use serde::Deserialize;
use std::fmt;

/// Limits of the safety cutoff.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    /// Tilt beyond which the robot counts as fallen, rad (> 0, at most π/2).
    #[serde(default = "default_fall_tilt_limit")]
    pub fall_tilt_limit_rad: f64,
    /// Largest tolerated tilt rate, rad/s (0 = no limit).
    #[serde(default)]
    pub tilt_rate_limit_rad_s: f64,
    /// Largest tolerated distance from the start, m (0 = no limit).
    #[serde(default)]
    pub position_limit_m: f64,
}

fn default_fall_tilt_limit() -> f64 {
    0.8
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            fall_tilt_limit_rad: default_fall_tilt_limit(),
            tilt_rate_limit_rad_s: 0.0,
            position_limit_m: 0.0,
        }
    }
}

impl Validate for SafetyConfig {
    fn validate(&self) -> Result<(), ParamError> {
        params::require_finite("fall_tilt_limit_rad", self.fall_tilt_limit_rad)?;
        if !(self.fall_tilt_limit_rad > 0.0
            && self.fall_tilt_limit_rad <= std::f64::consts::FRAC_PI_2)
        {
            return Err(ParamError::new(
                "fall_tilt_limit_rad",
                format!("must be within (0, π/2] (got {})", self.fall_tilt_limit_rad),
            ));
        }
        params::require_non_negative("tilt_rate_limit_rad_s", self.tilt_rate_limit_rad_s)?;
        params::require_non_negative("position_limit_m", self.position_limit_m)
    }
}

/// Why the safety cutoff tripped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SafetyCutoff {
    /// A state component is NaN or infinite.
    NonFiniteState { field: &'static str },
    /// `|θ|` exceeded the fall limit.
    Fallen { tilt_rad: f64, limit_rad: f64 },
    /// `|θ̇|` exceeded its limit.
    TiltRate {
        tilt_rate_rad_s: f64,
        limit_rad_s: f64,
    },
    /// `|x|` exceeded its limit.
    Position { position_m: f64, limit_m: f64 },
}

impl fmt::Display for SafetyCutoff {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SafetyCutoff::NonFiniteState { field } => {
                write!(f, "safety cutoff: state {field} is not finite")
            }
            SafetyCutoff::Fallen {
                tilt_rad,
                limit_rad,
            } => {
                write!(
                    f,
                    "safety cutoff: fallen (|tilt| {:.3} rad > {limit_rad} rad)",
                    tilt_rad.abs()
                )
            }
            SafetyCutoff::TiltRate {
                tilt_rate_rad_s,
                limit_rad_s,
            } => write!(
                f,
                "safety cutoff: |tilt rate| {:.3} rad/s > {limit_rad_s} rad/s",
                tilt_rate_rad_s.abs()
            ),
            SafetyCutoff::Position {
                position_m,
                limit_m,
            } => {
                write!(
                    f,
                    "safety cutoff: |position| {:.3} m > {limit_m} m",
                    position_m.abs()
                )
            }
        }
    }
}

impl std::error::Error for SafetyCutoff {}

impl SafetyConfig {
    /// `Ok` when the state is safe to control, otherwise the first limit that tripped
    /// (non-finite values first).
    pub fn check(&self, state: &State) -> Result<(), SafetyCutoff> {
        let fields = [
            ("position_m", state.position_m),
            ("velocity_m_s", state.velocity_m_s),
            ("tilt_rad", state.tilt_rad),
            ("tilt_rate_rad_s", state.tilt_rate_rad_s),
        ];
        if let Some((field, _)) = fields.iter().find(|(_, v)| !v.is_finite()) {
            return Err(SafetyCutoff::NonFiniteState { field });
        }
        if state.tilt_rad.abs() > self.fall_tilt_limit_rad {
            return Err(SafetyCutoff::Fallen {
                tilt_rad: state.tilt_rad,
                limit_rad: self.fall_tilt_limit_rad,
            });
        }
        if self.tilt_rate_limit_rad_s > 0.0
            && state.tilt_rate_rad_s.abs() > self.tilt_rate_limit_rad_s
        {
            return Err(SafetyCutoff::TiltRate {
                tilt_rate_rad_s: state.tilt_rate_rad_s,
                limit_rad_s: self.tilt_rate_limit_rad_s,
            });
        }
        if self.position_limit_m > 0.0 && state.position_m.abs() > self.position_limit_m {
            return Err(SafetyCutoff::Position {
                position_m: state.position_m,
                limit_m: self.position_limit_m,
            });
        }
        Ok(())
    }
}

/// The cutoff as a control loop applies it, the only one in balancebot (the controller node and
/// the in-process runner both run it, through [`crate::supervisor::Supervisor`]):
///
/// - a non-finite state is refused for that sample only (the next finite one is used);
/// - a fall (|tilt| past `fall_tilt_limit_rad`), or a tilt-rate or position limit, latches the
///   cutoff. The latch releases by itself once a finite state is back within every limit and
///   |tilt| is inside **half** the fall limit: a robot set back upright (or a simulation reset)
///   resumes, while one lying near the limit does not chatter on and off. Nothing resets it
///   earlier, on purpose: the only safe state to restart from is near upright.
#[derive(Clone, Debug)]
pub struct SafetyGate {
    config: SafetyConfig,
    latched: Option<SafetyCutoff>,
}

impl SafetyGate {
    pub fn new(config: SafetyConfig) -> SafetyGate {
        SafetyGate {
            config,
            latched: None,
        }
    }

    /// New limits; a latched cutoff stays latched until the release condition holds.
    pub fn set_config(&mut self, config: SafetyConfig) {
        self.config = config;
    }

    /// `Ok` when `state` may be controlled, else the cutoff holding (latched or this sample's).
    pub fn check(&mut self, state: &State) -> Result<(), SafetyCutoff> {
        let verdict = self.config.check(state);
        if let Some(latched) = self.latched {
            let back_upright =
                verdict.is_ok() && state.tilt_rad.abs() <= 0.5 * self.config.fall_tilt_limit_rad;
            if !back_upright {
                return Err(latched);
            }
            self.latched = None;
        }
        match verdict {
            Err(cutoff @ SafetyCutoff::NonFiniteState { .. }) => Err(cutoff),
            Err(cutoff) => {
                self.latched = Some(cutoff);
                Err(cutoff)
            }
            Ok(()) => Ok(()),
        }
    }

    /// The latched cutoff, if any.
    pub fn latched(&self) -> Option<SafetyCutoff> {
        self.latched
    }
}

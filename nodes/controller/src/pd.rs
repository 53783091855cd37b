//! PD (optionally PID) tilt controller — the paper's eq. 7.
//!
//! `V = Kp·e + Ki·∫e dt + Kd·ė` with the tilt error `e = θ_ref − θ` and `ė = −θ̇`: the measured
//! tilt rate, not a differenced angle (no derivative kick, no noise amplification by `1/dt`),
//! and the tilt reference treated as constant between periods (derivative on measurement).
//!
//! Sign convention (see `plant_sim::conventions`): `θ > 0` leans forward and `V > 0` drives
//! forward. With `θ_ref = 0` the law reads `V = −(Kp·θ + Kd·θ̇)`, which is the same law in the
//! paper's eq. 5 coordinates (tilt and voltage both flip there), so Table 3's `Kp = 2.8`,
//! `Kd = 0.027` carry over unchanged. A forward lean commands a *negative* voltage because in the
//! paper's models a positive voltage tips the body forward (`B₄ > 0`).
//!
//! `θ_ref` comes from the optional outer position loop ([`PositionLoopConfig`], off by default,
//! as in the paper). The integral is frozen while the output is saturated and integrating
//! would push it further into saturation (conditional integration, an anti-windup).

use crate::position_loop::PositionLoopConfig;
use crate::registry::{BuildContext, ControllerSpec};
use crate::{ControlOutput, Controller, Diagnostics, saturate};
use params::{ParamError, Validate};
use plant_sim::State;
use serde::Deserialize;

/// Gains of the PD controller (Table 3: `kp = 2.8`, `kd = 0.027`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdConfig {
    /// Proportional gain, V/rad.
    pub kp: f64,
    /// Derivative gain, V·s/rad.
    pub kd: f64,
    /// Integral gain, V/(rad·s); 0 (the default) gives the paper's PD.
    #[serde(default)]
    pub ki: f64,
    /// Outer position loop producing the tilt reference; off by default.
    #[serde(default)]
    pub position_loop: PositionLoopConfig,
}

impl PdConfig {
    /// Table 3 of the paper.
    pub const PAPER: PdConfig = PdConfig {
        kp: 2.8,
        kd: 0.027,
        ki: 0.0,
        position_loop: PositionLoopConfig {
            kp_rad_per_m: 0.0,
            kd_rad_s_per_m: 0.0,
            max_tilt_reference_rad: 0.0,
        },
    };
}

impl Validate for PdConfig {
    fn validate(&self) -> Result<(), ParamError> {
        params::require_finite("kp", self.kp)?;
        params::require_finite("kd", self.kd)?;
        params::require_finite("ki", self.ki)?;
        self.position_loop
            .validate()
            .map_err(|e| e.within("position_loop"))
    }
}

impl ControllerSpec for PdConfig {
    const NAME: &'static str = "pd";
    const TITLE: &'static str = "PD";
    const SUMMARY: &'static str =
        "tilt PD (optionally PID) of the paper's eq. 7, with an optional outer position loop";

    fn build(&self, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>, ParamError> {
        Ok(Box::new(Pd::new(self, ctx.voltage_limit_v)?))
    }
}

/// The PD/PID controller of eq. 7.
#[derive(Clone, Debug)]
pub struct Pd {
    config: PdConfig,
    voltage_limit_v: f64,
    /// `∫e dt`, rad·s.
    integral_rad_s: f64,
    position_reference_m: f64,
    last_tilt_reference_rad: Option<f64>,
}

impl Pd {
    /// `voltage_limit_v` is the symmetric output limit (0 = none).
    pub fn new(config: &PdConfig, voltage_limit_v: f64) -> Result<Pd, ParamError> {
        config.validate()?;
        params::require_non_negative("voltage_limit_v", voltage_limit_v)?;
        Ok(Pd {
            config: *config,
            voltage_limit_v,
            integral_rad_s: 0.0,
            position_reference_m: 0.0,
            last_tilt_reference_rad: None,
        })
    }

    /// Position the outer loop regulates to, metres (0 by default).
    pub fn set_position_reference(&mut self, position_m: f64) {
        self.position_reference_m = position_m;
    }

    pub fn config(&self) -> &PdConfig {
        &self.config
    }
}

impl Controller for Pd {
    fn name(&self) -> &'static str {
        "pd"
    }

    fn update(&mut self, state: &State, period_s: f64) -> ControlOutput {
        let loop_cfg = &self.config.position_loop;
        let reference = loop_cfg.tilt_reference_for(state, self.position_reference_m);
        self.last_tilt_reference_rad = reference.or(self.last_tilt_reference_rad);
        let tilt_reference_rad = reference.unwrap_or(0.0);
        let error_rad = tilt_reference_rad - state.tilt_rad;
        let error_rate_rad_s = -state.tilt_rate_rad_s;
        let pd_v = self.config.kp * error_rad + self.config.kd * error_rate_rad_s;

        let candidate_rad_s = self.integral_rad_s + error_rad * period_s.max(0.0);
        let candidate = saturate(
            pd_v + self.config.ki * candidate_rad_s,
            self.voltage_limit_v,
        );
        let winding_up =
            candidate.saturated && (self.config.ki * error_rad) * candidate.voltage_v > 0.0;
        if self.config.ki != 0.0 && !winding_up && candidate_rad_s.is_finite() {
            self.integral_rad_s = candidate_rad_s;
        }
        saturate(
            pd_v + self.config.ki * self.integral_rad_s,
            self.voltage_limit_v,
        )
    }

    fn reset(&mut self) {
        self.integral_rad_s = 0.0;
        self.last_tilt_reference_rad = None;
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics {
            tilt_reference_rad: self.last_tilt_reference_rad,
            ..Diagnostics::default()
        }
    }
}

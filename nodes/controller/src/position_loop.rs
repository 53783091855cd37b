//! Optional outer position loop: turns the position error into a tilt reference for the inner
//! tilt controllers (PD, SMC, FLC).
//!
//! `θ_ref = −(kp·(x − x_ref) + kd·ẋ)`. With both gains zero (the default) the loop is off and
//! `θ_ref = 0`, as in the paper, which regulates the tilt alone and lets `x` drift.
//! The sign follows from the convention (see `plant_sim::conventions`): the gains that
//! stabilise the cascade are found per plant (they are negative for the paper's models, whose
//! inner loop is non-minimum-phase in `x`); `config/` holds tuned values.

use serde::Deserialize;

/// Gains of the outer position loop; zero gains switch it off.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PositionLoopConfig {
    /// Tilt reference per metre of position error, rad/m.
    #[serde(default)]
    pub kp_rad_per_m: f64,
    /// Tilt reference per m/s of velocity, rad·s/m.
    #[serde(default)]
    pub kd_rad_s_per_m: f64,
    /// Largest tilt reference the loop may ask for, rad (0 = no limit).
    #[serde(default)]
    pub max_tilt_reference_rad: f64,
}

impl PositionLoopConfig {
    pub fn is_enabled(&self) -> bool {
        self.kp_rad_per_m != 0.0 || self.kd_rad_s_per_m != 0.0
    }

    /// The tilt reference for the given state and position reference (`x_ref`, metres).
    pub fn tilt_reference_rad(
        &self,
        position_m: f64,
        velocity_m_s: f64,
        position_reference_m: f64,
    ) -> f64 {
        let raw = -(self.kp_rad_per_m * (position_m - position_reference_m)
            + self.kd_rad_s_per_m * velocity_m_s);
        if self.max_tilt_reference_rad > 0.0 {
            raw.clamp(-self.max_tilt_reference_rad, self.max_tilt_reference_rad)
        } else {
            raw
        }
    }

    /// The tilt reference for `state`, or `None` when the loop is off (then `θ_ref = 0`).
    pub fn tilt_reference_for(
        &self,
        state: &plant_sim::State,
        position_reference_m: f64,
    ) -> Option<f64> {
        self.is_enabled().then(|| {
            self.tilt_reference_rad(state.position_m, state.velocity_m_s, position_reference_m)
        })
    }
}

impl params::Validate for PositionLoopConfig {
    fn validate(&self) -> Result<(), params::ParamError> {
        params::require_finite("kp_rad_per_m", self.kp_rad_per_m)?;
        params::require_finite("kd_rad_s_per_m", self.kd_rad_s_per_m)?;
        params::require_non_negative("max_tilt_reference_rad", self.max_tilt_reference_rad)
    }
}

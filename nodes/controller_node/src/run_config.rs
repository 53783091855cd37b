//! The controller node's own `run.*` parameter group: time mode, design model, safety timing,
//! status rate, bumpless transfer and service framing.

use controller::config::ControllerConfig;
use nalgebra::{Matrix4, Vector4};
use params::{ParamError, Validate};
use plant_sim::linearize::{LinearModel, linearize_upright};
use plant_sim::params::{PlantConfig, PlantModel};
use serde::Deserialize;

/// How the node follows time: the one definition all nodes share.
pub use rosnode::topics::TimeMode;

/// The linear model the LQR gain and the SMC equivalent control are designed on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DesignModel {
    /// The Table-1 nonlinear plant (eq. 1–2), linearized at upright.
    #[default]
    Nonlinear,
    /// The paper's eq. 5 plant, linearized at upright.
    PaperLinear,
    /// `run.model_a` (16 numbers, row-major) and `run.model_b` (4 numbers).
    Explicit,
}

/// How the `controller/set_strategy` service is framed (the caller's RMW decides).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Framing {
    /// rmw_fastrtps, Jazzy's default RMW.
    Enhanced,
    /// rmw_cyclonedds_cpp.
    Cyclone,
}

impl Framing {
    pub fn to_service_framing(self) -> rosnode::ServiceFraming {
        match self {
            Framing::Enhanced => rosnode::ServiceFraming::Enhanced,
            Framing::Cyclone => rosnode::ServiceFraming::Cyclone,
        }
    }
}

/// `run.*` of node `controller`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    pub time_mode: TimeMode,
    pub design_model: DesignModel,
    /// `A`, row-major, for `design_model: explicit`.
    pub model_a: Vec<f64>,
    /// `B` for `design_model: explicit`.
    pub model_b: Vec<f64>,
    /// Realtime: command zero when the newest state is older than this many control periods.
    pub stale_state_periods: u32,
    /// How often `controller/status` is published, s (lockstep: in sim time).
    pub status_period_s: f64,
    /// Time constant of the bumpless-transfer offset's decay, s (0 = switch without transfer).
    pub bumpless_time_constant_s: f64,
    /// Framing of the SetStrategy service; absent: from `RMW_IMPLEMENTATION` (default enhanced).
    pub service_framing: Option<Framing>,
    /// Lockstep: answer the state stamped `t_k` only once the disturbance stamped `t_k` has
    /// arrived (set it when a disturbance node runs, so its position offset is applied exactly
    /// as the in-process runner does).
    pub wait_for_disturbance: bool,
    /// SCHED_FIFO priority of the node (1..=99), 0 = the default scheduler.
    pub realtime_priority: i32,
    /// Lock every page of the node in memory (mlockall).
    pub lock_memory: bool,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            time_mode: TimeMode::Realtime,
            design_model: DesignModel::Nonlinear,
            model_a: Vec::new(),
            model_b: Vec::new(),
            stale_state_periods: 5,
            status_period_s: 0.02,
            bumpless_time_constant_s: 0.1,
            service_framing: None,
            wait_for_disturbance: false,
            realtime_priority: 0,
            lock_memory: false,
        }
    }
}

impl Validate for RunConfig {
    fn validate(&self) -> Result<(), ParamError> {
        if self.stale_state_periods == 0 {
            return Err(ParamError::new("stale_state_periods", "must be ≥ 1"));
        }
        params::require_positive("status_period_s", self.status_period_s)?;
        params::require_non_negative("bumpless_time_constant_s", self.bumpless_time_constant_s)?;
        if self.design_model == DesignModel::Explicit {
            self.explicit_model()?;
        }
        self.realtime_options().validate()
    }
}

impl RunConfig {
    /// `realtime_priority` and `lock_memory` (the controller's loop waits on states, not on a
    /// clock: it has no spin).
    pub fn realtime_options(&self) -> rosnode::rt::RealtimeOptions {
        rosnode::rt::RealtimeOptions::new(self.realtime_priority, self.lock_memory, 0)
    }

    fn explicit_model(&self) -> Result<LinearModel, ParamError> {
        if self.model_a.len() != 16 {
            return Err(ParamError::new(
                "model_a",
                format!(
                    "design_model explicit needs 16 numbers (row-major 4×4), got {}",
                    self.model_a.len()
                ),
            ));
        }
        if self.model_b.len() != 4 {
            return Err(ParamError::new(
                "model_b",
                format!(
                    "design_model explicit needs 4 numbers, got {}",
                    self.model_b.len()
                ),
            ));
        }
        for (key, values) in [("model_a", &self.model_a), ("model_b", &self.model_b)] {
            if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
                return Err(ParamError::new(key, format!("must be finite (got {bad})")));
            }
        }
        Ok(LinearModel {
            a: Matrix4::from_row_slice(&self.model_a),
            b: Vector4::from_column_slice(&self.model_b),
        })
    }

    /// The design model this configuration names.
    pub fn design_model(&self) -> Result<LinearModel, ParamError> {
        let plant_model = match self.design_model {
            DesignModel::Explicit => return self.explicit_model(),
            DesignModel::Nonlinear => PlantModel::Nonlinear,
            DesignModel::PaperLinear => PlantModel::PaperLinear,
        };
        let plant = PlantConfig {
            model: plant_model,
            ..PlantConfig::default()
        }
        .build_plant()?;
        Ok(linearize_upright(plant.as_ref()))
    }

    /// Lockstep: publish the status every this many steps, so its rate matches
    /// `status_period_s` in sim time.
    pub fn status_every_steps(&self, config: &ControllerConfig) -> u64 {
        let steps = (self.status_period_s / config.control_period_s).round();
        if steps.is_finite() && steps >= 1.0 {
            steps.min(u64::MAX as f64) as u64
        } else {
            1
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_explicit_needs_sixteen_numbers() {
        assert!(RunConfig::default().validate().is_ok());
        let mut run = RunConfig {
            design_model: DesignModel::Explicit,
            ..RunConfig::default()
        };
        assert_eq!(run.validate().unwrap_err().key, "model_a");
        run.model_a = (0..16).map(f64::from).collect();
        run.model_b = vec![0.0, 1.0, 0.0, -1.0];
        let model = run.design_model().unwrap();
        assert_eq!(model.a[(1, 2)], 6.0);
        assert_eq!(model.b[3], -1.0);
    }

    #[test]
    fn nonlinear_design_model_is_the_table1_linearization() {
        let model = RunConfig::default().design_model().unwrap();
        let plant = PlantConfig::default().build_plant().unwrap();
        assert_eq!(model, linearize_upright(plant.as_ref()));
    }
}

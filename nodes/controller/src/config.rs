//! Controller parameters (the `controller` node's section of a ROS 2 parameter file) and the
//! factory that builds the selected strategy.

use crate::Controller;
use crate::flc::FlcConfig;
use crate::lqr::LqrConfig;
use crate::pd::PdConfig;
use crate::safety::SafetyConfig;
use crate::smc::SmcConfig;
use params::{ParamError, Validate};
use plant_sim::linearize::LinearModel;
use serde::Deserialize;

/// Which control law runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    Pd,
    Lqr,
    Smc,
    Flc,
}

impl Strategy {
    pub const ALL: [Strategy; 4] = [Strategy::Pd, Strategy::Lqr, Strategy::Smc, Strategy::Flc];

    pub fn name(self) -> &'static str {
        match self {
            Strategy::Pd => "pd",
            Strategy::Lqr => "lqr",
            Strategy::Smc => "smc",
            Strategy::Flc => "flc",
        }
    }

    /// Parses `pd|lqr|smc|flc`.
    pub fn parse(text: &str) -> Option<Strategy> {
        Strategy::ALL.into_iter().find(|s| s.name() == text)
    }
}

/// Every parameter of the controller node. All four strategies are configured at once so that
/// the strategy can be switched at run time.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// The active strategy.
    pub strategy: Strategy,
    /// Control period, seconds (1 kHz = 0.001).
    pub control_period_s: f64,
    /// Symmetric limit on the commanded voltage, volts; 0 = no limit.
    pub voltage_limit_v: f64,
    pub pd: PdConfig,
    pub lqr: LqrConfig,
    pub smc: SmcConfig,
    pub flc: FlcConfig,
    #[serde(default)]
    pub safety: SafetyConfig,
}

impl Validate for ControllerConfig {
    fn validate(&self) -> Result<(), ParamError> {
        params::require_positive("control_period_s", self.control_period_s)?;
        params::require_non_negative("voltage_limit_v", self.voltage_limit_v)?;
        self.pd.validate().map_err(|e| e.within("pd"))?;
        self.lqr.validate().map_err(|e| e.within("lqr"))?;
        self.smc.validate().map_err(|e| e.within("smc"))?;
        self.flc.validate().map_err(|e| e.within("flc"))?;
        self.safety.validate().map_err(|e| e.within("safety"))
    }
}

/// Builds the controller for `strategy` (usually `config.strategy`). `model` is the linear model
/// of the plant being controlled, used by the LQR solve and the SMC equivalent control.
pub fn build(
    strategy: Strategy,
    config: &ControllerConfig,
    model: &LinearModel,
) -> Result<Box<dyn Controller>, ParamError> {
    todo_build(strategy, config, model)
}

// Filled in by the controller implementations.
fn todo_build(
    _strategy: Strategy,
    _config: &ControllerConfig,
    _model: &LinearModel,
) -> Result<Box<dyn Controller>, ParamError> {
    Err(ParamError::new("strategy", "not implemented yet"))
}

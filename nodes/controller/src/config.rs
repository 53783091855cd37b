//! Controller parameters (the `controller` node's section of a ROS 2 parameter file) and the
//! factory that builds the selected strategy.

use crate::Controller;
use crate::flc::{Flc, FlcConfig};
use crate::lqr::{Lqr, LqrConfig};
use crate::pd::{Pd, PdConfig};
use crate::safety::SafetyConfig;
use crate::smc::{Smc, SmcConfig};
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
/// Errors name the key (relative to the controller section) that made the build fail.
pub fn build(
    strategy: Strategy,
    config: &ControllerConfig,
    model: &LinearModel,
) -> Result<Box<dyn Controller>, ParamError> {
    params::require_positive("control_period_s", config.control_period_s)?;
    params::require_non_negative("voltage_limit_v", config.voltage_limit_v)?;
    let limit_v = config.voltage_limit_v;
    let period_s = config.control_period_s;
    Ok(match strategy {
        Strategy::Pd => Box::new(Pd::new(&config.pd, limit_v).map_err(|e| e.within("pd"))?),
        Strategy::Lqr => Box::new(
            Lqr::new(&config.lqr, model, period_s, limit_v).map_err(within_unless_top("lqr"))?,
        ),
        Strategy::Smc => Box::new(
            Smc::new(&config.smc, model, period_s, limit_v).map_err(within_unless_top("smc"))?,
        ),
        Strategy::Flc => Box::new(Flc::new(&config.flc, limit_v).map_err(|e| e.within("flc"))?),
    })
}

/// Keys of the controller section itself (period, limit) stay unprefixed.
fn within_unless_top(prefix: &'static str) -> impl Fn(ParamError) -> ParamError {
    move |e| {
        if e.key == "control_period_s" || e.key == "voltage_limit_v" {
            e
        } else {
            e.within(prefix)
        }
    }
}

//! Controller parameters (the `controller` node's section of a ROS 2 parameter file): the keys
//! every strategy shares, and one section per registered control law
//! ([`crate::registry`]), all read at once so that the strategy can be switched at run time.
//!
//! ```yaml
//! controller:
//!   ros__parameters:
//!     strategy: lqr            # any registered name: pd, lqr, smc, flc, …
//!     control_period_s: 0.001
//!     voltage_limit_v: 12.0
//!     safety: {fall_tilt_limit_rad: 0.8}
//!     pd:  {kp: 142.5, kd: 7.8}   # one section per registered controller
//!     lqr: {mode: weights, q_diagonal: [1000.0, 0.0, 15.0, 1.0], r: 1.0}
//!     …
//! ```

use crate::Controller;
use crate::registry::{self, BuildContext, ControllerSpec, LawConfig, Strategy};
use crate::safety::SafetyConfig;
use params::{ConfigError, ParamError, ParameterSet, Validate};
use plant_sim::linearize::LinearModel;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::sync::Arc;

/// The keys of the controller section that are not a law's own.
pub const COMMON_KEYS: [&str; 4] = ["strategy", "control_period_s", "voltage_limit_v", "safety"];

/// The shared keys, as they are in the file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct Common {
    strategy: String,
    control_period_s: f64,
    voltage_limit_v: f64,
    #[serde(default)]
    safety: SafetyConfig,
}

impl Validate for Common {
    fn validate(&self) -> Result<(), ParamError> {
        if registry::strategy(&self.strategy).is_none() {
            return Err(ParamError::new(
                "strategy",
                format!(
                    "unknown value '{}'; allowed: {}",
                    self.strategy,
                    registry::strategies()
                        .iter()
                        .map(|s| format!("`{s}`"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        params::require_positive("control_period_s", self.control_period_s)?;
        params::require_non_negative("voltage_limit_v", self.voltage_limit_v)?;
        self.safety.validate().map_err(|e| e.within("safety"))
    }
}

/// Every parameter of the controller node: the shared keys and every registered law's section.
#[derive(Clone, Debug)]
pub struct ControllerConfig {
    /// The active strategy.
    pub strategy: Strategy,
    /// Control period, seconds (1 kHz = 0.001).
    pub control_period_s: f64,
    /// Symmetric limit on the commanded voltage, volts; 0 = no limit.
    pub voltage_limit_v: f64,
    pub safety: SafetyConfig,
    /// Each registered law's parameters, by name.
    laws: BTreeMap<&'static str, Arc<dyn LawConfig>>,
}

impl PartialEq for ControllerConfig {
    fn eq(&self, other: &Self) -> bool {
        self.strategy == other.strategy
            && self.control_period_s == other.control_period_s
            && self.voltage_limit_v == other.voltage_limit_v
            && self.safety == other.safety
            && self.laws.len() == other.laws.len()
            && self
                .laws
                .iter()
                .zip(&other.laws)
                .all(|((a, x), (b, y))| a == b && x.same_as(y.as_ref()))
    }
}

impl ControllerConfig {
    /// Reads `node`'s section of `set`: the shared keys and the section of every registered
    /// controller (each one is required: the strategy can switch to any of them). `excluded`
    /// are groups that a node binary reads itself (`run`). A key that is neither gets one line
    /// listing what is allowed.
    pub fn read(
        set: &ParameterSet,
        node: &str,
        excluded: &[&str],
    ) -> Result<ControllerConfig, ConfigError> {
        let kinds = registry::kinds();
        let mut groups: Vec<&str> = COMMON_KEYS.to_vec();
        groups.extend(kinds.iter().map(|k| k.name()));
        groups.extend_from_slice(excluded);
        set.check_groups(node, "", &groups)?;
        let mut not_common: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
        not_common.extend_from_slice(excluded);
        let common: Common = set.read_excluding(node, "", &not_common)?;
        let strategy =
            registry::strategy(&common.strategy).expect("Common::validate checked the strategy");
        let mut laws = BTreeMap::new();
        for kind in kinds {
            laws.insert(kind.name(), kind.read(set, node)?);
        }
        Ok(ControllerConfig {
            strategy,
            control_period_s: common.control_period_s,
            voltage_limit_v: common.voltage_limit_v,
            safety: common.safety,
            laws,
        })
    }

    /// The parameters of law `C` (`None` only for a controller registered after this
    /// configuration was read).
    pub fn law<C: ControllerSpec>(&self) -> Option<&C> {
        self.laws.get(C::NAME)?.as_any().downcast_ref::<C>()
    }

    /// The parameters of a built-in law (`PdConfig`, `LqrConfig`, …), which every
    /// configuration has: the built-in controllers are always registered.
    ///
    /// # Panics
    /// For a law this configuration has no section for; use [`Self::law`] for those.
    pub fn builtin<C: ControllerSpec>(&self) -> &C {
        self.law::<C>()
            .unwrap_or_else(|| panic!("no `{}` section: not a built-in controller", C::NAME))
    }

    /// Replaces the parameters of law `C`.
    pub fn set_law<C: ControllerSpec>(&mut self, config: C) {
        self.laws.insert(C::NAME, Arc::new(config));
    }

    /// The strategies this configuration has parameters for, in registry order.
    pub fn strategies(&self) -> Vec<Strategy> {
        registry::strategies()
            .into_iter()
            .filter(|s| self.laws.contains_key(s.name()))
            .collect()
    }

    /// Builds the controller for `strategy` (usually `self.strategy`). `model` is the linear
    /// model of the plant being controlled (the LQR solve, the SMC's equivalent control, …).
    /// Errors name the key relative to the controller section.
    pub fn build(
        &self,
        strategy: Strategy,
        model: &LinearModel,
    ) -> Result<Box<dyn Controller>, ParamError> {
        params::require_positive("control_period_s", self.control_period_s)?;
        params::require_non_negative("voltage_limit_v", self.voltage_limit_v)?;
        let law = self.laws.get(strategy.name()).ok_or_else(|| {
            ParamError::new(
                "strategy",
                format!("no parameters for '{strategy}' (section `{strategy}` missing)"),
            )
        })?;
        let context = BuildContext {
            model,
            control_period_s: self.control_period_s,
            voltage_limit_v: self.voltage_limit_v,
        };
        law.build(&context).map_err(|e| {
            // the shared keys stay unprefixed
            if COMMON_KEYS.contains(&e.key.as_str()) {
                e
            } else {
                e.within(strategy.name())
            }
        })
    }
}

impl Validate for ControllerConfig {
    fn validate(&self) -> Result<(), ParamError> {
        params::require_positive("control_period_s", self.control_period_s)?;
        params::require_non_negative("voltage_limit_v", self.voltage_limit_v)?;
        for (name, law) in &self.laws {
            law.validate().map_err(|e| e.within(name))?;
        }
        self.safety.validate().map_err(|e| e.within("safety"))
    }
}

//! The controllers balancebot knows, registered in one place ([`BUILTIN`]), and the way to add
//! one of your own.
//!
//! A controller is one file: a `*Config` type (serde, [`Validate`]) that implements
//! [`ControllerSpec`] — its name, title and how to build the [`Controller`] — and a line in
//! a registry. Everything else (the `controller.<name>.*` parameters with their one-line
//! errors, the `strategy` parameter and `set_strategy` service of the controller node, bumpless
//! switching, the safety cutoff, `balancebot sim|run|compare`, tables and plots) works from the
//! registry.
//!
//! ```
//! use controller::registry::{self, BuildContext, ControllerSpec, Kind};
//! use controller::{ControlOutput, Controller};
//! use params::{ParamError, Validate};
//!
//! /// `V = −k·θ`: a tilt-only proportional law, too weak to balance, but a controller.
//! #[derive(Clone, Debug, PartialEq, serde::Deserialize)]
//! #[serde(deny_unknown_fields)]
//! struct TiltPConfig {
//!     k: f64,
//! }
//! impl Validate for TiltPConfig {
//!     fn validate(&self) -> Result<(), ParamError> {
//!         params::require_finite("k", self.k)
//!     }
//! }
//! struct TiltP(f64);
//! impl Controller for TiltP {
//!     fn name(&self) -> &'static str { "tilt-p" }
//!     fn update(&mut self, state: &plant_sim::State, _period_s: f64) -> ControlOutput {
//!         ControlOutput { voltage_v: -self.0 * state.tilt_rad, saturated: false }
//!     }
//!     fn reset(&mut self) {}
//! }
//! impl ControllerSpec for TiltPConfig {
//!     const NAME: &'static str = "tilt-p";
//!     const TITLE: &'static str = "P";
//!     const SUMMARY: &'static str = "proportional on the tilt alone";
//!     fn build(&self, _ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>, ParamError> {
//!         Ok(Box::new(TiltP(self.k)))
//!     }
//! }
//! static TILT_P: Kind<TiltPConfig> = Kind::new();
//! registry::register(&TILT_P).unwrap(); // before reading any configuration
//! assert!(registry::strategy("tilt-p").is_some());
//! ```
//!
//! A binary registers its extra controllers once, at start, before it reads a configuration:
//! `controller_node::run_with(&[&MY_KIND])` and `balancebot::cli::main_with(&[&MY_KIND])` do
//! that and then run the node or the command line as usual.

use crate::Controller;
use params::{ConfigError, ParamError, ParameterSet, Validate};
use plant_sim::linearize::LinearModel;
use serde::de::DeserializeOwned;
use std::any::Any;
use std::fmt;
use std::marker::PhantomData;
use std::sync::{Arc, RwLock};

/// A registered control law, by name (`pd`, `lqr`, …). Cheap to copy and compare; made only
/// from the registry ([`strategy`], [`strategies`]) or from the built-in constants.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Strategy(&'static str);

impl Strategy {
    pub const PD: Strategy = Strategy(crate::pd::PdConfig::NAME);
    pub const LQR: Strategy = Strategy(crate::lqr::LqrConfig::NAME);
    pub const SMC: Strategy = Strategy(crate::smc::SmcConfig::NAME);
    pub const FLC: Strategy = Strategy(crate::flc::FlcConfig::NAME);
    pub const MPC: Strategy = Strategy(crate::mpc::MpcConfig::NAME);

    /// The paper's four, in the order of its tables (PD, LQR, SMC, FLC).
    pub const PAPER: [Strategy; 4] = [Strategy::PD, Strategy::LQR, Strategy::SMC, Strategy::FLC];

    /// The parameter-file name: `pd`, `lqr`, …
    pub fn name(self) -> &'static str {
        self.0
    }

    /// The name in tables and legends: `PD`, `LQR`, …
    pub fn title(self) -> &'static str {
        kind(self).map_or(self.0, |k| k.title())
    }

    /// The registered strategy called `text`.
    pub fn parse(text: &str) -> Option<Strategy> {
        strategy(text)
    }

    /// One of the paper's four.
    pub fn is_paper(self) -> bool {
        Strategy::PAPER.contains(&self)
    }
}

impl fmt::Debug for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.0)
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.0)
    }
}

/// What building a controller may use besides its own parameters.
#[derive(Clone, Copy, Debug)]
pub struct BuildContext<'a> {
    /// The linear model it is designed on (the plant linearised at upright).
    pub model: &'a LinearModel,
    /// The control period it runs at, s.
    pub control_period_s: f64,
    /// Its symmetric output limit, V (0 = none).
    pub voltage_limit_v: f64,
}

/// The configuration of one control law: its section `controller.<NAME>` of the parameter
/// files. Implement this for your `*Config` type; the registry does the rest.
pub trait ControllerSpec:
    DeserializeOwned + Validate + Clone + PartialEq + fmt::Debug + Send + Sync + 'static
{
    /// Parameter-file key and strategy name (lower case, `a-z`, `0-9`, `-`).
    const NAME: &'static str;
    /// Short name for tables and plot legends.
    const TITLE: &'static str;
    /// One line for `--help`.
    const SUMMARY: &'static str;
    /// Default values of the section, as a YAML flow mapping (`{k: 1.5, poles: [-20.0]}`),
    /// used under any parameter file (the lowest priority, as ROS 2 declared defaults); `""`
    /// when the built-in presets set the section (the paper's four and the MPC).
    const DEFAULTS: &'static str = "";

    /// The controller for these parameters. Errors name the key (relative to this section;
    /// `control_period_s` and `voltage_limit_v` for the common ones).
    fn build(&self, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>, ParamError>;
}

/// A law's parameters, type-erased: what [`crate::config::ControllerConfig`] holds per law.
pub trait LawConfig: fmt::Debug + Send + Sync + Any {
    fn build(&self, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>, ParamError>;
    fn validate(&self) -> Result<(), ParamError>;
    fn same_as(&self, other: &dyn LawConfig) -> bool;
    fn as_any(&self) -> &dyn Any;
}

impl<C: ControllerSpec> LawConfig for C {
    fn build(&self, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>, ParamError> {
        ControllerSpec::build(self, ctx)
    }
    fn validate(&self) -> Result<(), ParamError> {
        Validate::validate(self)
    }
    fn same_as(&self, other: &dyn LawConfig) -> bool {
        other.as_any().downcast_ref::<C>() == Some(self)
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// A registry entry.
pub trait ControllerKind: Send + Sync {
    fn name(&self) -> &'static str;
    fn title(&self) -> &'static str;
    fn summary(&self) -> &'static str;
    /// The section's default values as a YAML flow mapping, `""` for none.
    fn defaults(&self) -> &'static str;
    /// Reads and validates this law's section `prefix` (its name) of `node`'s parameters.
    fn read(&self, set: &ParameterSet, node: &str) -> Result<Arc<dyn LawConfig>, ConfigError>;
}

/// The registry entry of a [`ControllerSpec`]: `static MINE: Kind<MyConfig> = Kind::new();`.
pub struct Kind<C>(PhantomData<fn() -> C>);

impl<C> Kind<C> {
    pub const fn new() -> Self {
        Kind(PhantomData)
    }
}

impl<C> Default for Kind<C> {
    fn default() -> Self {
        Self::new()
    }
}

impl<C: ControllerSpec> ControllerKind for Kind<C> {
    fn name(&self) -> &'static str {
        C::NAME
    }
    fn title(&self) -> &'static str {
        C::TITLE
    }
    fn summary(&self) -> &'static str {
        C::SUMMARY
    }
    fn defaults(&self) -> &'static str {
        C::DEFAULTS
    }
    fn read(&self, set: &ParameterSet, node: &str) -> Result<Arc<dyn LawConfig>, ConfigError> {
        Ok(Arc::new(set.read::<C>(node, C::NAME)?))
    }
}

static PD: Kind<crate::pd::PdConfig> = Kind::new();
static LQR: Kind<crate::lqr::LqrConfig> = Kind::new();
static SMC: Kind<crate::smc::SmcConfig> = Kind::new();
static FLC: Kind<crate::flc::FlcConfig> = Kind::new();
static MPC: Kind<crate::mpc::MpcConfig> = Kind::new();

/// The controllers that ship with balancebot: the paper's four, then the constrained MPC.
/// Adding one here (and its file) is all it takes to add a built-in controller.
pub static BUILTIN: [&dyn ControllerKind; 5] = [&PD, &LQR, &SMC, &FLC, &MPC];

/// Controllers registered at run time by a binary of its own ([`register`]).
static EXTRA: RwLock<Vec<&'static dyn ControllerKind>> = RwLock::new(Vec::new());

/// Adds `kind` to the registry. Call it before reading a configuration; a name that is taken
/// or not of the form `[a-z][a-z0-9-]*` is refused.
pub fn register(kind: &'static dyn ControllerKind) -> Result<(), String> {
    let name = kind.name();
    let well_formed = name.starts_with(|c: char| c.is_ascii_lowercase())
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-');
    if !well_formed {
        return Err(format!(
            "controller name '{name}': use lower-case letters, digits and '-', starting with a letter"
        ));
    }
    if crate::config::COMMON_KEYS.contains(&name) {
        return Err(format!(
            "controller name '{name}' is a key of the controller section itself"
        ));
    }
    let mut extra = EXTRA.write().unwrap_or_else(|p| p.into_inner());
    if BUILTIN.iter().chain(extra.iter()).any(|k| k.name() == name) {
        return Err(format!("a controller named '{name}' is already registered"));
    }
    extra.push(kind);
    Ok(())
}

/// Every registered controller, built-in first, in registration order.
pub fn kinds() -> Vec<&'static dyn ControllerKind> {
    let extra = EXTRA.read().unwrap_or_else(|p| p.into_inner());
    BUILTIN
        .iter()
        .copied()
        .chain(extra.iter().copied())
        .collect()
}

/// Every registered strategy, in [`kinds`] order.
pub fn strategies() -> Vec<Strategy> {
    kinds().iter().map(|k| Strategy(k.name())).collect()
}

/// The registered strategy called `name`.
pub fn strategy(name: &str) -> Option<Strategy> {
    kinds()
        .iter()
        .find(|k| k.name() == name)
        .map(|k| Strategy(k.name()))
}

/// The registry entry of `strategy`.
pub fn kind(strategy: Strategy) -> Option<&'static dyn ControllerKind> {
    kinds().into_iter().find(|k| k.name() == strategy.0)
}

/// `pd, lqr, smc, flc, mpc, …` for messages.
pub fn names() -> String {
    strategies()
        .iter()
        .map(|s| s.name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// A parameter file holding the defaults of every registered controller that has some, for
/// `node` (`None` when none has): load it before any other file, so that a controller
/// registered by a binary of its own is configured even when no file names it (and serves its
/// keys as ROS 2 parameters).
pub fn defaults_file(node: &str) -> Option<String> {
    let sections: Vec<String> = kinds()
        .iter()
        .filter(|k| !k.defaults().is_empty())
        .map(|k| format!("    {}: {}\n", k.name(), k.defaults()))
        .collect();
    (!sections.is_empty()).then(|| format!("{node}:\n  ros__parameters:\n{}", sections.concat()))
}

//! What one run is configured by: the parameter set the command line assembled (robot, preset,
//! scenario, files, `--param`), plus the run's own overrides of real parameter-file keys
//! (`plant_sim.robot.pendulum_mass_kg`, `controller.lqr.r`, `disturbance.amplitude`,
//! `plant_sim.input_delay_s`, `lab.sensor.tilt_bias_rad`, …), applied with [`ParameterSet::set_override`] and read back
//! through the crates' typed, validated sections: a key is valid here exactly when a parameter
//! file may set it, and a bad one gets the parameter files' one-line error.
//!
//! # The `lab` section: what only the in-process loop has
//! ```yaml
//! lab:
//!   ros__parameters:
//!     sensor:                           # what the controller reads: the true state plus bias and noise
//!       tilt_bias_rad: 0.002
//!       tilt_noise_std_rad: 0.0005      # white, Gaussian, a new value every control period
//!       tilt_rate_bias_rad_s: 0.01
//!       tilt_rate_noise_std_rad_s: 0.005
//!       seed: 0                         # the noise's generator (with the run's sample index)
//! ```
//! The nodes over DDS have none of these (a robot has its own); runs that set them are
//! replayed in-process (`balancebot sim --run-of`). A control delay is `plant_sim.input_delay_s`.
//!
//! # The design model
//! Every controller is designed on the **nominal** plant, the configuration before the run's
//! overrides (linearised at upright, as `balancebot sim` does), and then controls the run's
//! plant: a controller does not know that this robot's body is 12 % heavier. (The controller
//! node does the same with its `run.design_model`.)

use controller::config::ControllerConfig;
use disturbance::DisturbanceConfig;
use params::{ConfigError, ParamError, ParameterSet, Validate};
use plant_sim::linearize::{LinearModel, linearize_upright};
use plant_sim::params::PlantConfig;
use serde::Deserialize;

pub const PLANT_NODE: &str = "plant_sim";
pub const CONTROLLER_NODE: &str = "controller";
pub const DISTURBANCE_NODE: &str = "disturbance";
/// The run's own section (`duration_s`, …), as `balancebot sim` reads it.
pub const RUN_NODE: &str = "balancebot";
/// The in-process loop's sensor and timing ([`LoopConfig`]).
pub const LAB_NODE: &str = "lab";
/// The nodes whose keys a run may override.
pub const NODES: [&str; 5] = [
    PLANT_NODE,
    CONTROLLER_NODE,
    DISTURBANCE_NODE,
    RUN_NODE,
    LAB_NODE,
];
/// Groups that only a node binary reads.
const NODE_RUN_GROUP: &[&str] = &["run"];

/// What the controller reads instead of the true state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    pub tilt_bias_rad: f64,
    pub tilt_noise_std_rad: f64,
    pub tilt_rate_bias_rad_s: f64,
    pub tilt_rate_noise_std_rad_s: f64,
    pub seed: u64,
}

impl SensorConfig {
    pub fn is_ideal(&self) -> bool {
        self.tilt_bias_rad == 0.0
            && self.tilt_noise_std_rad == 0.0
            && self.tilt_rate_bias_rad_s == 0.0
            && self.tilt_rate_noise_std_rad_s == 0.0
    }
}

impl Validate for SensorConfig {
    fn validate(&self) -> Result<(), ParamError> {
        params::require_finite("tilt_bias_rad", self.tilt_bias_rad)?;
        params::require_non_negative("tilt_noise_std_rad", self.tilt_noise_std_rad)?;
        params::require_finite("tilt_rate_bias_rad_s", self.tilt_rate_bias_rad_s)?;
        params::require_non_negative("tilt_rate_noise_std_rad_s", self.tilt_rate_noise_std_rad_s)
    }
}

/// The `lab` section (module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoopConfig {
    pub sensor: SensorConfig,
}

impl Validate for LoopConfig {
    fn validate(&self) -> Result<(), ParamError> {
        self.sensor.validate().map_err(|e| e.within("sensor"))
    }
}

/// The `balancebot` section's duration (its other keys are `balancebot sim`'s to check).
#[derive(Clone, Copy, Debug, Deserialize)]
struct Duration {
    duration_s: f64,
}

impl Validate for Duration {
    fn validate(&self) -> Result<(), ParamError> {
        params::require_positive("duration_s", self.duration_s)
    }
}

/// One override: `node.key:=value`.
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    pub node: String,
    pub key: String,
    pub value: f64,
}

impl Override {
    /// `node.key`.
    pub fn name(&self) -> String {
        format!("{}.{}", self.node, self.key)
    }

    /// The value as `--param` takes it: Rust's shortest round-trip form, so it reads back as
    /// the same bits (an integral value prints without a fraction, which integer keys need).
    pub fn value_text(&self) -> String {
        format_value(self.value)
    }

    /// `node.key:=value`, for `--param`.
    pub fn to_param(&self) -> String {
        format!("{}:={}", self.name(), self.value_text())
    }
}

/// `v` in Rust's shortest round-trip form.
pub fn format_value(v: f64) -> String {
    format!("{v}")
}

/// Splits `node.key` and checks that the node is one a run may override.
pub fn split_key(name: &str) -> Result<(String, String), String> {
    let (node, key) = name
        .split_once('.')
        .filter(|(n, k)| !n.is_empty() && !k.is_empty())
        .ok_or_else(|| {
            format!(
                "'{name}': expected NODE.KEY, a parameter-file key with its node first, e.g. plant_sim.robot.pendulum_mass_kg (nodes: {})",
                NODES.join(", ")
            )
        })?;
    if !NODES.contains(&node) {
        return Err(format!(
            "'{name}': unknown node '{node}'; the nodes whose keys a run may set: {}",
            NODES.join(", ")
        ));
    }
    if node == RUN_NODE && key != "duration_s" {
        return Err(format!(
            "'{name}': unknown key; of the `{RUN_NODE}` section a run may set `duration_s` only"
        ));
    }
    if node == CONTROLLER_NODE && key == "strategy" {
        return Err(format!(
            "'{name}': the controller is chosen with --controller, not varied"
        ));
    }
    Ok((node.to_string(), key.to_string()))
}

/// A configured run, ready to build.
#[derive(Clone, Debug)]
pub struct RunConfig {
    pub plant: PlantConfig,
    pub controller: ControllerConfig,
    pub disturbance: Option<DisturbanceConfig>,
    pub duration_s: f64,
    pub lab: LoopConfig,
}

/// The nominal configuration and the way to a run's.
#[derive(Clone, Debug)]
pub struct Configurator {
    /// Tells configurations apart in a worker's pool of built controllers.
    id: u64,
    base: ParameterSet,
    nominal: RunConfig,
    model: LinearModel,
}

fn read_disturbance(set: &ParameterSet) -> Result<Option<DisturbanceConfig>, ConfigError> {
    if set.has(DISTURBANCE_NODE, "") {
        Ok(Some(set.read_excluding::<DisturbanceConfig>(
            DISTURBANCE_NODE,
            "",
            NODE_RUN_GROUP,
        )?))
    } else {
        Ok(None)
    }
}

fn read_lab(set: &ParameterSet) -> Result<LoopConfig, ConfigError> {
    if set.has(LAB_NODE, "") {
        set.read(LAB_NODE, "")
    } else {
        Ok(LoopConfig::default())
    }
}

impl Configurator {
    /// From the parameter set the command line assembled (`balancebot::setup::load`'s).
    pub fn new(base: ParameterSet) -> Result<Configurator, String> {
        let e = |e: ConfigError| e.to_string();
        let plant: PlantConfig = base
            .read_excluding(PLANT_NODE, "", NODE_RUN_GROUP)
            .map_err(e)?;
        let controller =
            ControllerConfig::read(&base, CONTROLLER_NODE, NODE_RUN_GROUP).map_err(e)?;
        let disturbance = read_disturbance(&base).map_err(e)?;
        let duration: Duration = read_duration(&base).map_err(e)?;
        let lab = read_lab(&base).map_err(e)?;
        let built = plant
            .build_plant()
            .map_err(|err| format!("plant_sim: {err}"))?;
        let model = linearize_upright(built.as_ref());
        static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        Ok(Configurator {
            id: NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
            base,
            nominal: RunConfig {
                plant,
                controller,
                disturbance,
                duration_s: duration.duration_s,
                lab,
            },
            model,
        })
    }

    pub fn id(&self) -> u64 {
        self.id
    }

    pub fn nominal(&self) -> &RunConfig {
        &self.nominal
    }

    /// The design model of every controller (the nominal plant at upright).
    pub fn design_model(&self) -> &LinearModel {
        &self.model
    }

    pub fn base(&self) -> &ParameterSet {
        &self.base
    }

    /// The configuration of a run with `overrides` (none: the nominal one).
    pub fn configure(&self, overrides: &[Override]) -> Result<RunConfig, String> {
        if overrides.is_empty() {
            return Ok(self.nominal.clone());
        }
        let mut set = self.base.clone();
        for o in overrides {
            set.set_override(&o.node, &o.key, &o.value_text())
                .map_err(|e| e.to_string())?;
        }
        let touched = |node: &str| overrides.iter().any(|o| o.node == node);
        let e = |e: ConfigError| e.to_string();
        let mut run = self.nominal.clone();
        if touched(PLANT_NODE) {
            run.plant = set
                .read_excluding(PLANT_NODE, "", NODE_RUN_GROUP)
                .map_err(e)?;
            run.plant
                .validate()
                .map_err(|err| format!("plant_sim: {err}"))?;
        }
        if touched(CONTROLLER_NODE) {
            run.controller =
                ControllerConfig::read(&set, CONTROLLER_NODE, NODE_RUN_GROUP).map_err(e)?;
        }
        if touched(DISTURBANCE_NODE) {
            run.disturbance = read_disturbance(&set).map_err(e)?;
        }
        if touched(RUN_NODE) {
            run.duration_s = read_duration(&set).map_err(e)?.duration_s;
        }
        if touched(LAB_NODE) {
            run.lab = read_lab(&set).map_err(e)?;
        }
        Ok(run)
    }

    /// Checks that `name` is a key a run may set, by setting it to `value` and reading its
    /// section back: an unknown key gets the parameter files' error, which lists the valid ones.
    pub fn check_key(&self, name: &str, value: f64) -> Result<Override, String> {
        let (node, key) = split_key(name)?;
        let o = Override { node, key, value };
        self.configure(std::slice::from_ref(&o))?;
        Ok(o)
    }

    /// The nominal value of `name` (`None` when no file sets it or it is not a number).
    pub fn nominal_value(&self, name: &str) -> Option<f64> {
        let (node, key) = name.split_once('.')?;
        let text = self.base.to_params_file(node);
        let root: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).ok()?;
        let mut value = root.as_mapping()?.values().next()?.get("ros__parameters")?;
        for part in key.split('.') {
            value = value.get(part)?;
        }
        value.as_f64()
    }
}

fn read_duration(set: &ParameterSet) -> Result<Duration, ConfigError> {
    // only `duration_s`: the section's other keys (description, tuning) are `sim`'s
    let keys = set.keys(RUN_NODE);
    let others: Vec<&str> = keys
        .iter()
        .map(|k| k.split('.').next().unwrap_or(k))
        .filter(|k| *k != "duration_s")
        .collect();
    set.read_excluding(RUN_NODE, "", &others)
}

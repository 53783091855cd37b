//! Assembles a run's configuration from the built-in parameter files, the user's files and
//! `--param` overrides, in ROS 2's order: later files and overrides win, key by key.

use controller::config::ControllerConfig;
use disturbance::DisturbanceConfig;
use params::{ConfigError, ParamError, ParameterSet, Validate};
use plant_sim::params::{PlantConfig, PlantModel};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Node names of the sections in the parameter files.
pub const PLANT_NODE: &str = balancebot_msgs::topics::PLANT_SIM_NODE;
pub const CONTROLLER_NODE: &str = balancebot_msgs::topics::CONTROLLER_NODE;
pub const DISTURBANCE_NODE: &str = balancebot_msgs::topics::DISTURBANCE_NODE;
/// The run itself (duration, name): read by `balancebot sim` and the launcher.
pub const RUN_NODE: &str = "balancebot";
/// The group of keys that only a node binary reads (`run.time_mode`, …): the in-process runner
/// leaves it out.
pub const NODE_RUN_GROUP: &[&str] = &["run"];

/// The parameter files shipped in `config/`, compiled into the binary (the `balancebot_config`
/// crate), so the CLI works from any directory.
pub use balancebot_config::{BuiltinFile, PRESETS, ROBOT, SCENARIOS};

/// The preset meant for a plant model.
pub fn default_preset(model: PlantModel) -> &'static str {
    match model {
        PlantModel::PaperLinear => "paper",
        PlantModel::Nonlinear => "nonlinear-12v",
    }
}

/// The `balancebot` section: what the run itself needs.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Simulated duration, seconds.
    pub duration_s: f64,
    /// A line saying what the scenario is.
    #[serde(default)]
    pub description: String,
    /// How the preset's values were chosen, per controller (`pd`, `lqr`, …): a preset says it,
    /// the comparison report prints it.
    #[serde(default)]
    pub tuning: std::collections::BTreeMap<String, String>,
}

/// Longest simulated run, s (11.6 days): with [`MAX_CONTROL_PERIODS`] and
/// [`MAX_INTEGRATION_STEPS`] it bounds the time a run takes.
pub const MAX_DURATION_S: f64 = 1e6;

/// Most control periods in one run: 10⁵ s at 1 kHz, about 1.5 minutes in-process (1000 s took
/// 0.86 s: `/usr/bin/time balancebot sim --controller lqr -p balancebot.duration_s:=1000`).
pub const MAX_CONTROL_PERIODS: f64 = 1e8;

/// Most RK4 steps of the plant in one run: 10⁵ s at the default 1 ms step, about a minute of
/// computing (an open-loop table of 5·10⁸ steps took 258 s).
pub const MAX_INTEGRATION_STEPS: f64 = 1e8;

impl Validate for RunConfig {
    fn validate(&self) -> Result<(), ParamError> {
        params::require_finite("duration_s", self.duration_s)?;
        if !(self.duration_s > 0.0 && self.duration_s <= MAX_DURATION_S) {
            return Err(ParamError::new(
                "duration_s",
                format!(
                    "must be within (0, {}] s (got {})",
                    params::number(MAX_DURATION_S),
                    params::number(self.duration_s)
                ),
            ));
        }
        Ok(())
    }
}

/// The checks that span sections: a control period no shorter than the plant's smallest
/// integration step, a run of at most [`MAX_CONTROL_PERIODS`] periods and
/// [`MAX_INTEGRATION_STEPS`] RK4 steps, and a controller limit that agrees with the motor's
/// when the plant clips it. Errors name the key, its value and the allowed range.
fn check_across_sections(
    set: &ParameterSet,
    plant: &PlantConfig,
    controller: &ControllerConfig,
    run: &RunConfig,
) -> Result<(), ConfigError> {
    use params::number;
    use plant_sim::params::MIN_INTEGRATION_STEP_S;
    let period = controller.control_period_s;
    if period < MIN_INTEGRATION_STEP_S {
        return Err(set.refuse(
            CONTROLLER_NODE,
            "control_period_s",
            &format!(
                "must be ≥ {} s, the plant's smallest integration step (got {})",
                number(MIN_INTEGRATION_STEP_S),
                number(period)
            ),
        ));
    }
    let periods = (run.duration_s / period).round();
    if periods > MAX_CONTROL_PERIODS {
        return Err(set.refuse(
            RUN_NODE,
            "duration_s",
            &format!(
                "{} s at controller.control_period_s = {} s is {} control periods; at most {} are run (duration_s within (0, {}] s at this period)",
                number(run.duration_s),
                number(period),
                number(periods),
                number(MAX_CONTROL_PERIODS),
                number(rounded(MAX_CONTROL_PERIODS * period))
            ),
        ));
    }
    let step = plant.integration_step_s;
    let steps = periods * (period / step - 1e-9).ceil().max(1.0);
    if steps > MAX_INTEGRATION_STEPS {
        return Err(set.refuse(
            RUN_NODE,
            "duration_s",
            &format!(
                "{} s at plant_sim.integration_step_s = {} s is {} integration steps; at most {} are run (duration_s within (0, {}] s at this step)",
                number(run.duration_s),
                number(step),
                number(steps),
                number(MAX_INTEGRATION_STEPS),
                number(rounded(MAX_INTEGRATION_STEPS * step.min(period)))
            ),
        ));
    }
    if let Some(motor_v) = plant.voltage_limit() {
        let limit = controller.voltage_limit_v;
        if !(limit > 0.0 && limit <= motor_v) {
            return Err(set.refuse(
                CONTROLLER_NODE,
                "voltage_limit_v",
                &format!(
                    "must be within (0, {}] V, the motor's limit (plant_sim.voltage_limit_v with voltage_saturation on; 0 would mean no limit) (got {})",
                    number(motor_v),
                    number(limit)
                ),
            ));
        }
    }
    Ok(())
}

/// `x` to ten significant digits, so that a product such as 10⁸ · 10⁻⁵ shows as 1000.
fn rounded(x: f64) -> f64 {
    format!("{x:.9e}").parse().unwrap_or(x)
}

/// Checks an open-loop input table against the run limits: at most [`MAX_DURATION_S`] long and
/// [`MAX_INTEGRATION_STEPS`] RK4 steps of `setup`'s plant. `origin` names the table.
pub fn check_input_table(setup: &Setup, rows: &[(f64, f64)], origin: &str) -> Result<(), String> {
    use params::number;
    let (Some(first), Some(last)) = (rows.first(), rows.last()) else {
        return Ok(());
    };
    let span = last.0 - first.0;
    if span > MAX_DURATION_S {
        return Err(format!(
            "{origin}: `t` spans {} s; at most {} s are run",
            number(span),
            number(MAX_DURATION_S)
        ));
    }
    let step = setup.plant.integration_step_s;
    let steps: f64 = rows
        .windows(2)
        .map(|w| ((w[1].0 - w[0].0) / step - 1e-9).ceil().max(1.0))
        .sum();
    if steps > MAX_INTEGRATION_STEPS {
        return Err(format!(
            "{origin}: the table is {} integration steps of plant_sim.integration_step_s = {} s; at most {} are run",
            number(steps),
            number(step),
            number(MAX_INTEGRATION_STEPS)
        ));
    }
    Ok(())
}

/// Everything a run needs, parsed and validated.
#[derive(Clone, Debug)]
pub struct Setup {
    pub preset: String,
    pub scenario: String,
    pub parameters: ParameterSet,
    pub plant: PlantConfig,
    pub controller: ControllerConfig,
    pub disturbance: Option<DisturbanceConfig>,
    pub run: RunConfig,
}

/// What the user chose on the command line.
#[derive(Clone, Debug, Default)]
pub struct Choices {
    /// `--plant`; picks the preset meant for it unless `preset` is given.
    pub plant: Option<PlantModel>,
    /// `--preset NAME|FILE`.
    pub preset: Option<String>,
    /// `--scenario NAME|FILE`.
    pub scenario: Option<String>,
    /// `--params-file FILE`, in order.
    pub params_files: Vec<PathBuf>,
    /// `--param NODE.KEY:=VALUE`, in order.
    pub overrides: Vec<String>,
}

fn load_named(
    set: &mut ParameterSet,
    what: &str,
    name: &str,
    table: &[BuiltinFile],
) -> Result<String, ConfigError> {
    if let Some(file) = table.iter().find(|f| f.name == name) {
        set.load_str(file.text, &format!("{} (built in)", file.path))?;
        return Ok(file.name.to_string());
    }
    let path = Path::new(name);
    if path.exists() {
        set.load_file(path)?;
        return Ok(name.to_string());
    }
    let known: Vec<&str> = table.iter().map(|f| f.name).collect();
    Err(ConfigError::new(format!(
        "unknown {what} '{name}': not a built-in {what} ({}) nor an existing file",
        known.join(", ")
    )))
}

/// Splits `NODE.KEY:=VALUE` (ROS 2's `-p KEY:=VALUE`, with the node named first).
fn parse_override(text: &str) -> Result<(&str, &str, &str), ConfigError> {
    let bad = || {
        ConfigError::new(format!(
            "--param '{text}': expected NODE.KEY:=VALUE, e.g. controller.pd.kp:=3.0"
        ))
    };
    let (path, value) = text.split_once(":=").ok_or_else(bad)?;
    let (node, key) = path.split_once('.').ok_or_else(bad)?;
    if node.is_empty() || key.is_empty() {
        return Err(bad());
    }
    Ok((node, key, value))
}

/// Loads and validates the configuration for `choices`.
pub fn load(choices: &Choices) -> Result<Setup, ConfigError> {
    let mut set = ParameterSet::new();
    if let Some(defaults) = controller::registry::defaults_file(CONTROLLER_NODE) {
        set.load_str(&defaults, "the registered controllers' defaults")?;
    }
    set.load_str(ROBOT.text, &format!("{} (built in)", ROBOT.path))?;
    let preset_name = match (&choices.preset, choices.plant) {
        (Some(p), _) => p.clone(),
        (None, Some(model)) => default_preset(model).to_string(),
        (None, None) => default_preset(PlantModel::Nonlinear).to_string(),
    };
    let preset = load_named(&mut set, "preset", &preset_name, PRESETS)?;
    let scenario_name = choices
        .scenario
        .clone()
        .unwrap_or_else(|| "paper-impulse".to_string());
    let scenario = load_named(&mut set, "scenario", &scenario_name, SCENARIOS)?;
    for file in &choices.params_files {
        set.load_file(file)?;
    }
    if let Some(model) = choices.plant {
        set.set_override(PLANT_NODE, "model", model_name(model))?;
    }
    for text in &choices.overrides {
        let (node, key, value) = parse_override(text)?;
        set.set_override(node, key, value)?;
    }
    let plant: PlantConfig = set.read_excluding(PLANT_NODE, "", NODE_RUN_GROUP)?;
    let controller = ControllerConfig::read(&set, CONTROLLER_NODE, NODE_RUN_GROUP)?;
    let disturbance = if set.has(DISTURBANCE_NODE, "") {
        Some(set.read_excluding::<DisturbanceConfig>(DISTURBANCE_NODE, "", NODE_RUN_GROUP)?)
    } else {
        None
    };
    let run: RunConfig = set.read(RUN_NODE, "")?;
    check_across_sections(&set, &plant, &controller, &run)?;
    Ok(Setup {
        preset,
        scenario,
        parameters: set,
        plant,
        controller,
        disturbance,
        run,
    })
}

/// The parameter-file spelling of a plant model.
pub fn model_name(model: PlantModel) -> &'static str {
    match model {
        PlantModel::Nonlinear => "nonlinear",
        PlantModel::PaperLinear => "paper-linear",
    }
}

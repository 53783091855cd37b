//! `balancebot tune`: one derivative-free optimiser for every controller, over each one's own
//! parameters ([`space`]), minimising the same cost ([`cost`]) under the same constraints, so
//! that a comparison puts every controller at its best.
//!
//! A candidate is **feasible** when, on every scenario of the cost (nominal plant):
//! - the closed loop is stable on the linearisation (the design model), and its delay margin
//!   ([`crate::margins`]) is at least the minimum asked for;
//! - the robot never falls (|θ| stays within the safety limit);
//! - the voltage never saturates (`--saturation forbid`, the default), or its time at the limit
//!   is added to the cost with a weight (`--saturation penalise:W`).
//!
//! Infeasible candidates rank below every feasible one (by how far they miss), and only
//! feasible ones are kept: the preset written is the best feasible candidate found, re-checked
//! from the written file before it is kept, so the tuner never writes a preset that violates a
//! constraint. With `--robust N` the cost of a candidate is the mean (or a quantile) of its cost
//! over `N` Monte Carlo draws of the plant and the push ([`draws`]) instead of the nominal cost;
//! the constraints stay those of the nominal plant (a fall in a draw shows in its cost: a fallen
//! run's ITAE is orders of magnitude above an upright one's).
//!
//! Runs are in-process ([`crate::scenario::execute`], the runner `sim` uses) on every core; the
//! result depends on the seed only, not on the thread count.

pub mod cost;
pub mod draws;
pub mod optimiser;
pub mod report;
pub mod space;

use crate::margins::law;
use crate::setup::{self, Choices, Setup};
use crate::{runner, scenario};
use controller::Strategy;
use controller::config::ControllerConfig;
use controller::supervisor::Supervisor;
use controller::switching::SwitchingController;
use cost::Cost;
use optimiser::{Ending, Method};
use plant_sim::linearize::LinearModel;
use plant_sim::simulator::Simulator;
use space::Space;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What a saturated voltage costs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Saturation {
    /// Any time at the limit makes a candidate infeasible.
    Forbid,
    /// Each second at the limit adds this much to the cost.
    Penalise(f64),
}

impl Saturation {
    pub fn parse(text: &str) -> Result<Saturation, String> {
        if text == "forbid" {
            return Ok(Saturation::Forbid);
        }
        let weight = text
            .strip_prefix("penalise:")
            .and_then(|w| w.parse::<f64>().ok())
            .filter(|w| w.is_finite() && *w >= 0.0)
            .ok_or_else(|| {
                format!(
                    "--saturation '{text}': expected `forbid` or `penalise:W` with a weight W ≥ 0"
                )
            })?;
        Ok(Saturation::Penalise(weight))
    }

    fn describe(self) -> String {
        match self {
            Saturation::Forbid => "|V| never reaches the limit".into(),
            Saturation::Penalise(w) => format!(
                "time at the voltage limit penalised ({} per second)",
                crate::format::trim(w)
            ),
        }
    }
}

/// Mean or a quantile over the draws.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Statistic {
    Mean,
    Quantile(f64),
}

impl Statistic {
    pub fn parse(text: &str) -> Result<Statistic, String> {
        if text == "mean" {
            return Ok(Statistic::Mean);
        }
        text.strip_prefix('q')
            .and_then(|q| q.parse::<f64>().ok())
            .filter(|q| (0.0..=1.0).contains(q))
            .map(Statistic::Quantile)
            .ok_or_else(|| {
                format!(
                    "--robust-statistic '{text}': expected `mean` or `qP` with 0 ≤ P ≤ 1, e.g. q0.9"
                )
            })
    }

    fn of(self, values: &mut [f64]) -> f64 {
        match self {
            Statistic::Mean => values.iter().sum::<f64>() / values.len().max(1) as f64,
            Statistic::Quantile(q) => {
                values.sort_by(f64::total_cmp);
                // linear interpolation between order statistics (numpy's default)
                let at = q * (values.len() - 1) as f64;
                let (i, f) = (at.floor() as usize, at - at.floor());
                let next = values[(i + 1).min(values.len() - 1)];
                values[i] + f * (next - values[i])
            }
        }
    }

    pub fn describe(self) -> String {
        match self {
            Statistic::Mean => "mean".into(),
            Statistic::Quantile(q) => format!("{} quantile", crate::format::trim(q)),
        }
    }
}

/// `--robust N`.
#[derive(Clone, Debug, PartialEq)]
pub struct Robust {
    pub runs: usize,
    pub uncertainty: draws::Uncertainty,
    pub statistic: Statistic,
}

/// What `balancebot tune` was asked to do.
#[derive(Clone, Debug)]
pub struct TuneOptions {
    pub strategies: Vec<Strategy>,
    pub cost: Cost,
    /// `(scenario, weight)`, at least one.
    pub scenarios: Vec<(String, f64)>,
    pub min_delay_margin_s: f64,
    pub saturation: Saturation,
    pub method: Method,
    /// Cost evaluations per controller, at most.
    pub budget: usize,
    pub seed: u64,
    pub robust: Option<Robust>,
    /// Worker threads (the result does not depend on it).
    pub threads: usize,
    pub progress: bool,
}

/// One run a candidate is measured on: a plant, a push, a duration, and the controller
/// configuration the candidate's values are applied to.
struct Plan {
    plant: plant_sim::params::PlantConfig,
    disturbance: Option<disturbance::Disturbance>,
    onset_s: f64,
    duration_s: f64,
    controller: ControllerConfig,
}

impl Plan {
    fn of(setup: &Setup) -> Result<Plan, String> {
        let (disturbance, onset_s) = scenario::disturbance(setup)?;
        Ok(Plan {
            plant: setup.plant,
            disturbance,
            onset_s,
            duration_s: setup.run.duration_s,
            controller: setup.controller.clone(),
        })
    }

    /// Time from the onset to the end (a settling time that is not there).
    fn window_s(&self) -> f64 {
        (self.duration_s - self.onset_s).max(0.0)
    }
}

/// One scenario of the cost.
struct Case {
    weight: f64,
    setup: Setup,
    nominal: Plan,
    /// The Monte Carlo draws (robust tuning): the plant and push of each, the controller
    /// still designed on the nominal model, as a controller built for Table 1 would be.
    draws: Vec<Plan>,
}

/// Why a candidate is infeasible.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Violations {
    /// The controller could not be built (e.g. no Riccati solution).
    pub not_built: bool,
    /// Closed loop unstable on the linearisation.
    pub unstable: bool,
    /// Delay margin below the minimum by this much, s.
    pub delay_margin_short_s: f64,
    /// Scenarios in which the robot fell.
    pub falls: usize,
    /// Time at the voltage limit, s (with `--saturation forbid`).
    pub saturated_s: f64,
}

impl Violations {
    pub fn any(&self) -> bool {
        self.not_built
            || self.unstable
            || self.delay_margin_short_s > 0.0
            || self.falls > 0
            || self.saturated_s > 0.0
    }

    /// How far from feasible (0 when feasible), for ranking the infeasible.
    fn measure(&self, min_delay_margin_s: f64) -> f64 {
        let mut m = 0.0;
        if self.not_built {
            m += 100.0;
        }
        if self.unstable {
            m += 10.0;
        }
        if min_delay_margin_s > 0.0 {
            m += self.delay_margin_short_s / min_delay_margin_s;
        }
        m + self.falls as f64 + self.saturated_s
    }
}

/// The bumpless transfer's time constant, as `scenario::execute` has it (it only acts after
/// a safety cutoff ends).
const BUMPLESS_TIME_CONSTANT_S: f64 = 0.1;

/// The objective value of every infeasible candidate starts here.
pub const INFEASIBLE: f64 = 1e9;

/// A candidate, evaluated.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// The cost (with `--robust`: the statistic over the draws); `NaN` when not run.
    pub cost: f64,
    /// The nominal cost (equal to `cost` without `--robust`).
    pub nominal_cost: f64,
    pub violations: Violations,
    /// Delay margin of the tuned loop, s (0 when unstable).
    pub delay_margin_s: f64,
    /// With `--robust`: the share of draws that stayed up.
    pub survival: Option<f64>,
}

impl Evaluation {
    pub fn feasible(&self) -> bool {
        !self.violations.any() && self.cost.is_finite()
    }

    /// What the optimiser minimises.
    fn objective(&self, min_delay_margin_s: f64) -> f64 {
        if self.feasible() {
            self.cost
        } else {
            INFEASIBLE * (1.0 + self.violations.measure(min_delay_margin_s))
        }
    }
}

/// One point of the convergence history.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// 1-based evaluation count.
    pub evaluation: usize,
    pub feasible: bool,
    pub cost: f64,
    /// Best feasible cost so far.
    pub best: f64,
}

/// How often each constraint was violated over a controller's evaluations.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Activity {
    pub not_built: usize,
    pub unstable: usize,
    pub delay_margin: usize,
    pub falls: usize,
    pub saturation: usize,
}

/// The tuning of one controller.
#[derive(Clone, Debug)]
pub struct Tuned {
    pub strategy: Strategy,
    pub space: Space,
    pub start_values: Vec<f64>,
    pub start: Evaluation,
    pub best_values: Vec<f64>,
    pub best: Evaluation,
    pub evaluations: usize,
    pub wall_time: Duration,
    pub ending: Ending,
    pub history: Vec<Step>,
    pub activity: Activity,
    /// The tuned controller configuration (of the first scenario's setup).
    pub config: ControllerConfig,
}

/// A finished (or interrupted) tuning.
#[derive(Clone, Debug)]
pub struct Tuning {
    pub tuned: Vec<Tuned>,
    /// A stop signal ended it early (the best so far is kept).
    pub interrupted: bool,
}

/// Loads the cases: the base configuration (`choices`) with each scenario, and the draws.
fn cases(choices: &Choices, options: &TuneOptions) -> Result<Vec<Case>, String> {
    let mut out = Vec::new();
    for (scenario, weight) in &options.scenarios {
        let mut c = choices.clone();
        c.scenario = Some(scenario.clone());
        let setup = setup::load(&c).map_err(|e| e.to_string())?;
        let mut draws = Vec::new();
        if let Some(robust) = &options.robust {
            for i in 0..robust.runs {
                let mut d = c.clone();
                d.overrides.extend(robust.uncertainty.draw(
                    options.seed,
                    i as u64,
                    &setup.parameters,
                )?);
                let drawn = setup::load(&d)
                    .map_err(|e| format!("{} draw {i}: {e}", robust.uncertainty.origin))?;
                draws.push(Plan::of(&drawn)?);
            }
        }
        out.push(Case {
            weight: *weight,
            nominal: Plan::of(&setup)?,
            setup,
            draws,
        });
    }
    Ok(out)
}

/// Evaluates one candidate configuration of `strategy`.
fn evaluate(
    strategy: Strategy,
    space: &Space,
    values: &[f64],
    cases: &[Case],
    model: &LinearModel,
    options: &TuneOptions,
) -> Evaluation {
    let mut violations = Violations::default();
    let failed = |violations: Violations, delay: f64| Evaluation {
        cost: f64::NAN,
        nominal_cost: f64::NAN,
        violations,
        delay_margin_s: delay,
        survival: None,
    };
    let config = space.apply(&cases[0].setup.controller, model, values);
    // the linearisation first: cheap, and an unstable loop needs no run
    let margins = match law::linear_law(&config, strategy, model) {
        Ok(law) => law.loop_system(model).margins(),
        Err(_) => {
            violations.not_built = true;
            return failed(violations, 0.0);
        }
    };
    let delay = margins.delay_margin_or_zero();
    if !margins.closed_loop_stable {
        violations.unstable = true;
        return failed(violations, 0.0);
    }
    if delay < options.min_delay_margin_s {
        violations.delay_margin_short_s = options.min_delay_margin_s - delay;
        return failed(violations, delay);
    }
    let run_cost = |plan: &Plan| -> Result<(f64, bool, f64), ()> {
        let config = space.apply(&plan.controller, model, values);
        let period_s = config.control_period_s;
        let limit = config.safety.fall_tilt_limit_rad;
        // the loop `sim` runs (scenario::execute), on prebuilt parts
        let switching =
            SwitchingController::for_strategy(config, strategy, *model, BUMPLESS_TIME_CONSTANT_S)
                .map_err(|_| ())?;
        let mut supervisor = Supervisor::new(switching);
        let mut simulator = Simulator::from_config(&plan.plant).map_err(|_| ())?;
        let trajectory = runner::run_closed_loop(
            &mut simulator,
            &mut supervisor,
            plan.disturbance.as_ref(),
            period_s,
            plan.duration_s,
        );
        let metrics = scenario::measure(&trajectory, plan.onset_s, plan.plant.voltage_limit())
            .map_err(|_| ())?;
        let fell = trajectory
            .samples
            .iter()
            .any(|s| s.state.tilt_rad.abs() > limit || s.state.tilt_rad.is_nan());
        let saturated = metrics.voltage.saturated_time_s;
        let mut cost = options.cost.of(&metrics, plan.window_s());
        if let Saturation::Penalise(w) = options.saturation {
            cost += w * saturated;
        }
        Ok((cost, fell, saturated))
    };
    let mut nominal = 0.0;
    let mut robust_cost = 0.0;
    let mut upright = 0usize;
    let mut drawn = 0usize;
    for case in cases {
        let Ok((cost, fell, saturated)) = run_cost(&case.nominal) else {
            violations.not_built = true;
            return failed(violations, delay);
        };
        if fell {
            violations.falls += 1;
        }
        if options.saturation == Saturation::Forbid {
            violations.saturated_s += saturated;
        }
        nominal += case.weight * cost;
        if let Some(robust) = &options.robust {
            let mut costs = Vec::with_capacity(case.draws.len());
            for d in &case.draws {
                let Ok((cost, fell, _)) = run_cost(d) else {
                    violations.not_built = true;
                    return failed(violations, delay);
                };
                drawn += 1;
                upright += usize::from(!fell);
                costs.push(cost);
            }
            robust_cost += case.weight * robust.statistic.of(&mut costs);
        }
    }
    let (cost, survival) = match options.robust {
        Some(_) => (robust_cost, Some(upright as f64 / drawn.max(1) as f64)),
        None => (nominal, None),
    };
    Evaluation {
        cost,
        nominal_cost: nominal,
        violations,
        delay_margin_s: delay,
        survival,
    }
}

/// Evaluates `points` (of the unit box) on `threads` threads, in order.
fn evaluate_batch(
    strategy: Strategy,
    space: &Space,
    points: &[Vec<f64>],
    cases: &[Case],
    model: &LinearModel,
    options: &TuneOptions,
) -> Vec<Evaluation> {
    let threads = options.threads.max(1).min(points.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut slots: Vec<Option<Evaluation>> = vec![None; points.len()];
    let results = std::sync::Mutex::new(&mut slots);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if i >= points.len() {
                        break;
                    }
                    let values = space.values_at(&points[i]);
                    let e = evaluate(strategy, space, &values, cases, model, options);
                    results.lock().unwrap_or_else(|p| p.into_inner())[i] = Some(e);
                }
            });
        }
    });
    slots
        .into_iter()
        .map(|e| e.expect("every point was evaluated"))
        .collect()
}

/// A progress bar over every controller's budget.
fn progress_bar(enabled: bool, total: usize) -> indicatif::ProgressBar {
    use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
    use std::io::IsTerminal as _;
    let bar = ProgressBar::with_draw_target(
        Some(total as u64),
        if enabled && std::io::stderr().is_terminal() {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    let style = ProgressStyle::with_template(
        "{spinner} tune [{elapsed}<{eta}] {bar:24} {pos}/{len} evaluations {msg}",
    )
    .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    if !bar.is_hidden() {
        bar.enable_steady_tick(Duration::from_millis(120));
    }
    bar
}

/// Tunes every controller of `options` on the configuration `choices` (its scenario is
/// replaced by each of `options.scenarios`). A stop signal (when [`crate::interrupt`] is
/// installed) ends the search with the best so far.
pub fn tune(choices: &Choices, options: &TuneOptions) -> Result<Tuning, String> {
    if options.scenarios.is_empty() {
        return Err("no scenario to tune on".into());
    }
    if options.budget < 1 {
        return Err("--evaluations must be ≥ 1".into());
    }
    let spaces: Vec<Space> = options
        .strategies
        .iter()
        .map(|&s| {
            space::space(s).ok_or_else(|| {
                format!(
                    "controller `{s}` has no tunable parameters the tuner knows (tunable: pd, lqr, smc, flc, mpc)"
                )
            })
        })
        .collect::<Result<_, _>>()?;
    for space in &spaces {
        let first = options.method.first_batch(space.parameters.len());
        if options.budget < first {
            return Err(format!(
                "--evaluations {}: {} needs at least {first} for `{}` (its first batch over {} parameters); a smaller budget would evaluate nothing and write the start",
                options.budget,
                options.method.name(),
                space.strategy,
                space.parameters.len()
            ));
        }
    }
    let cases = cases(choices, options)?;
    let model = crate::model::linear_model(&cases[0].setup)?;
    let bar = progress_bar(options.progress, options.budget * spaces.len());
    let mut tuned = Vec::new();
    let mut interrupted = false;
    for space in spaces {
        let strategy = space.strategy;
        let started = Instant::now();
        let base = &cases[0].setup.controller;
        let start_values = space.values_of(base, &model);
        // the start as the preset gives it (not moved into the bounds): it must be feasible
        let start = evaluate(strategy, &space, &start_values, &cases, &model, options);
        if !start.feasible() {
            bar.abandon();
            return Err(format!(
                "{}: the start (preset `{}`) is infeasible: {}",
                strategy.title(),
                cases[0].setup.preset,
                describe_violations(&start, options)
            ));
        }
        let mut best = (start.clone(), start_values.clone());
        let mut history = Vec::new();
        let mut activity = Activity::default();
        let mut count = 0usize;
        bar.set_message(format!("{} start {:.4e}", strategy.title(), start.cost));
        let unit_start = space.unit_of(&start_values);
        let mut objective = |points: &[Vec<f64>]| -> Option<Vec<f64>> {
            if crate::interrupt::received().is_some() {
                return None;
            }
            let evaluations = evaluate_batch(strategy, &space, points, &cases, &model, options);
            let mut values = Vec::with_capacity(points.len());
            for (point, e) in points.iter().zip(evaluations) {
                count += 1;
                let v = &e.violations;
                activity.not_built += usize::from(v.not_built);
                activity.unstable += usize::from(v.unstable);
                activity.delay_margin += usize::from(v.delay_margin_short_s > 0.0);
                activity.falls += usize::from(v.falls > 0);
                activity.saturation += usize::from(v.saturated_s > 0.0);
                if e.feasible() && e.cost < best.0.cost {
                    best = (e.clone(), space.values_at(point));
                }
                history.push(Step {
                    evaluation: count,
                    feasible: e.feasible(),
                    cost: e.cost,
                    best: best.0.cost,
                });
                values.push(e.objective(options.min_delay_margin_s));
            }
            bar.inc(points.len() as u64);
            bar.set_message(format!(
                "{} best {:.4e} (start {:.4e})",
                strategy.title(),
                best.0.cost,
                start.cost
            ));
            Some(values)
        };
        let ending = optimiser::minimise(
            options.method,
            &unit_start,
            options.budget,
            options.seed,
            &mut objective,
        );
        let (best_eval, best_values) = best;
        if ending == Ending::Stopped {
            interrupted = true;
        }
        let config = space.apply(base, &model, &best_values);
        tuned.push(Tuned {
            strategy,
            start_values,
            start,
            best_values,
            best: best_eval,
            evaluations: count,
            wall_time: started.elapsed(),
            ending,
            history,
            activity,
            config,
            space,
        });
        if interrupted {
            break;
        }
    }
    bar.finish_and_clear();
    Ok(Tuning { tuned, interrupted })
}

/// One line on what makes an evaluation infeasible.
pub fn describe_violations(e: &Evaluation, options: &TuneOptions) -> String {
    let v = &e.violations;
    let mut parts = Vec::new();
    if v.not_built {
        parts.push("the controller cannot be built or run with these values".to_string());
    }
    if v.unstable {
        parts.push("the closed loop is unstable on the linearisation".to_string());
    }
    if v.delay_margin_short_s > 0.0 {
        parts.push(format!(
            "its delay margin {:.2} ms is below the minimum {:.2} ms",
            e.delay_margin_s * 1e3,
            options.min_delay_margin_s * 1e3
        ));
    }
    if v.falls > 0 {
        parts.push(format!("the robot falls in {} scenario(s)", v.falls));
    }
    if v.saturated_s > 0.0 {
        parts.push(format!(
            "the voltage is at its limit for {:.3} s (--saturation forbid)",
            v.saturated_s
        ));
    }
    if parts.is_empty() {
        "its cost is not finite".into()
    } else {
        parts.join("; ")
    }
}

/// The constraints, one sentence.
pub fn describe_constraints(options: &TuneOptions) -> String {
    format!(
        "never falls; {}; closed loop stable on the linearisation; delay margin ≥ {} ms",
        options.saturation.describe(),
        crate::format::trim(options.min_delay_margin_s * 1e3)
    )
}

/// The base preset's text and where it came from.
fn base_preset_text(preset: &str) -> Result<(String, String), String> {
    if let Some(file) = balancebot_config::preset(preset) {
        return Ok((file.text.to_string(), file.path.to_string()));
    }
    std::fs::read_to_string(preset)
        .map(|t| (t, preset.to_string()))
        .map_err(|e| format!("{preset}: {e}"))
}

/// The command that wrote the preset `preset` (a built-in name or a file), as
/// `balancebot tune` puts it at the top of the file (`# Preset `…`: produced by` and the
/// command on the next comment line); `None` for a preset that the tuner did not write.
pub fn preset_command(preset: &str) -> Option<String> {
    let (text, _) = base_preset_text(preset).ok()?;
    command_in_header(&text)
}

/// The command of a tuned preset's header (see [`preset_command`]).
pub fn command_in_header(text: &str) -> Option<String> {
    let mut lines = text.lines().take_while(|l| l.starts_with('#'));
    lines.find(|l| l.starts_with("# Preset ") && l.ends_with(": produced by"))?;
    let command = lines.next()?.trim_start_matches('#').trim();
    command
        .starts_with("balancebot tune ")
        .then(|| command.to_string())
}

/// The preset YAML: the base preset with each tuned controller's values and its
/// `balancebot.tuning.<name>` text, headed by `header` (comment lines).
pub fn preset_yaml(
    base_preset: &str,
    tuning: &Tuning,
    model: &LinearModel,
    base: &ControllerConfig,
    tuning_text: &dyn Fn(&Tuned) -> String,
    header: &str,
) -> Result<String, String> {
    let (text, origin) = base_preset_text(base_preset)?;
    let mut set = params::ParameterSet::new();
    set.load_str(&text, &origin).map_err(|e| e.to_string())?;
    for t in &tuning.tuned {
        for (key, value) in t.space.keys(base, model, &t.best_values) {
            set.set_override(setup::CONTROLLER_NODE, &key, &value)
                .map_err(|e| e.to_string())?;
        }
        let quoted = serde_yaml_ng::to_string(&tuning_text(t)).map_err(|e| e.to_string())?;
        set.set_override(
            setup::RUN_NODE,
            &format!("tuning.{}", t.strategy.name()),
            quoted.trim_end(),
        )
        .map_err(|e| e.to_string())?;
    }
    let mut out = String::new();
    for line in header.lines() {
        out.push_str(&format!("# {line}\n").replace("#  \n", "#\n"));
    }
    for node in [setup::PLANT_NODE, setup::CONTROLLER_NODE, setup::RUN_NODE] {
        if set.has(node, "") {
            out.push_str(&set.to_params_file(node));
        }
    }
    Ok(out)
}

/// Writes `text` to `path` through a temporary file beside it, once `check` accepts the
/// temporary file (a preset is checked by loading it).
pub fn write_checked(
    path: &Path,
    text: &str,
    check: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<PathBuf, String> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let temporary = dir.join(format!(
        ".{}.tmp",
        path.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "preset".into())
    ));
    std::fs::write(&temporary, text).map_err(|e| format!("{}: {e}", temporary.display()))?;
    if let Err(e) = check(&temporary) {
        let _ = std::fs::remove_file(&temporary);
        return Err(e);
    }
    std::fs::rename(&temporary, path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(path.to_path_buf())
}

/// Re-evaluates each tuned controller from the preset file at `path` (as `sim --preset` would
/// load it): every one must be feasible, with the cost the search found.
pub fn check_preset(
    path: &Path,
    choices: &Choices,
    options: &TuneOptions,
    tuning: &Tuning,
) -> Result<(), String> {
    let mut c = choices.clone();
    c.preset = Some(path.to_string_lossy().into_owned());
    let cases = cases(&c, options)?;
    let model = crate::model::linear_model(&cases[0].setup)?;
    for t in &tuning.tuned {
        let values = t.space.values_of(&cases[0].setup.controller, &model);
        let e = evaluate(t.strategy, &t.space, &values, &cases, &model, options);
        if !e.feasible() {
            return Err(format!(
                "{}: the written preset is infeasible ({}): not kept",
                t.strategy.title(),
                describe_violations(&e, options)
            ));
        }
        let close = (e.cost - t.best.cost).abs() <= 1e-9 * t.best.cost.abs().max(1e-300);
        if !close {
            return Err(format!(
                "{}: the written preset costs {} where the search found {}: not kept",
                t.strategy.title(),
                e.cost,
                t.best.cost
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_and_options_parse() {
        assert_eq!(Statistic::parse("mean").unwrap(), Statistic::Mean);
        assert_eq!(Statistic::parse("q0.9").unwrap(), Statistic::Quantile(0.9));
        assert!(Statistic::parse("q1.5").is_err());
        let mut v = vec![4.0, 1.0, 3.0, 2.0];
        assert_eq!(Statistic::Quantile(0.5).of(&mut v), 2.5);
        assert_eq!(Statistic::Mean.of(&mut [1.0, 2.0, 6.0]), 3.0);
        assert_eq!(Saturation::parse("forbid").unwrap(), Saturation::Forbid);
        assert_eq!(
            Saturation::parse("penalise:2.5").unwrap(),
            Saturation::Penalise(2.5)
        );
        assert!(Saturation::parse("penalise:-1").is_err());
    }

    #[test]
    fn the_shipped_tuned_preset_names_its_command() {
        let command = preset_command("tuned-itae").expect("a header with the command");
        assert!(
            command.starts_with("balancebot tune --controller all --cost itae "),
            "{command}"
        );
        assert_eq!(preset_command("nonlinear-12v"), None);
        assert_eq!(
            command_in_header("# Preset `x`: produced by\n#   balancebot tune --seed 2\n# (…)\n"),
            Some("balancebot tune --seed 2".into())
        );
    }
}

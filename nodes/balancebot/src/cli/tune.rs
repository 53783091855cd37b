//! `balancebot tune`: one optimiser for every controller, the same cost and constraints, a
//! preset that `sim`, `run` and `compare --preset` take as it is.

use super::{Error, PlantChoice, strategy, strategy_parser};
use crate::setup::Choices;
use crate::tune::{self, Robust, Saturation, Statistic, TuneOptions, cost, draws, optimiser};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The controller to tune, or `all` (pd, lqr, smc, flc, mpc).
    #[arg(long, default_value = "all", value_parser = strategy_parser(&["all"]))]
    controller: String,
    /// The cost: `itae`, `iae`, `ise` (of θ plus the same of x, SI units) or a cost file
    /// (`terms: {theta.itae: 1.0, x.itae: 0.5, voltage.saturated_time: 10}`).
    #[arg(long, default_value = "itae", value_name = "itae|iae|ise|FILE")]
    cost: String,
    /// A scenario of the cost, `NAME[:WEIGHT]` (built-in name or file); repeat for a weighted
    /// sum over several (default: paper-impulse).
    #[arg(long, value_name = "NAME[:WEIGHT]")]
    scenario: Vec<String>,
    /// Plant model; also picks the starting preset meant for it unless --preset is given.
    #[arg(long, value_enum)]
    plant: Option<PlantChoice>,
    /// The preset to start from (default: the plant's, nonlinear-12v).
    #[arg(long, value_name = "NAME|FILE")]
    preset: Option<String>,
    /// Extra parameter files, after the preset and scenario.
    #[arg(long = "params-file", value_name = "FILE")]
    params_files: Vec<PathBuf>,
    /// Override one parameter, e.g. `plant_sim.input_delay_s:=0.002`.
    #[arg(long = "param", short = 'p', value_name = "NODE.KEY:=VALUE")]
    params: Vec<String>,
    /// Smallest delay margin a candidate may have (continuous loop at the plant input), ms.
    #[arg(long, default_value_t = 10.0, value_name = "MS")]
    min_delay_margin_ms: f64,
    /// `forbid`: a candidate whose voltage reaches the limit is infeasible; `penalise:W`: each
    /// second at the limit adds W to the cost.
    #[arg(long, default_value = "forbid", value_name = "forbid|penalise:W")]
    saturation: String,
    /// The optimiser (the same for every controller; CMA-ES by measurement, BENCHMARKS.md).
    #[arg(long, value_enum, default_value = "cmaes")]
    optimiser: optimiser::Method,
    /// Cost evaluations per controller, at most.
    #[arg(long, default_value_t = 2000)]
    evaluations: usize,
    /// Seed of the optimiser and of the Monte Carlo draws.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Cost = the mean (or --robust-statistic) over N Monte Carlo draws of --uncertainty.
    #[arg(long, value_name = "N")]
    robust: Option<usize>,
    /// The uncertainty file of --robust (the format of `balancebot montecarlo`'s).
    #[arg(long, value_name = "FILE")]
    uncertainty: Option<PathBuf>,
    /// `mean` or a quantile `qP` (e.g. q0.9) over the draws.
    #[arg(long, default_value = "mean")]
    robust_statistic: String,
    /// Report folder (default bags/tune-<controller>-<cost>-<UTC timestamp>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Where to write the tuned preset (default <out>/tuned-<cost>.yaml).
    #[arg(long, value_name = "FILE")]
    preset_out: Option<PathBuf>,
    /// Worker threads (default: every core; the result does not depend on it).
    #[arg(long)]
    threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

pub fn run(args: Args) -> Result<(), Error> {
    crate::interrupt::install().map_err(|e| format!("signal handlers: {e}"))?;
    if !(args.min_delay_margin_ms.is_finite() && args.min_delay_margin_ms >= 0.0) {
        return Err(format!(
            "--min-delay-margin-ms must be a number ≥ 0 (got {})",
            args.min_delay_margin_ms
        ));
    }
    let cost = cost::Cost::parse(&args.cost)?;
    let scenarios = if args.scenario.is_empty() {
        vec![("paper-impulse".to_string(), 1.0)]
    } else {
        args.scenario
            .iter()
            .map(|s| cost::parse_scenario(s))
            .collect::<Result<_, _>>()?
    };
    let robust = match (args.robust, &args.uncertainty) {
        (None, None) => None,
        (None, Some(_)) => return Err("--uncertainty is only used with --robust N".into()),
        (Some(_), None) => {
            return Err(
                "--robust N needs --uncertainty FILE (e.g. config/uncertainty/default.yaml)".into(),
            );
        }
        (Some(0), _) => return Err("--robust N: N must be ≥ 1".into()),
        (Some(runs), Some(file)) => {
            let text = std::fs::read_to_string(file)
                .map_err(|e| format!("--uncertainty {}: {e}", file.display()))?;
            Some(Robust {
                runs,
                uncertainty: draws::Uncertainty::parse(&text, &file.display().to_string())?,
                statistic: Statistic::parse(&args.robust_statistic)?,
            })
        }
    };
    let choices = Choices {
        plant: args.plant.map(PlantChoice::model),
        preset: args.preset.clone(),
        scenario: None,
        params_files: args.params_files.clone(),
        overrides: args.params.clone(),
    };
    let base = crate::setup::load(&Choices {
        scenario: Some(scenarios[0].0.clone()),
        ..choices.clone()
    })
    .map_err(|e| e.to_string())?;
    let strategies = if args.controller == "all" {
        base.controller
            .strategies()
            .into_iter()
            .filter(|s| tune::space::space(*s).is_some())
            .collect()
    } else {
        vec![strategy(&args.controller)?]
    };
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let options = TuneOptions {
        strategies,
        cost,
        scenarios,
        min_delay_margin_s: args.min_delay_margin_ms * 1e-3,
        saturation: Saturation::parse(&args.saturation)?,
        method: args.optimiser,
        budget: args.evaluations,
        seed: args.seed,
        robust,
        threads: threads.max(1),
        progress: !args.quiet,
    };
    let command = std::env::args()
        .skip(1)
        .fold("balancebot".to_string(), |line, a| line + " " + &a);
    let stem = std::path::Path::new(&args.cost)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "cost".into());
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from("bags").join(format!(
            "tune-{}-{stem}-{}",
            args.controller,
            crate::format::utc_timestamp(std::time::SystemTime::now())
        ))
    });
    let preset_path = args
        .preset_out
        .clone()
        .unwrap_or_else(|| out.join(format!("tuned-{stem}.yaml")));

    let tuning = tune::tune(&choices, &options)?;
    let model = crate::model::linear_model(&base)?;
    let text_of = |t: &tune::Tuned| tune::report::tuning_text(t, &options, &base.preset);
    let header = format!(
        "Preset `{}`: produced by\n  {command}\n(the same command writes this same file). How each controller was tuned is in\n`balancebot.tuning`, which `balancebot compare` prints; the rest is preset `{}`.",
        preset_path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        base.preset
    );
    let yaml = tune::preset_yaml(
        &base.preset,
        &tuning,
        &model,
        &base.controller,
        &text_of,
        &header,
    )?;
    let written = tune::write_checked(&preset_path, &yaml, |path| {
        tune::check_preset(path, &choices, &options, &tuning)
    })?;
    let files = tune::report::write(
        &out,
        &tuning,
        &options,
        &base.preset,
        Some(&written),
        &command,
    )?;
    for t in &tuning.tuned {
        println!(
            "{}: cost {:.6} → {:.6} ({} evaluations, {:.1} s), delay margin {:.1} ms",
            t.strategy.title(),
            t.start.cost,
            t.best.cost,
            t.evaluations,
            t.wall_time.as_secs_f64(),
            t.best.delay_margin_s * 1e3
        );
    }
    eprintln!(
        "balancebot tune: preset {}, report {}",
        written.display(),
        files
            .last()
            .map(|p| p.display().to_string())
            .unwrap_or_default()
    );
    if tuning.interrupted {
        return Err(format!(
            "stopped by a signal: the best so far is in {}",
            written.display()
        ));
    }
    Ok(())
}

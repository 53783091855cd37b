//! `balancebot montecarlo`: runs under uncertainty, drawn per run from an uncertainty file.

use super::lab_args::{BatchArgs, OutputArgs, run_job};
use super::{ConfigArgs, Error};
use lab::job::Job;
use lab::uncertainty::Uncertainty;
use std::path::PathBuf;

/// The shipped uncertainty file (compiled in, so the command works from any directory).
pub const DEFAULT_UNCERTAINTY: (&str, &str) = (
    balancebot_config::UNCERTAINTY.path,
    balancebot_config::UNCERTAINTY.text,
);

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Samples: each controller runs each sample's robot, sensor and push.
    #[arg(long, value_name = "N")]
    runs: Option<u64>,
    /// The uncertainty file: parameter-file keys and the distributions they are drawn from
    /// (default: the built-in config/uncertainty/default.yaml).
    #[arg(long, value_name = "FILE")]
    uncertainty: Option<PathBuf>,
    /// Seed: run i draws from PCG64 seeded by (seed, i).
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
    #[command(flatten)]
    batch: BatchArgs,
    #[command(flatten)]
    output: OutputArgs,
}

/// The uncertainty file's name and text.
pub fn uncertainty_text(file: Option<&PathBuf>) -> Result<(String, String), Error> {
    match file {
        None => Ok((DEFAULT_UNCERTAINTY.0.into(), DEFAULT_UNCERTAINTY.1.into())),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
            Ok((p.display().to_string(), text))
        }
    }
}

pub fn run(args: Args) -> Result<(), Error> {
    let given = args.runs.is_some() || args.uncertainty.is_some() || args.seed.is_some();
    let batch = args.batch.clone();
    let (origin, text) = uncertainty_text(args.uncertainty.as_ref())?;
    let runs = args.runs;
    let seed = args.seed.unwrap_or(0);
    run_job(
        "montecarlo",
        |configurator| {
            let runs = runs.ok_or("--runs N is required (the samples to draw)")?;
            if runs < 1 {
                return Err("--runs must be ≥ 1".to_string());
            }
            let uncertainty = Uncertainty::parse(&text, &origin, configurator)?;
            Job::monte_carlo(
                batch.controllers(configurator),
                runs,
                seed,
                uncertainty,
                origin.clone(),
            )
        },
        &args.config,
        &args.batch,
        &args.output,
        given,
    )
}

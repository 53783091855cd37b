//! `balancebot roa`: each controller's region of attraction on the configured plant.

use super::lab_args::{BatchArgs, command_line};
use super::{ConfigArgs, Error};
use crate::robustness::{self, RoaOptions};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct RoaArgs {
    /// Largest initial tilt tried, rad.
    #[arg(long, default_value_t = 1.0)]
    pub max_tilt: f64,
    /// The grid's initial tilt rates: ±this, rad/s.
    #[arg(long, default_value_t = 4.0)]
    pub max_rate: f64,
    /// Points per grid axis.
    #[arg(long, default_value_t = 41)]
    pub grid: u64,
    /// Largest push tried (the scenario's pulse), N.
    #[arg(long, default_value_t = 20.0)]
    pub max_push: f64,
    /// Shortest and longest push of the push grid, s.
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"], default_values_t = [0.05, 0.5])]
    pub push_durations: Vec<f64>,
    /// Bisection tolerance on the tilt, rad (the push's is scaled by max-push/max-tilt).
    #[arg(long, default_value_t = 1e-3)]
    pub tolerance: f64,
}

impl RoaArgs {
    pub fn options(
        &self,
        controllers: Vec<String>,
        batch: &BatchArgs,
    ) -> Result<RoaOptions, Error> {
        let positive = |what: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(format!("{what} must be > 0 (got {v})"))
            }
        };
        positive("--max-tilt", self.max_tilt)?;
        positive("--max-rate", self.max_rate)?;
        positive("--max-push", self.max_push)?;
        positive("--tolerance", self.tolerance)?;
        if self.grid < 3 {
            return Err(format!("--grid must be ≥ 3 (got {})", self.grid));
        }
        let (lo, hi) = (self.push_durations[0], self.push_durations[1]);
        positive("--push-durations", lo)?;
        if lo >= hi {
            return Err(format!(
                "--push-durations {lo} {hi}: the range is empty or inverted"
            ));
        }
        Ok(RoaOptions {
            controllers,
            max_tilt_rad: self.max_tilt,
            max_rate_rad_s: self.max_rate,
            grid: self.grid,
            max_push_n: self.max_push,
            push_durations: (lo, hi),
            tolerance: self.tolerance,
            threads: batch.threads,
            progress: !batch.quiet,
        })
    }
}

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    #[command(flatten)]
    roa: RoaArgs,
    #[command(flatten)]
    batch: BatchArgs,
    /// The folder for roa.csv, the maps and the overlay (default bags/roa-<UTC time>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), Error> {
    crate::interrupt::install().map_err(|e| format!("signal handlers: {e}"))?;
    let configurator = robustness::configurator(&args.config.choices())?;
    let options = args
        .roa
        .options(args.batch.controllers(&configurator), &args.batch)?;
    let dir = args.out.unwrap_or_else(|| robustness::default_dir("roa"));
    let md = robustness::roa(&dir, &configurator, &options, &command_line())?;
    let md = format!("# Regions of attraction\n\n{md}");
    std::fs::write(dir.join("roa.md"), &md).map_err(|e| format!("{}: {e}", dir.display()))?;
    print!("{md}");
    eprintln!("balancebot roa: {}", dir.join("roa.md").display());
    Ok(())
}

//! `balancebot robustness`: one report folder with a push sweep, a Monte Carlo under the
//! uncertainty file and the regions of attraction, for every controller asked for.

use super::lab_args::{BatchArgs, command_line};
use super::montecarlo::uncertainty_text;
use super::roa::RoaArgs;
use super::{ConfigArgs, Error};
use crate::robustness::{self, RunOptions};
use lab::job::{Axis, Job};
use lab::results::{self, Header};
use lab::uncertainty::Uncertainty;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// The controllers each at its best: the shipped preset `tuned-itae` (the same as
    /// `--preset tuned-itae`; see `balancebot compare --tuned`).
    #[arg(long, conflicts_with_all = ["preset", "plant"])]
    tuned: bool,
    #[command(flatten)]
    batch: BatchArgs,
    /// Monte Carlo samples.
    #[arg(long, default_value_t = 1000)]
    runs: u64,
    /// The Monte Carlo's uncertainty file (default: the built-in config/uncertainty/default.yaml).
    #[arg(long, value_name = "FILE")]
    uncertainty: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Points of the push sweep (disturbance.amplitude from 0 to --max-push).
    #[arg(long, default_value_t = 41)]
    sweep_points: u64,
    #[command(flatten)]
    roa: RoaArgs,
    /// The report folder (default bags/robustness-<UTC time>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// The config options of the command line again, for the commands the report quotes.
fn config_flags(c: &ConfigArgs) -> String {
    let mut s = String::new();
    if let Some(p) = c.plant {
        let _ = write!(s, " --plant {}", crate::setup::model_name(p.model()));
    }
    if let Some(p) = &c.preset {
        let _ = write!(s, " --preset {p}");
    }
    if let Some(p) = &c.scenario {
        let _ = write!(s, " --scenario {p}");
    }
    for f in &c.params_files {
        let _ = write!(s, " --params-file {}", f.display());
    }
    for p in &c.params {
        let _ = write!(s, " -p '{p}'");
    }
    s
}

/// Links of a section's markdown made relative to the report folder.
fn within(md: &str, sub: &str) -> String {
    md.replace("](", &format!("]({sub}/"))
        .lines()
        .filter(|l| !l.starts_with("# "))
        .collect::<Vec<_>>()
        .join("\n")
}

fn section(
    dir: &Path,
    sub: &str,
    kind: &str,
    job: Job,
    configurator: &lab::config::Configurator,
    options: &RunOptions,
    command: &str,
) -> Result<String, Error> {
    let header = Header::new(kind, job, robustness::snapshot(configurator), None);
    let jsonl = results::paths(&dir.join(sub)).0;
    robustness::run_into(&header, configurator, &jsonl, false, options)?;
    robustness::finish(&dir.join(sub), &jsonl, &header, command)
}

pub fn run(mut args: Args) -> Result<(), Error> {
    if args.tuned {
        args.config.preset = Some(balancebot_config::TUNED_PRESET.name.to_string());
    }
    let configurator = robustness::configurator(&args.config.choices())?;
    let controllers = args.batch.controllers(&configurator);
    let roa_options = args.roa.options(controllers.clone(), &args.batch)?;
    let (origin, text) = uncertainty_text(args.uncertainty.as_ref())?;
    let uncertainty = Uncertainty::parse(&text, &origin, &configurator)?;
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| robustness::default_dir("robustness"));
    if dir.join("report.md").exists() {
        return Err(format!(
            "{}: holds a report already; choose another --out",
            dir.display()
        ));
    }
    let sweep_axis = format!(
        "disturbance.amplitude=0:{}:{}",
        args.roa.max_push, args.sweep_points
    );
    let axis = Axis::parse(&sweep_axis)?;
    let sweep_job = Job::sweep(controllers.clone(), vec![axis], &configurator)?;
    let mc_job = Job::monte_carlo(
        controllers.clone(),
        args.runs,
        args.seed,
        uncertainty,
        origin.clone(),
    )?;
    let options = args.batch.options();
    let flags = config_flags(&args.config);
    let list = controllers.join(",");
    let d = dir.display();
    let sweep_cmd =
        format!("balancebot sweep{flags} --controller {list} --vary {sweep_axis} --out {d}/sweep");
    let mc_cmd = format!(
        "balancebot montecarlo{flags} --controller {list} --runs {} --seed {}{} --out {d}/montecarlo",
        args.runs,
        args.seed,
        args.uncertainty
            .as_ref()
            .map(|p| format!(" --uncertainty {}", p.display()))
            .unwrap_or_default()
    );
    let roa_cmd = format!(
        "balancebot roa{flags} --controller {list} --max-tilt {} --max-rate {} --grid {} --max-push {} --push-durations {} {} --tolerance {} --out {d}/roa",
        args.roa.max_tilt,
        args.roa.max_rate,
        args.roa.grid,
        args.roa.max_push,
        args.roa.push_durations[0],
        args.roa.push_durations[1],
        args.roa.tolerance
    );
    let sweep_md = section(
        &dir,
        "sweep",
        "sweep",
        sweep_job,
        &configurator,
        &options,
        &sweep_cmd,
    )?;
    let mc_md = section(
        &dir,
        "montecarlo",
        "montecarlo",
        mc_job,
        &configurator,
        &options,
        &mc_cmd,
    )?;
    crate::interrupt::check().map_err(|e| e.to_string())?;
    let roa_md = robustness::roa(&dir.join("roa"), &configurator, &roa_options, &roa_cmd)?;
    let nominal = configurator.nominal();
    let mut md = String::new();
    let _ = writeln!(md, "# Robustness report\n\nCommand: `{}`\n", command_line());
    let _ = writeln!(
        md,
        "Plant: {} (control period {} s, RK4 step {} s, motor limit {}), scenario `{}` ({} s), controllers {}. Every run is in-process and deterministic; each section gives the command that reproduces its numbers alone, and every Monte Carlo run can be replayed with `balancebot sim --run-of {d}/montecarlo/results.jsonl:INDEX`.\n",
        nominal.plant.model.name(),
        nominal.controller.control_period_s,
        nominal.plant.integration_step_s,
        nominal
            .plant
            .voltage_limit()
            .map_or("none".into(), |v| format!("{v} V")),
        args.config.scenario.as_deref().unwrap_or("paper-impulse"),
        nominal.duration_s,
        controllers.join(", ")
    );
    let _ = writeln!(
        md,
        "## Regions of attraction\n\n{}\n",
        within(&roa_md, "roa")
    );
    let _ = writeln!(
        md,
        "## Monte Carlo under uncertainty ({origin})\n\n{}\n",
        within(&mc_md, "montecarlo")
    );
    let _ = writeln!(md, "## Push sweep\n\n{}\n", within(&sweep_md, "sweep"));
    std::fs::write(dir.join("report.md"), &md).map_err(|e| format!("{}: {e}", dir.display()))?;
    print!("{md}");
    eprintln!(
        "balancebot robustness: report in {}",
        dir.join("report.md").display()
    );
    Ok(())
}

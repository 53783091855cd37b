//! `balancebot compare`: the controllers side by side, Tables 4–5 beside the paper's, as a
//! report folder.

use super::{ConfigArgs, Error, strategy, strategy_parser};
use crate::compare::{self, CompareOptions, Transport};
use crate::{launch, report, setup};
use std::path::PathBuf;
use std::time::Duration;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Compare the controllers each at its best: the shipped preset `tuned-itae`
    /// (config/presets/tuned-itae.yaml), every controller tuned by `balancebot tune` with the
    /// same ITAE cost on the paper scenario and a fixed seed; the command that wrote it is at
    /// its top and in the report. The same as `--preset tuned-itae`.
    #[arg(long, conflicts_with_all = ["preset", "plant"])]
    tuned: bool,
    /// The controllers, in column order (default: every registered one: pd, lqr, smc, flc,
    /// mpc, and any a build adds).
    #[arg(long, value_delimiter = ',', value_parser = strategy_parser(&[]))]
    controllers: Vec<String>,
    /// Run in this process instead of over DDS (no node binaries needed).
    #[arg(long)]
    in_process: bool,
    /// Report folder (default bags/compare-<scenario>-<plant>-<UTC timestamp>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Output format of the tables printed on stdout (report.md is always markdown).
    #[arg(long, value_enum, default_value = "markdown")]
    format: report::Format,
    /// How long the nodes of one run may take to connect, s.
    #[arg(long, default_value_t = 20.0)]
    discovery_timeout_s: f64,
    /// The controller node binary to start instead of `controller` beside this one (one
    /// built with extra controllers).
    #[arg(long, value_name = "FILE")]
    controller_node: Option<PathBuf>,
    /// No progress bar (it is off anyway when stderr is not a terminal).
    #[arg(long)]
    quiet: bool,
}

pub fn run(mut args: Args) -> Result<(), Error> {
    if args.tuned {
        args.config.preset = Some(balancebot_config::TUNED_PRESET.name.to_string());
    }
    if !args.in_process {
        crate::interrupt::install().map_err(|e| format!("signal handlers: {e}"))?;
    }
    let setup = setup::load(&args.config.choices()).map_err(|e| e.to_string())?;
    let strategies = if args.controllers.is_empty() {
        setup.controller.strategies()
    } else {
        args.controllers
            .iter()
            .map(|name| strategy(name))
            .collect::<Result<_, _>>()?
    };
    let transport = if args.in_process {
        Transport::InProcess
    } else {
        Transport::Dds {
            bin_dir: launch::default_bin_dir(),
            controller_node: args.controller_node,
            discovery_timeout: Duration::from_secs_f64(args.discovery_timeout_s.max(0.1)),
        }
    };
    let options = CompareOptions {
        transport,
        strategies,
        out_dir: args.out.unwrap_or_else(|| compare::default_out_dir(&setup)),
        progress: !args.quiet,
        command_line: std::env::args()
            .skip(1)
            .fold("balancebot".to_string(), |line, a| line + " " + &a),
    };
    let comparison = compare::compare(&setup, &options)?;
    print!("{}", report::render(&setup, &comparison.runs, args.format)?);
    eprintln!(
        "balancebot compare: report in {}",
        comparison.out_dir.join("report.md").display()
    );
    Ok(())
}

//! The `balancebot` command line: one module per subcommand, each with its `Args` and `run`.
//!
//! [`main`] is the `balancebot` binary. A crate with controllers of its own makes its own
//! command line with [`main_with`], which registers them first: every subcommand then offers
//! them (`--controller`, `compare`'s columns, the plots).

mod analyze;
mod bag;
mod compare;
mod flc_surface;
mod lab_args;
mod margins;
mod merge;
mod metrics;
mod model;
mod montecarlo;
mod replay;
mod roa;
mod robustness;
mod run;
mod sim;
mod sweep;
mod tune;

use crate::setup::Choices;
use clap::builder::PossibleValuesParser;
use clap::{Args, Parser, Subcommand, ValueEnum};
use controller::registry::{self, ControllerKind};
use plant_sim::params::PlantModel;
use std::path::PathBuf;
use std::process::ExitCode;

/// Errors of the command line: a message for the user, printed after `balancebot: `.
pub type Error = String;

#[derive(Parser)]
#[command(
    name = "balancebot",
    version,
    about = "Two-wheeled self-balancing robot: plant models, PD/LQR/SMC/FLC/MPC controllers, scenarios and metrics",
    long_about = "Two-wheeled self-balancing robot: plant models, PD/LQR/SMC/FLC/MPC controllers, scenarios and metrics.\n\n\
Configuration comes from ROS 2 parameter files: the built-in Table 1 robot, a preset (controller gains \
and plant options), a scenario (initial state, disturbance, duration), then any --params-file and \
--param NODE.KEY:=VALUE overrides, later ones winning key by key. Units are SI; the sign convention \
is x forward, tilt positive leaning forward, positive voltage driving forward."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Linearize the plant at upright and print A, B, eigenvalues, controllability, the θ/V
    /// transfer function, the LQR gain for the configured Q, R and the closed-loop eigenvalues,
    /// beside the paper's eq. 5/6.
    Model(model::Args),
    /// Each controller's loop broken at the plant input, on the linearised plant: gain, phase
    /// and delay margins (continuous, and the sampled loop's in whole control periods of
    /// `plant_sim.input_delay_s`), closed-loop poles, Bode and Nyquist plots (--plots DIR).
    /// PD, LQR and SMC as linear laws, FLC through its local slope around zero, MPC through
    /// its unconstrained law.
    Margins(margins::Args),
    /// Tune controllers with one derivative-free optimiser (CMA-ES) for all: each one's own
    /// parameters, the same cost (--cost itae|iae|ise|FILE over --scenario S[:W]…, or its mean
    /// over --robust N Monte Carlo draws) and constraints (never falls, no saturation, stable on
    /// the linearisation, a minimum delay margin); writes a preset that sim/run/compare
    /// --preset take, a convergence plot and a report. Seeded; SIGINT keeps the best so far.
    Tune(tune::Args),
    /// Run a scenario in-process (lockstep, deterministic) and print the metric table.
    Sim(sim::Args),
    /// Run a scenario over DDS with the node processes (plant_sim or hw_bridge, controller,
    /// disturbance, recorder), as `ros2 launch` would: start them, wait until they find each
    /// other, run, stop them, and print the metric table. Discovery stays on loopback
    /// (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless the environment sets a range.
    Run(run::Args),
    /// Publish a bag's messages onto DDS with their recorded timing, as `ros2 bag play` does
    /// (QoS per topic from the bag's offered_qos_profiles; only balancebot's message types).
    Replay(replay::Args),
    /// The controller comparison as a report folder: runs every registered controller (PD, LQR,
    /// SMC, FLC, MPC, …) over DDS with the node processes (lockstep) or --in-process (the same
    /// numbers), prints Tables 4-5 beside the paper's values and writes report.md,
    /// table4_x.csv, table5_theta.csv and the plots (θ(t), x(t) as in Fig. 12, and V(t); SVG
    /// and PNG). Over DDS it needs the node binaries beside this one:
    /// `cargo build --release --workspace`.
    Compare(compare::Args),
    /// A grid over parameter-file keys (--vary KEY=START:STOP:COUNT, e.g.
    /// disturbance.amplitude=0:10:41), in-process for each controller: every run's metrics and
    /// survival to results.jsonl and results.csv, a summary, plots (metric against value; heat
    /// maps for two keys). On every core; --shard I/N runs a slice, --resume continues.
    Sweep(sweep::Args),
    /// Runs under uncertainty: each sample draws the robot, sensor, delay and push from an
    /// uncertainty file (default config/uncertainty/default.yaml); survival with its 95 % Wilson
    /// interval, median/p5/p95 of each metric, CDF plots, and the worst runs with the command
    /// that replays each (`sim --run-of`).
    Montecarlo(montecarlo::Args),
    /// Regions of attraction: the largest initial tilt (bisection, and a tilt × tilt-rate grid)
    /// and the largest push (bisection, and an amplitude × duration grid) each controller
    /// survives; maps, overlays and a table.
    Roa(roa::Args),
    /// One report folder with a push sweep, a Monte Carlo and the regions of attraction of the
    /// controllers (report.md, CSV, SVG and PNG plots), each number with its command.
    Robustness(robustness::Args),
    /// Join the results files of a job's shards (--shard I/N) into the single-machine result.
    Merge(merge::Args),
    /// Response metrics of θ(t), x(t) and V(t) recorded in rosbag2 bags (folders or .mcap files,
    /// written by balancebot or by `ros2 bag record`).
    Analyze(analyze::Args),
    /// Inspect or repair bags.
    Bag(bag::Args),
    /// Compute response metrics of one column of a CSV file (e.g. a trajectory from `sim`).
    Metrics(metrics::Args),
    /// Export the fuzzy controller's rule surface (paper Fig. 13) as CSV and/or SVG.
    FlcSurface(flc_surface::Args),
}

/// The plant model, as `--plant` names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PlantChoice {
    /// Eq. 1–2 (consistent form) with Table 1 parameters.
    Nonlinear,
    /// The paper's eq. 5 as published.
    PaperLinear,
}

impl PlantChoice {
    fn model(self) -> PlantModel {
        match self {
            PlantChoice::Nonlinear => PlantModel::Nonlinear,
            PlantChoice::PaperLinear => PlantModel::PaperLinear,
        }
    }
}

/// What every command that runs or analyses the model is configured by.
#[derive(Args, Clone, Debug, Default)]
pub struct ConfigArgs {
    /// Plant model; also picks the preset meant for it (paper-linear → `paper`,
    /// nonlinear → `nonlinear-12v`) unless --preset is given.
    #[arg(long, value_enum)]
    plant: Option<PlantChoice>,
    /// Preset: `paper` (Table 3 on eq. 5), `nonlinear-12v` (tuned by hand, 12 V limit),
    /// `tuned-itae` (`nonlinear-12v` with every controller tuned by `balancebot tune`, ITAE), or a
    /// file.
    #[arg(long, value_name = "NAME|FILE")]
    preset: Option<String>,
    /// Scenario: `paper-impulse` (default), `initial-tilt`, `quiet`, or a file.
    #[arg(long, value_name = "NAME|FILE")]
    scenario: Option<String>,
    /// Extra ROS 2 parameter file(s), applied after the preset and scenario (with `run --hw`,
    /// a `hw_bridge:` section configures the bridge).
    #[arg(long = "params-file", value_name = "FILE")]
    params_files: Vec<PathBuf>,
    /// Override one parameter, e.g. `controller.pd.kp:=3.0` or `balancebot.duration_s:=5`.
    #[arg(long = "param", short = 'p', value_name = "NODE.KEY:=VALUE")]
    params: Vec<String>,
}

impl ConfigArgs {
    fn choices(&self) -> Choices {
        Choices {
            plant: self.plant.map(PlantChoice::model),
            preset: self.preset.clone(),
            scenario: self.scenario.clone(),
            params_files: self.params_files.clone(),
            overrides: self.params.clone(),
        }
    }
}

/// `--controller`'s values: every registered strategy, then `extra` (e.g. `all`).
fn strategy_parser(extra: &[&'static str]) -> PossibleValuesParser {
    let mut names: Vec<&'static str> = registry::strategies().iter().map(|s| s.name()).collect();
    names.extend_from_slice(extra);
    PossibleValuesParser::new(names)
}

/// The registered strategy `name` (clap has checked it is one).
fn strategy(name: &str) -> Result<controller::Strategy, Error> {
    controller::Strategy::parse(name).ok_or_else(|| {
        format!(
            "unknown controller '{name}'; registered: {}",
            registry::names()
        )
    })
}

/// The `balancebot` command line.
pub fn main() -> ExitCode {
    main_with(&[])
}

/// The `balancebot` command line with `extra` controllers registered first, for a crate that
/// adds its own (see `docs/adding-a-controller.md`).
pub fn main_with(extra: &[&'static dyn ControllerKind]) -> ExitCode {
    for kind in extra {
        if let Err(e) = registry::register(*kind) {
            eprintln!("balancebot: {e}");
            return ExitCode::FAILURE;
        }
    }
    let cli = Cli::parse();
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("balancebot: {message}");
            // as a shell reports a process ended by a signal: 128 + its number
            match crate::interrupt::received() {
                Some(signal) => ExitCode::from(128u8.saturating_add(signal as u8)),
                None => ExitCode::FAILURE,
            }
        }
    }
}

fn dispatch(command: Command) -> Result<(), Error> {
    match command {
        Command::Model(args) => model::run(args),
        Command::Margins(args) => margins::run(args),
        Command::Tune(args) => tune::run(args),
        Command::Sim(args) => sim::run(args),
        Command::Run(args) => run::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Compare(args) => compare::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Montecarlo(args) => montecarlo::run(args),
        Command::Roa(args) => roa::run(args),
        Command::Robustness(args) => robustness::run(args),
        Command::Merge(args) => merge::run(args),
        Command::Analyze(args) => analyze::run(args),
        Command::Bag(args) => bag::run(args),
        Command::Metrics(args) => metrics::run(args),
        Command::FlcSurface(args) => flc_surface::run(args),
    }
}

//! The `plant_sim` ROS 2 node: the plant_sim library's simulator behind the topics of
//! `rosnode::topics`, in lockstep (sim time, reproducible) or realtime (wall clock) mode.
//!
//! - [`config`]: parameters (`PlantConfig` beside the node's own `run.*` group) and `--help`;
//! - [`outputs`]: the `state`, `imu` and `joint_states` messages of a plant state (pure);
//! - [`shell`]: the DDS endpoints;
//! - [`lockstep`], [`realtime`]: the two loops.

pub mod config;
pub mod lockstep;
pub mod outputs;
pub mod realtime;
pub mod shell;

use crate::config::{LONG_ABOUT, NODE_NAME, NodeConfig, TimeMode};
use crate::shell::{PlantConstants, Shell};
use clap::Parser;
use plant_sim::simulator::Simulator;
use plant_sim::trajectory::Trajectory;
use rosnode::{LogLevel, NodeSetup, RosArgs, RosNode};
use std::process::ExitCode;

/// The node's own command line: nothing but `--help`; everything else is `--ros-args`.
#[derive(Parser, Debug)]
#[command(
    name = "plant_sim",
    about = "balancebot's plant simulator node (lockstep or realtime)",
    long_about = LONG_ABOUT,
    after_help = "Usage with ROS arguments: plant_sim --ros-args --params-file FILE -p run.time_mode:=lockstep"
)]
pub struct Options {}

/// How a loop ended: what it recorded, its one-line summary, and the error that ended it early.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub trajectory: Trajectory,
    pub summary: String,
    pub error: Option<String>,
}

/// Parses `std::env::args()`, runs the node, and turns failures into one stderr line and
/// exit code 1.
pub fn main_with_env_args() -> ExitCode {
    match run(std::env::args().collect()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            rosnode::errln!("plant_sim: {error}");
            ExitCode::FAILURE
        }
    }
}

/// Runs the node with `args` (program name first).
pub fn run(args: Vec<String>) -> Result<(), String> {
    let (own_args, ros_args) = RosArgs::split(args).map_err(|e| e.to_string())?;
    // --help and bad flags are handled before any DDS participant exists.
    if let Err(error) = Options::try_parse_from(own_args) {
        error.exit();
    }
    let node_name = ros_args.node_name.clone().unwrap_or(NODE_NAME.to_string());
    // Parameters are checked before the participant too, so a bad file fails fast.
    let parameters = rosnode::load_parameters(params::ParameterSet::new(), &ros_args, &node_name)
        .map_err(|e| e.to_string())?;
    let config = NodeConfig::read(&parameters, &node_name).map_err(|e| e.to_string())?;
    let mut simulator = Simulator::from_config(&config.plant).map_err(|e| e.to_string())?;
    let stop = rosnode::stop_flag().map_err(|e| format!("installing signal handlers: {e}"))?;
    // Before the participant: RustDDS's threads, which carry the loop's messages, inherit the
    // priority.
    config.run.realtime_options().apply()?;

    let setup = NodeSetup::from_env(NODE_NAME).map_err(|e| e.to_string())?;
    let node = RosNode::new(setup, &ros_args).map_err(|e| e.to_string())?;
    let constants = PlantConstants {
        gravity_m_s2: config.plant.robot.gravity_m_s2,
        wheel_radius_m: config.plant.robot.wheel_radius_m,
    };
    let lockstep = config.run.time_mode == TimeMode::Lockstep;
    let mut shell = Shell::new(node, lockstep, constants).map_err(|e| e.to_string())?;
    shell.set_publish_timing(!lockstep);

    let outcome = if lockstep {
        lockstep::run(&mut shell, &mut simulator, &config.run, &stop)
    } else {
        let record = config.run.trajectory_csv().is_some();
        realtime::run(&mut shell, &mut simulator, &config.run, record, &stop)
    };
    if stop.is_set() {
        shell.log(LogLevel::Info, "stopped by a signal");
    }
    let mut summary = outcome.summary;
    if shell.publish_failures() > 0 {
        summary.push_str(&format!("; {} publish failures", shell.publish_failures()));
    }
    if let Some(path) = config.run.trajectory_csv() {
        std::fs::write(path, outcome.trajectory.to_csv())
            .map_err(|e| format!("run.trajectory_csv: writing {}: {e}", path.display()))?;
        shell.log(
            LogLevel::Info,
            &format!(
                "trajectory ({} rows) written to {}",
                outcome.trajectory.samples.len(),
                path.display()
            ),
        );
    }
    rosnode::outln!("{summary}");
    match outcome.error {
        Some(error) => Err(error),
        None => Ok(()),
    }
}

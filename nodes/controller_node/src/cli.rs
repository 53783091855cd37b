//! The controller node's command line: no options of its own beyond `--help`/`--version`;
//! everything else is a ROS 2 parameter (`--ros-args -p …`, `--params-file …`).

use clap::error::ErrorKind;
use clap::{CommandFactory, FromArgMatches, Parser};
use controller::registry;

const ABOUT: &str = "balancebot's controller node: balances the robot with any registered \
controller (PD, LQR, SMC, FLC, MPC, …), switchable at run time without a voltage jump";

const HELP: &str = "\
Reads the robot's state, answers with a motor voltage, publishes its own status.

TIME MODES (run.time_mode)
  lockstep   driven by `state`: each NEW state stamp is answered by exactly one
             `voltage_command` with the same stamp; a repeated stamp gets the cached
             answer (the controller is not updated twice). No timer. Reproduces the
             in-process runner (`balancebot sim`) bit for bit.
  realtime   (default) each `state` sample is answered on arrival by one
             `voltage_command` with its stamp; nothing is commanded before the first state.
             Once the newest state is older than run.stale_state_periods periods: zero volts
             every control period (the watchdog) until a fresh state arrives.

TOPICS (relative names, remappable with -r)
  sub  state              balancebot_msgs/msg/StateEstimate       reliable
  sub  disturbance        balancebot_msgs/msg/AppliedDisturbance  reliable
                          (its position_offset shifts the position the controller sees)
  pub  voltage_command    balancebot_msgs/msg/VoltageCommand      reliable
  pub  controller/status  balancebot_msgs/msg/ControllerStatus    every run.status_period_s

SERVICES
  controller/set_strategy  balancebot_msgs/srv/SetStrategy  {strategy: {STRATEGIES}}
                           framing run.service_framing (enhanced|cyclone)
  /controller/{get,set,list,describe}_parameters, …  ros2-client's parameter services
                           (Enhanced framing): `ros2 param set /controller strategy smc`

PARAMETERS (node `controller`; built-in defaults: config/presets/nonlinear-12v.yaml)
  strategy, control_period_s, voltage_limit_v, safety.*, and one section per controller
  ({SECTIONS})
      the controller library's ControllerConfig. Every key can be set at run time except
      control_period_s; a set is validated by building every strategy from the candidate
      configuration (a new lqr.q_diagonal / lqr.r re-solves the LQR gain) and refused
      with a reason otherwise. Strategy and gain changes hand over bumplessly.
  run.time_mode               lockstep | realtime (default realtime)
  run.design_model            nonlinear | paper-linear | explicit (default nonlinear):
                              the linear model the LQR and SMC are designed on
  run.model_a, run.model_b    explicit model: A (16 numbers, row-major), B (4 numbers)
  run.stale_state_periods     realtime staleness limit in control periods (default 5)
  run.status_period_s         status period, s (default 0.02; lockstep: in sim time)
  run.bumpless_time_constant_s  decay of the switch offset, s (default 0.1; 0 = none)
  run.service_framing         enhanced | cyclone (default: from RMW_IMPLEMENTATION,
                              else enhanced)
  run.wait_for_disturbance    lockstep: wait for the disturbance stamped t_k before
                              answering state t_k (set when a disturbance node runs)
  run.* is read at start-up only.

SAFETY
  0 V and status active=false with cutoff_reason when the state is stale (realtime), not
  finite (that sample only), or |tilt| > safety.fall_tilt_limit_rad (latched until |tilt|
  is back inside half the limit). Bad samples and refused parameter sets are counted in
  status rejected_inputs / last_rejection; the loop goes on.

CONTROLLERS (the registry; a binary made with controller_node::run_with adds its own)
{CONTROLLERS}
SIGINT/SIGTERM/SIGHUP stop the node cleanly (exit 0).

USAGE
  controller [--ros-args [-r from:=to] [-p name:=value] [--params-file FILE] …]";

#[derive(Parser)]
#[command(name = "controller", version, about = ABOUT, long_about = None)]
struct Options {}

/// The help text with the registered controllers filled in.
fn help() -> String {
    let kinds = registry::kinds();
    let names: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
    let list: String = kinds
        .iter()
        .map(|k| format!("  {:<16}{}\n", k.name(), k.summary()))
        .collect();
    HELP.replace("{STRATEGIES}", &names.join("|"))
        .replace("{SECTIONS}", &format!("{}.*", names.join(".*, ")))
        .replace("{CONTROLLERS}", &list)
}

/// Parses the node's own arguments; `Ok(false)` when `--help` or `--version` was printed.
pub fn parse(own_args: &[String]) -> Result<bool, String> {
    let parsed = Options::command()
        .after_help(help())
        .try_get_matches_from(own_args)
        .and_then(|m| Options::from_arg_matches(&m));
    match parsed {
        Ok(Options {}) => Ok(true),
        Err(e) if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) => {
            let _ = e.print();
            Ok(false)
        }
        Err(e) => Err(e.to_string()),
    }
}

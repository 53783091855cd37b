//! `disturbance`: publishes the configured disturbance profile on `disturbance`, following
//! `clock` in lockstep or a wall-clock rate in realtime; `disturbance/trigger` replays it.

use balancebot_msgs::AppliedDisturbance;
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::rosgraph_msgs::Clock;
use balancebot_msgs::std_srvs::{Trigger, TriggerResponse};
use clap::Parser;
use disturbance::DisturbanceConfig;
use disturbance_node::{LockstepSchedule, Player, RunConfig, TimeMode};
use rosnode::{LogLevel, NodeSetup, RosArgs, RosNode, qos, topics};
use std::process::ExitCode;
use std::time::{Duration, Instant};

const ABOUT: &str = "balancebot's disturbance node: plays a disturbance profile (e.g. the \
paper's impulse) at its injection point, on schedule and on demand";

const HELP: &str = "\
TIME MODES (run.time_mode)
  lockstep   follows `clock`: publishes one disturbance for every control period t_k
             (stamped t_k, the profile's value at t_k), up to run.lookahead_s ahead of the
             newest tick, in batches, so that the plant seldom waits for this node. A tick
             off the run.control_period_s grid is answered alone; a repeated tick (the
             plant re-sends while it waits) gets what was published ahead of it again.
  realtime   (default) one disturbance every run.publish_period_s of wall time, stamped
             with the wall clock; the profile's time runs from the node's start.

TOPICS (relative names, remappable with -r)
  sub  clock        rosgraph_msgs/msg/Clock                 lockstep only, reliable
  pub  disturbance  balancebot_msgs/msg/AppliedDisturbance  reliable, keep-last 510

SERVICES
  disturbance/trigger  std_srvs/srv/Trigger  plays the profile again from now (lockstep:
                       periods already published ahead keep their values, so the trigger
                       shows at most run.lookahead_s of sim time later)

PARAMETERS (node `disturbance`)
  profile               none | pulse | step | ramp | pulse-train | random-pushes (default
                        none: zero throughout)
  injection             body-force (N) | pitch-torque (N·m) | voltage (V) |
                        position-offset (m) (default body-force)
  amplitude, start_s, duration_s, …   the profile's keys (the disturbance library's
                        DisturbanceConfig); a key the profile does not read is an error.
                        The paper impulse: profile pulse, amplitude 1.05, start_s 1.0,
                        duration_s 0.2 (config/scenarios/paper-impulse.yaml)
  run.time_mode         lockstep | realtime (default realtime)
  run.publish_period_s  realtime period, s (default 0.001)
  run.duration_s        realtime: stop after this long; lockstep: the run's length, nothing
                        is published ahead past it (default 0 = no end)
  run.control_period_s  lockstep: the plant's control period, s (default 0.001)
  run.lookahead_s       lockstep: how far ahead to publish, s of sim time (default 0.05,
                        at most 250 periods; 0 = answer each tick only)

SIGINT/SIGTERM stop the node cleanly (exit 0).

USAGE
  disturbance [--ros-args [-r from:=to] [-p name:=value] [--params-file FILE] …]";

#[derive(Parser)]
#[command(name = "disturbance", version, about = ABOUT, long_about = None, after_help = HELP)]
struct Options {}

const NODE: &str = "disturbance";

fn run() -> Result<(), String> {
    let (own_args, ros_args) = RosArgs::from_env().map_err(|e| e.to_string())?;
    if let Err(e) = Options::try_parse_from(&own_args) {
        // --help and --version are not errors
        let _ = e.print();
        std::process::exit(if e.use_stderr() { 2 } else { 0 });
    }
    let setup = NodeSetup::from_env(NODE).map_err(|e| e.to_string())?;
    let mut node = RosNode::new(setup, &ros_args).map_err(|e| e.to_string())?;
    let config: DisturbanceConfig = node
        .parameters()
        .read_excluding(node.name(), "", &["run"])
        .map_err(|e| e.to_string())?;
    let run: RunConfig = node.read_params("run").map_err(|e| e.to_string())?;
    let mut player = Player::new(config).map_err(|e| format!("disturbance: {e}"))?;
    let publisher = node
        .publisher::<AppliedDisturbance>(topics::DISTURBANCE, qos::disturbance())
        .map_err(|e| e.to_string())?;
    let trigger = node
        .server::<Trigger>(topics::TRIGGER_DISTURBANCE)
        .map_err(|e| e.to_string())?;
    // reliable: every tick the plant sends must be answered (the plant waits for it)
    let clock = match run.time_mode {
        TimeMode::Lockstep => Some(
            node.subscription::<Clock>(topics::CLOCK, qos::reliable())
                .map_err(|e| e.to_string())?,
        ),
        TimeMode::Realtime => None,
    };
    let _spinner = node.spawn_spinner().map_err(|e| e.to_string())?;
    let stop = rosnode::stop_flag().map_err(|e| e.to_string())?;
    node.log(
        LogLevel::Info,
        &format!("playing the disturbance in {:?} mode", run.time_mode),
    );

    let answer_triggers = |player: &mut Player, now: Time| {
        while let Ok(Some((id, _request))) = trigger.receive_request() {
            player.trigger(now.as_secs_f64());
            let response = TriggerResponse {
                success: true,
                message: format!("disturbance replayed from t = {:.3} s", now.as_secs_f64()),
            };
            if trigger.send_response(id, response).is_err() {
                node.log(LogLevel::Warn, "could not answer a trigger request");
            }
        }
    };

    match clock {
        Some(clock) => {
            let mut last_tick = Time::default();
            let mut schedule = LockstepSchedule::new(&run);
            while !stop.is_set() {
                match rosnode::receive(&clock, Duration::from_millis(50)) {
                    Ok(Some(tick)) => {
                        last_tick = tick.clock;
                        answer_triggers(&mut player, last_tick);
                        for stamp in schedule.on_tick(tick.clock) {
                            if publisher.publish(player.message_at(stamp)).is_err() {
                                node.log(LogLevel::Warn, "publishing the disturbance failed");
                            }
                        }
                    }
                    Ok(None) => answer_triggers(&mut player, last_tick),
                    Err(e) => node.log(
                        LogLevel::Warn,
                        &format!("dropped a malformed clock sample: {e:?}"),
                    ),
                }
            }
        }
        None => {
            let period = Duration::from_secs_f64(run.publish_period_s);
            let started = Instant::now();
            let mut next = started;
            while !stop.is_set() {
                let elapsed_s = started.elapsed().as_secs_f64();
                if run.duration_s > 0.0 && elapsed_s >= run.duration_s {
                    break;
                }
                let now = Time::from_secs_f64(elapsed_s).unwrap_or_default();
                answer_triggers(&mut player, now);
                let wall_clock = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .ok()
                    .and_then(|d| Time::from_secs_f64(d.as_secs_f64()))
                    .unwrap_or_default();
                if publisher
                    .publish(player.message_for(elapsed_s, wall_clock))
                    .is_err()
                {
                    node.log(LogLevel::Warn, "publishing the disturbance failed");
                }
                next += period;
                let now = Instant::now();
                if next > now {
                    std::thread::sleep(next - now);
                } else {
                    // behind schedule: skip the missed ticks instead of bursting
                    next = now;
                }
            }
        }
    }
    node.log(LogLevel::Info, "stopped");
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            rosnode::errln!("disturbance: {message}");
            ExitCode::FAILURE
        }
    }
}

//! The node's parameters: the plant library's `PlantConfig` beside the node's own `run.*` group.

use params::{ConfigError, ParamError, ParameterSet, Validate, require_positive};
use plant_sim::params::PlantConfig;
use serde::Deserialize;
use std::path::PathBuf;

/// Default node name (`-r __node:=…` overrides it).
pub const NODE_NAME: &str = rosnode::topics::PLANT_SIM_NODE;

/// The parameter group this node keeps for itself; everything else belongs to `PlantConfig`.
pub const RUN_GROUP: &str = "run";

/// Largest accepted `duration_s`: stamps must stay representable as `builtin_interfaces/Time`
/// and `k · period` must stay exact on the nanosecond grid.
pub const MAX_DURATION_S: f64 = 1.0e6;

/// How the node follows time: the one definition all nodes share.
pub use rosnode::topics::TimeMode;

/// The `run.*` parameters.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    pub time_mode: TimeMode,
    /// Lockstep: the sim-time step; realtime: the loop period, s.
    pub control_period_s: f64,
    /// Lockstep: sim time to run; realtime: wall time to run, 0 = until stopped, s.
    pub duration_s: f64,
    /// Lockstep: also wait for the disturbance stamped `t_k` each period.
    pub wait_for_disturbance: bool,
    /// Realtime watchdog: a command (or disturbance) older than this is replaced by zero, s.
    pub command_timeout_s: f64,
    /// Where to write the trajectory CSV at the end (empty: nowhere).
    pub trajectory_csv: PathBuf,
    /// Lockstep: how long to wait for any one period's inputs before giving up, s.
    pub startup_timeout_s: f64,
    /// SCHED_FIFO priority of the node (1..=99), 0 = the default scheduler.
    pub realtime_priority: i32,
    /// Lock every page of the node in memory (mlockall).
    pub lock_memory: bool,
    /// Realtime: spin this long before each deadline instead of sleeping through it, µs.
    pub spin_us: u32,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            time_mode: TimeMode::Realtime,
            control_period_s: 0.001,
            duration_s: 0.0,
            wait_for_disturbance: false,
            command_timeout_s: 0.05,
            trajectory_csv: PathBuf::new(),
            startup_timeout_s: 30.0,
            realtime_priority: 0,
            lock_memory: false,
            spin_us: 0,
        }
    }
}

impl RunConfig {
    /// Number of lockstep periods: `round(duration / period)`, as `balancebot::runner` counts.
    pub fn periods(&self) -> usize {
        (self.duration_s / self.control_period_s).round() as usize
    }

    /// `realtime_priority`, `lock_memory`, `spin_us` together.
    pub fn realtime_options(&self) -> rosnode::rt::RealtimeOptions {
        rosnode::rt::RealtimeOptions::new(self.realtime_priority, self.lock_memory, self.spin_us)
    }

    pub fn trajectory_csv(&self) -> Option<&std::path::Path> {
        (!self.trajectory_csv.as_os_str().is_empty()).then_some(self.trajectory_csv.as_path())
    }
}

impl Validate for RunConfig {
    fn validate(&self) -> Result<(), ParamError> {
        require_positive("control_period_s", self.control_period_s)?;
        if self.control_period_s > 1.0 {
            return Err(ParamError::new(
                "control_period_s",
                format!("must be ≤ 1 s (got {})", self.control_period_s),
            ));
        }
        if !(self.duration_s.is_finite() && (0.0..=MAX_DURATION_S).contains(&self.duration_s)) {
            return Err(ParamError::new(
                "duration_s",
                format!("must be in [0, {MAX_DURATION_S}] (got {})", self.duration_s),
            ));
        }
        if self.time_mode == TimeMode::Lockstep && self.periods() == 0 {
            return Err(ParamError::new(
                "duration_s",
                format!(
                    "lockstep needs at least one period: duration_s ≥ control_period_s / 2 (got {})",
                    self.duration_s
                ),
            ));
        }
        require_positive("command_timeout_s", self.command_timeout_s)?;
        require_positive("startup_timeout_s", self.startup_timeout_s)?;
        self.realtime_options().validate()
    }
}

/// Everything the node is configured with.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeConfig {
    pub plant: PlantConfig,
    pub run: RunConfig,
}

impl NodeConfig {
    /// Reads both sections of `node` from `parameters`; errors name the file and the key.
    pub fn read(parameters: &ParameterSet, node: &str) -> Result<NodeConfig, ConfigError> {
        let plant: PlantConfig = parameters.read_excluding(node, "", &[RUN_GROUP])?;
        let run: RunConfig = parameters.read(node, RUN_GROUP)?;
        Ok(NodeConfig { plant, run })
    }
}

/// `--help` text after the usage line.
pub const LONG_ABOUT: &str = "\
balancebot's plant simulator as a ROS 2 node: integrates the two-wheeled robot (plant_sim \
library, RK4) and publishes its ground-truth state, an IMU and wheel joint states.

TOPICS (relative names, remappable with --ros-args -r from:=to)
  publishes  state           balancebot_msgs/msg/StateEstimate  reliable, keep-last 10
             imu             sensor_msgs/msg/Imu                best-effort, keep-last 5 (frame imu_link)
             joint_states    sensor_msgs/msg/JointState         best-effort, keep-last 5
             clock           rosgraph_msgs/msg/Clock            reliable, keep-last 1 (lockstep only)
  subscribes voltage_command balancebot_msgs/msg/VoltageCommand reliable, keep-last 10
             disturbance     balancebot_msgs/msg/AppliedDisturbance reliable, keep-last 10

TIME MODES
  lockstep  per period k: publish state, clock=t_k, imu, joint_states stamped t_k; wait for the
            voltage_command stamped t_k (and the disturbance stamped t_k when
            run.wait_for_disturbance), re-sending clock and state every 100 ms while waiting;
            hold them over [t_k, t_k+period) and integrate. Reproduces `balancebot sim`.
  realtime  holds the initial state (published every period, not integrated) until the first
            command, then a fixed-rate wall-clock loop from there; applies the newest command
            unless it is older than run.command_timeout_s (then 0 V). Stamps are the system
            time at the first command plus the plant's time.
  Realtime runs its loop on its own thread (absolute deadlines on CLOCK_MONOTONIC, no
  allocation, no DDS call); the main thread publishes and takes the inputs. A publish never
  waits for a subscriber (reliable topics: a full send window drops the sample, counted).
  Prints `balancebot-ready <node>` on stdout when the first command arrives, and at the end a
  `balancebot-timing {json}` line (realtime: cycles, missed deadlines, wake-up latency, each
  publisher's calls, drops and longest call) and one summary line. SIGINT/SIGTERM stop the
  loop (the CSV is still written), exit 0.

PARAMETERS (--ros-args --params-file FILE -p key:=value, node `plant_sim`)
  run.time_mode            lockstep | realtime                         [realtime]
  run.control_period_s     lockstep step / realtime loop period, s     [0.001]
  run.duration_s           run length, s (realtime: 0 = until stopped) [0]
  run.wait_for_disturbance lockstep: wait for the disturbance too      [false]
  run.command_timeout_s    realtime watchdog, s                        [0.05]
  run.trajectory_csv       write t,x,x_dot,theta,theta_dot,voltage here [\"\"]
  run.startup_timeout_s    lockstep: give up waiting for a period's inputs after, s [30]
  run.realtime_priority    SCHED_FIFO priority 1..99 of the node's threads, 0 = default [0]
  run.lock_memory          mlockall: no page of the node is swapped out [false]
  run.spin_us              realtime: spin this long before each deadline, µs (≤ 500) [0]
  model (nonlinear | paper-linear), integration_step_s, voltage_saturation, voltage_limit_v,
  viscous_friction_n_s_per_m, initial_state.{position_m, velocity_m_s, tilt_rad,
  tilt_rate_rad_s}, robot.*: the plant_sim library's PlantConfig.

DDS: ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE (LOCALHOST keeps discovery on loopback),
ROS_STATIC_PEERS.";

#[cfg(test)]
mod tests {
    use super::*;

    fn read(yaml: &str) -> Result<NodeConfig, ConfigError> {
        let mut set = ParameterSet::new();
        set.load_str(yaml, "test.yaml")?;
        NodeConfig::read(&set, NODE_NAME)
    }

    #[test]
    fn defaults_are_realtime_at_one_kilohertz() {
        let config = read("plant_sim:\n  ros__parameters: {}\n").unwrap();
        assert_eq!(config.run, RunConfig::default());
        assert_eq!(config.plant, PlantConfig::default());
        assert_eq!(config.run.trajectory_csv(), None);
    }

    #[test]
    fn both_sections_read_side_by_side() {
        let config = read(
            "plant_sim:\n  ros__parameters:\n    initial_state: {tilt_rad: 0.1}\n    run: {time_mode: lockstep, duration_s: 0.5, trajectory_csv: /tmp/a.csv}\n",
        )
        .unwrap();
        assert_eq!(config.plant.initial_state.tilt_rad, 0.1);
        assert_eq!(config.run.time_mode, TimeMode::Lockstep);
        assert_eq!(config.run.periods(), 500);
        assert_eq!(
            config.run.trajectory_csv(),
            Some(std::path::Path::new("/tmp/a.csv"))
        );
    }

    #[test]
    fn bad_keys_name_the_file_and_key() {
        for (yaml, key) in [
            ("run: {time_mode: sometimes}", "run.time_mode"),
            ("run: {control_period_s: -1}", "run.control_period_s"),
            ("run: {bogus: 1}", "run.bogus"),
            ("run: {time_mode: lockstep}", "run.duration_s"),
            ("run: {command_timeout_s: 0}", "run.command_timeout_s"),
            ("integration_step_s: 1.0", "integration_step_s"),
            ("run: {realtime_priority: 100}", "run.realtime_priority"),
            ("run: {realtime_priority: -3}", "run.realtime_priority"),
            ("run: {spin_us: 900}", "run.spin_us"),
        ] {
            let text = format!("plant_sim:\n  ros__parameters:\n    {yaml}\n");
            let error = read(&text).unwrap_err().to_string();
            assert!(
                error.contains("test.yaml") && error.contains(key),
                "{yaml}: {error}"
            );
            assert!(!error.contains('\n'), "{error}");
        }
    }
}

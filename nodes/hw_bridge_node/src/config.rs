//! The bridge's parameters (node `hw_bridge`): serial port, estimator, safety, HIL and `run.*`.

use hw_bridge::estimator::{EstimatorConfig, TiltFilterKind};
use hw_bridge::safety::SafetyConfig;
use params::{ConfigError, ParamError, ParameterSet, Validate, require_positive};
use rosnode::topics::TimeMode;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Default node name (`-r __node:=…` overrides it).
pub const NODE_NAME: &str = rosnode::topics::HW_BRIDGE_NODE;

/// Largest accepted `run.duration_s`, as plant_sim's.
pub const MAX_DURATION_S: f64 = 1.0e6;

/// The `run.*` keys plant_sim takes in realtime mode, so a launcher can hand both the same.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Must be `realtime`: hardware cannot be stepped in sim time.
    pub time_mode: TimeMode,
    /// Period of `state` and of the motor-command refresh, s (the telemetry topics at most).
    pub control_period_s: f64,
    /// Wall time to run once connected, 0 = until stopped, s.
    pub duration_s: f64,
    /// Accepted for plant_sim compatibility; a realtime plant never waits.
    pub wait_for_disturbance: bool,
    /// Where to write the estimated trajectory CSV at the end (empty: nowhere).
    pub trajectory_csv: PathBuf,
    /// SCHED_FIFO priority of the node (1..=99), 0 = the default scheduler.
    pub realtime_priority: i32,
    /// Lock every page of the node in memory (mlockall).
    pub lock_memory: bool,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            time_mode: TimeMode::Realtime,
            control_period_s: 0.001,
            duration_s: 0.0,
            wait_for_disturbance: false,
            trajectory_csv: PathBuf::new(),
            realtime_priority: 0,
            lock_memory: false,
        }
    }
}

impl RunConfig {
    /// `realtime_priority` and `lock_memory` (the bridge waits on its port and its readers,
    /// not on a clock alone: it has no spin).
    pub fn realtime_options(&self) -> rosnode::rt::RealtimeOptions {
        rosnode::rt::RealtimeOptions::new(self.realtime_priority, self.lock_memory, 0)
    }

    pub fn trajectory_csv(&self) -> Option<&Path> {
        (!self.trajectory_csv.as_os_str().is_empty()).then_some(self.trajectory_csv.as_path())
    }
}

impl Validate for RunConfig {
    fn validate(&self) -> Result<(), ParamError> {
        if self.time_mode == TimeMode::Lockstep {
            return Err(ParamError::new(
                "time_mode",
                "hw_bridge runs on the wall clock only: lockstep needs a simulated plant (use plant_sim), set realtime",
            ));
        }
        require_positive("control_period_s", self.control_period_s)?;
        if self.control_period_s > 0.1 {
            return Err(ParamError::new(
                "control_period_s",
                format!(
                    "must be ≤ 0.1 s: the MCU's command watchdog is 0.1 s (got {})",
                    self.control_period_s
                ),
            ));
        }
        if !(self.duration_s.is_finite() && (0.0..=MAX_DURATION_S).contains(&self.duration_s)) {
            return Err(ParamError::new(
                "duration_s",
                format!("must be in [0, {MAX_DURATION_S}] (got {})", self.duration_s),
            ));
        }
        self.realtime_options().validate()
    }
}

/// Hardware-in-the-loop options (only meaningful against `mcu_emulator`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HilConfig {
    /// Forward `disturbance` messages (body force, pitch torque) to the MCU as the HIL-only
    /// ExternalInput frame; real firmware ignores it, so this is off by default.
    pub forward_disturbance: bool,
}

impl Validate for HilConfig {
    fn validate(&self) -> Result<(), ParamError> {
        Ok(())
    }
}

/// How often the telemetry topics go out: `imu` and `joint_states` are for tools (ros2 bag,
/// rviz, `balancebot analyze`), not for the loop, which closes on `state` (every period). Each
/// publish costs the loop three system calls and wakes RustDDS's event loop thread, read or not.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TelemetryConfig {
    /// `imu` rate, Hz; published with a state, so 0 (or a rate at or above
    /// 1/run.control_period_s) publishes it with every state.
    pub imu_rate_hz: f64,
    /// `joint_states` rate, Hz (as `imu_rate_hz`).
    pub joint_states_rate_hz: f64,
}

impl Default for TelemetryConfig {
    fn default() -> Self {
        TelemetryConfig {
            imu_rate_hz: DEFAULT_TELEMETRY_RATE_HZ,
            joint_states_rate_hz: DEFAULT_TELEMETRY_RATE_HZ,
        }
    }
}

/// Default of both telemetry rates: with every state, as plant_sim publishes them. 100 Hz
/// saves the loop 5,000 system calls a second at 1 kHz, but no CPU that hw_loop_bench could
/// tell from its noise (BENCHMARKS.md), so the default stays what users see from plant_sim.
pub const DEFAULT_TELEMETRY_RATE_HZ: f64 = 0.0;

impl TelemetryConfig {
    /// The grid period of a telemetry rate, s: 0 (every state) for 0 Hz.
    pub fn period_s(rate_hz: f64) -> f64 {
        if rate_hz > 0.0 { 1.0 / rate_hz } else { 0.0 }
    }
}

impl Validate for TelemetryConfig {
    fn validate(&self) -> Result<(), ParamError> {
        for (key, value) in [
            ("imu_rate_hz", self.imu_rate_hz),
            ("joint_states_rate_hz", self.joint_states_rate_hz),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ParamError::new(
                    key,
                    format!(
                        "must be a rate ≥ 0 Hz (0 or at least 1/run.control_period_s: with every state; got {value})"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Everything under node `hw_bridge`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BridgeConfig {
    /// Serial device (or a symlink to one, e.g. mcu_emulator's `--link`).
    pub port: String,
    /// UART baud rate (ignored by USB CDC and pseudo-terminals).
    pub baud: u32,
    /// Tilt filter: `kalman` | `complementary`.
    pub estimator: TiltFilterKind,
    /// Arm once (the first time) the link is up, the estimator calibrated, the robot upright and
    /// voltage commands arriving.
    pub arm_on_start: bool,
    /// Period of `hw_bridge/status`, s (faults are published at once besides).
    pub status_period_s: f64,
    /// Period of the HostHeartbeat frame, s (protocol: ≥ 10 Hz).
    pub heartbeat_period_s: f64,
    /// Sensor scales, filter tunings, odometry, calibration (`estimation.filter` is `estimator`).
    pub estimation: EstimatorConfig,
    pub safety: SafetyConfig,
    pub hil: HilConfig,
    pub telemetry: TelemetryConfig,
    pub run: RunConfig,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        BridgeConfig {
            port: String::new(),
            baud: 921_600,
            estimator: TiltFilterKind::Kalman,
            arm_on_start: false,
            status_period_s: 0.05,
            heartbeat_period_s: 0.05,
            estimation: EstimatorConfig::default(),
            safety: SafetyConfig::default(),
            hil: HilConfig::default(),
            telemetry: TelemetryConfig::default(),
            run: RunConfig::default(),
        }
    }
}

impl Validate for BridgeConfig {
    fn validate(&self) -> Result<(), ParamError> {
        if self.port.trim().is_empty() {
            return Err(ParamError::new(
                "port",
                "must name the serial device, e.g. /dev/ttyACM0 or mcu_emulator's --link path",
            ));
        }
        if self.baud == 0 {
            return Err(ParamError::new("baud", "must be > 0 (e.g. 921600)"));
        }
        require_positive("status_period_s", self.status_period_s)?;
        require_positive("heartbeat_period_s", self.heartbeat_period_s)?;
        if self.heartbeat_period_s > 0.1 {
            return Err(ParamError::new(
                "heartbeat_period_s",
                format!(
                    "must be ≤ 0.1 s: the protocol asks for ≥ 10 Hz (got {})",
                    self.heartbeat_period_s
                ),
            ));
        }
        self.estimation
            .validate()
            .map_err(|e| e.within("estimation"))?;
        self.safety.validate().map_err(|e| e.within("safety"))?;
        self.hil.validate().map_err(|e| e.within("hil"))?;
        self.telemetry
            .validate()
            .map_err(|e| e.within("telemetry"))?;
        self.run.validate().map_err(|e| e.within("run"))
    }
}

impl BridgeConfig {
    /// Reads node `node` of `parameters`; errors name the file and the key, on one line.
    pub fn read(parameters: &ParameterSet, node: &str) -> Result<BridgeConfig, ConfigError> {
        if parameters
            .keys(node)
            .iter()
            .any(|k| k == "estimation.filter")
        {
            // two keys for one choice would let them disagree silently
            return Err(ConfigError::new(format!(
                "node {node}: estimation.filter: not a parameter; the filter is chosen by `estimator` (kalman | complementary)"
            )));
        }
        let mut config: BridgeConfig = parameters.read(node, "")?;
        config.estimation.filter = config.estimator;
        Ok(config)
    }

    /// The estimator's name as `hw_bridge/status` reports it.
    pub fn estimator_name(&self) -> &'static str {
        match self.estimator {
            TiltFilterKind::Kalman => "kalman",
            TiltFilterKind::Complementary => "complementary",
        }
    }
}

/// `--help` text after the usage line.
pub const LONG_ABOUT: &str = "\
balancebot's hardware bridge as a ROS 2 node: talks to the robot's microcontroller over a serial \
port (docs/protocol.md: COBS frames, CRC-32), estimates the state [x, ẋ, θ, θ̇] from the raw IMU \
and encoders, and stands in for plant_sim: same topics, types and QoS.

TOPICS (relative names, remappable with --ros-args -r from:=to)
  publishes  state            balancebot_msgs/msg/StateEstimate  reliable, keep-last 10 (the estimate)
             imu              sensor_msgs/msg/Imu                best-effort, keep-last 5 (calibrated, frame imu_link; telemetry.imu_rate_hz)
             joint_states     sensor_msgs/msg/JointState         best-effort, keep-last 5 (wheels relative to the ground; telemetry.joint_states_rate_hz)
             hw_bridge/status balancebot_msgs/msg/BridgeStatus   reliable, keep-last 10 (every status_period_s and on faults)
  subscribes voltage_command  balancebot_msgs/msg/VoltageCommand reliable, keep-last 10
             disturbance      balancebot_msgs/msg/AppliedDisturbance reliable, keep-last 10 (forwarded only with hil.forward_disturbance)
  services   hw_bridge/arm    std_srvs/srv/Trigger  arm (granted: link up, calibrated, |θ| ≤ safety.arm_max_tilt_rad)
             hw_bridge/disarm std_srvs/srv/Trigger  disarm (always)

SAFETY (nodes/hw_bridge/src/safety.rs) disarmed until an arm (service, or arm_on_start once:
  when calibrated, upright and voltage commands are arriving);
  command watchdog (safety.command_timeout_s → 0 V), link watchdog (safety.link_timeout_s →
  disarm, reopen the port with backoff safety.reconnect_initial_backoff_s → _max_backoff_s),
  tilt cutoff (safety.cutoff_tilt_rad → disarm), voltage limit (safety.voltage_limit_v), stale
  estimate → disarm. A bad frame is counted and dropped. Every disarm needs a new arm. Faults go
  to /rosout and hw_bridge/status.

LIFE CYCLE  opens `port`, calibrates the gyro while the robot is held still (~0.5 s), arms (see
  above), and prints `balancebot-ready hw_bridge` on stdout when the first voltage command after
  arming arrives. From then on it runs run.duration_s (0 = until stopped), records the estimated
  trajectory, and exits 0 after disarming; SIGINT/SIGTERM end it the same way.

PARAMETERS (--ros-args --params-file FILE -p key:=value, node `hw_bridge`; config/hw_bridge.yaml)
  port                     serial device or symlink (required)
  baud                     UART baud rate                                  [921600]
  estimator                kalman | complementary                          [kalman]
  arm_on_start             arm once calibrated, upright, commands arriving [false]
  status_period_s          hw_bridge/status period, s                      [0.05]
  heartbeat_period_s       HostHeartbeat period, s (≤ 0.1)                 [0.05]
  hil.forward_disturbance  send disturbance as the HIL-only frame          [false]
  telemetry.imu_rate_hz    imu rate, Hz (0 or ≥ 1/run.control_period_s: with every state) [0]
  telemetry.joint_states_rate_hz  joint_states rate, Hz (as imu_rate_hz)   [0]
  run.time_mode            realtime only (lockstep is refused)             [realtime]
  run.control_period_s     state publication / command refresh period, s   [0.001]
  run.duration_s           run length after connecting, s (0 = forever)    [0]
  run.wait_for_disturbance accepted, ignored (realtime never waits)        [false]
  run.trajectory_csv       write t,x,x_dot,theta,theta_dot,voltage here    [\"\"]
  run.realtime_priority    SCHED_FIFO priority 1..99 of the node's threads, 0 = default [0]
  run.lock_memory          mlockall: no page of the node is swapped out     [false]
  safety.*                 arm_max_tilt_rad, cutoff_tilt_rad, command_timeout_s, link_timeout_s,
                           estimate_timeout_s, voltage_limit_v, reconnect_initial_backoff_s,
                           reconnect_max_backoff_s, mcu_arm_grace_s
  estimation.*             imu.{accel_range,gyro_range}, kalman.*, complementary.*,
                           odometry.{encoder.{counts_per_revolution,wheel_radius_m},velocity_cutoff_hz},
                           calibration.*, max_sample_gap_s

DDS: ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE (LOCALHOST keeps discovery on loopback),
ROS_STATIC_PEERS.";

#[cfg(test)]
mod tests {
    use super::*;

    fn read(yaml: &str) -> Result<BridgeConfig, ConfigError> {
        let mut set = ParameterSet::new();
        set.load_str(
            &format!("hw_bridge:\n  ros__parameters:\n    {yaml}\n"),
            "test.yaml",
        )?;
        BridgeConfig::read(&set, NODE_NAME)
    }

    #[test]
    fn the_config_file_is_valid_and_holds_the_defaults() {
        let mut set = ParameterSet::new();
        set.load_str(balancebot_config::HW_BRIDGE.text, "hw_bridge.yaml")
            .unwrap();
        set.set_override(NODE_NAME, "port", "/dev/ttyACM0").unwrap();
        let config = BridgeConfig::read(&set, NODE_NAME).unwrap();
        let defaults = BridgeConfig {
            port: "/dev/ttyACM0".into(),
            ..BridgeConfig::default()
        };
        assert_eq!(config, defaults);
    }

    #[test]
    fn estimator_selects_the_filter() {
        let config = read("{port: /dev/x, estimator: complementary}").unwrap();
        assert_eq!(config.estimation.filter, TiltFilterKind::Complementary);
        assert_eq!(config.estimator_name(), "complementary");
    }

    #[test]
    fn bad_keys_name_the_file_and_key() {
        for (yaml, key) in [
            ("{port: ''}", "port"),
            (
                "{port: /dev/x, run: {time_mode: lockstep}}",
                "run.time_mode",
            ),
            (
                "{port: /dev/x, run: {control_period_s: 0}}",
                "run.control_period_s",
            ),
            ("{port: /dev/x, estimator: luenberger}", "estimator"),
            (
                "{port: /dev/x, safety: {cutoff_tilt_rad: 0.1}}",
                "safety.arm_max_tilt_rad",
            ),
            ("{port: /dev/x, bogus: 1}", "bogus"),
            (
                "{port: /dev/x, heartbeat_period_s: 1.0}",
                "heartbeat_period_s",
            ),
            (
                "{port: /dev/x, telemetry: {imu_rate_hz: -0.1}}",
                "telemetry.imu_rate_hz",
            ),
            (
                "{port: /dev/x, telemetry: {imu_rate_hz: .inf}}",
                "telemetry.imu_rate_hz",
            ),
            (
                "{port: /dev/x, telemetry: {joint_states_rate_hz: -5.0}}",
                "telemetry.joint_states_rate_hz",
            ),
            (
                "{port: /dev/x, telemetry: {imu_rate_hz: .nan}}",
                "telemetry.imu_rate_hz",
            ),
            (
                "{port: /dev/x, telemetry: {imu_rate_hz: fast}}",
                "telemetry.imu_rate_hz",
            ),
        ] {
            let error = read(yaml).unwrap_err().to_string();
            assert!(
                error.contains("test.yaml") && error.contains(key),
                "{yaml}: {error}"
            );
            assert!(!error.contains('\n'), "{error}");
        }
        let twice = read("{port: /dev/x, estimation: {filter: kalman}}")
            .unwrap_err()
            .to_string();
        assert!(twice.contains("estimation.filter"), "{twice}");
        let lockstep = read("{port: /dev/x, run: {time_mode: lockstep}}")
            .unwrap_err()
            .to_string();
        assert!(lockstep.contains("realtime"), "{lockstep}");
    }
}

//! The topics, services and lockstep contract that balancebot's nodes share.
//!
//! | name (relative, remappable) | type | QoS | publisher → subscribers |
//! |---|---|---|---|
//! | `clock` | `rosgraph_msgs/msg/Clock` | [`qos::clock_publisher`] / [`qos::clock_subscription`] | plant_sim (lockstep only) → disturbance, recorder, ROS tools |
//! | `state` | `balancebot_msgs/msg/StateEstimate` | [`qos::reliable`] | plant_sim (ground truth) or hw_bridge (estimate) → controller |
//! | `imu` | `sensor_msgs/msg/Imu` | [`qos::sensor_data`] | plant_sim / hw_bridge → anyone |
//! | `joint_states` | `sensor_msgs/msg/JointState` | [`qos::sensor_data`] | plant_sim / hw_bridge → anyone |
//! | `voltage_command` | `balancebot_msgs/msg/VoltageCommand` | [`qos::reliable`] | controller → plant_sim / hw_bridge |
//! | `disturbance` | `balancebot_msgs/msg/AppliedDisturbance` | [`qos::disturbance`] | disturbance → plant_sim (and the controller, for a position offset) |
//! | `controller/status` | `balancebot_msgs/msg/ControllerStatus` | [`qos::status`] | controller → anyone |
//! | `hw_bridge/status` | `balancebot_msgs/msg/BridgeStatus` | [`qos::status`] | hw_bridge → anyone |
//! | service `controller/set_strategy` | `balancebot_msgs/srv/SetStrategy` | services | → controller |
//! | service `disturbance/trigger` | `std_srvs/srv/Trigger` | services | → disturbance |
//! | services `hw_bridge/arm`, `hw_bridge/disarm` | `std_srvs/srv/Trigger` | services | → hw_bridge |
//!
//! # Lockstep (sim time)
//! One control period per command, so a run is as fast as the loop can go and two runs give
//! identical data:
//! 1. plant_sim publishes `state` (stamp `t_k`), then `clock` = `t_k`, `imu`, `joint_states`
//!    (`state` first: the controller's answer is the longer way back. The order of the samples
//!    changes no data: every answer below is matched by its stamp);
//! 2. the controller answers each new `state` stamp with one `voltage_command` carrying the same
//!    stamp (a repeated stamp gets the cached answer, so a re-sent state never advances the
//!    controller's internal state twice);
//! 3. the disturbance node publishes one `disturbance` stamped `t_k` (the profile's value at
//!    `t_k`) for every period, following `clock`: at the latest in answer to tick `t_k`, usually
//!    in batches up to `run.lookahead_s` ahead (at most [`MAX_DISTURBANCE_LOOKAHEAD_PERIODS`]),
//!    so that the plant seldom waits for it;
//! 4. plant_sim waits for the command stamped `t_k` (and, when told a disturbance node runs,
//!    for the disturbance stamped `t_k`, which may have come early), holds both over `[t_k, t_k + period)`, integrates, and
//!    goes on with `t_{k+1}`. While it waits it re-sends `clock` and `state` every
//!    [`LOCKSTEP_RESEND`], because samples written before discovery completes are lost.
//!
//! This is the in-process runner's loop (`balancebot::runner`) spread over processes, so a
//! lockstep run over DDS reproduces `balancebot sim` exactly.
//!
//! # Realtime (wall clock)
//! 1. plant_sim holds its initial state (published every period with wall-clock stamps, not
//!    integrated) until the first `voltage_command` arrives, then integrates at its fixed rate
//!    under the newest command, publishing `state`, `imu`, `joint_states` each period;
//! 2. the controller answers each `state` sample with one `voltage_command` carrying its stamp
//!    as soon as it arrives (the plant's stamps are unique: one command per state). It commands nothing before its first state; once the
//!    newest state is older than `run.stale_state_periods` periods it commands zero every
//!    period (stamped with that newest state's stamp) and says why in `controller/status`.

use serde::Deserialize;
use std::time::Duration;

/// How a node follows time (`run.time_mode`): `lockstep` follows the contract above (sim time,
/// one control period per command), `realtime` runs fixed-rate loops on the wall clock.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TimeMode {
    Lockstep,
    #[default]
    Realtime,
}

pub const CLOCK: &str = "clock";
pub const STATE: &str = "state";
pub const IMU: &str = "imu";
pub const JOINT_STATES: &str = "joint_states";
pub const VOLTAGE_COMMAND: &str = "voltage_command";
pub const DISTURBANCE: &str = "disturbance";
pub const CONTROLLER_STATUS: &str = "controller/status";
pub const BRIDGE_STATUS: &str = "hw_bridge/status";
pub const ARM_BRIDGE: &str = "hw_bridge/arm";
pub const DISARM_BRIDGE: &str = "hw_bridge/disarm";
pub const SET_STRATEGY: &str = "controller/set_strategy";
pub const TRIGGER_DISTURBANCE: &str = "disturbance/trigger";

/// The most control periods a lockstep disturbance node publishes ahead of the newest tick; a
/// plant keeps up to twice as many early disturbances.
pub const MAX_DISTURBANCE_LOOKAHEAD_PERIODS: usize = 250;

/// How often a lockstep plant re-sends its current clock and state while it waits.
pub const LOCKSTEP_RESEND: Duration = Duration::from_millis(100);

/// Wheel joint names in `joint_states`.
pub const WHEEL_JOINTS: [&str; 2] = ["left_wheel_joint", "right_wheel_joint"];

/// The line a node prints on stdout once it is ready (its endpoints matched), for launchers.
pub const READY_LINE_PREFIX: &str = "balancebot-ready";

//! The topics, services and lockstep contract that balancebot's nodes share: one DDS-free home
//! for the names, types and QoS class of every topic, which the nodes (through `rosnode`, which
//! maps each [`QosClass`] to its profile), the recorder's catalogue, the CLI's bags and the
//! launcher all read. A new topic is one row of [`TOPICS`].
//!
//! | name (relative, remappable) | type | QoS | publisher → subscribers |
//! |---|---|---|---|
//! | `clock` | `rosgraph_msgs/msg/Clock` | reliable keep-last 1 published, best-effort read (rclcpp's ClockQoS) | plant_sim (lockstep only) → disturbance, recorder, ROS tools |
//! | `state` | `balancebot_msgs/msg/StateEstimate` | reliable, keep-last 10 | plant_sim (ground truth) or hw_bridge (estimate) → controller |
//! | `imu` | `sensor_msgs/msg/Imu` | sensor data: best-effort, keep-last 5 | plant_sim / hw_bridge → anyone |
//! | `joint_states` | `sensor_msgs/msg/JointState` | sensor data | plant_sim / hw_bridge → anyone |
//! | `voltage_command` | `balancebot_msgs/msg/VoltageCommand` | reliable, keep-last 10 | controller → plant_sim / hw_bridge |
//! | `disturbance` | `balancebot_msgs/msg/AppliedDisturbance` | reliable, keep-last 510 (a lookahead batch) | disturbance → plant_sim (and the controller, for a position offset) |
//! | `controller/status` | `balancebot_msgs/msg/ControllerStatus` | reliable status | controller → anyone |
//! | `hw_bridge/status` | `balancebot_msgs/msg/BridgeStatus` | reliable status | hw_bridge → anyone |
//! | service `controller/set_strategy` | `balancebot_msgs/srv/SetStrategy` | services | → controller |
//! | service `disturbance/trigger` | `std_srvs/srv/Trigger` | services | → disturbance |
//! | services `hw_bridge/arm`, `hw_bridge/disarm` | `std_srvs/srv/Trigger` | services | → hw_bridge |
//!
//! # Publishing on a control path never waits for a reader
//! Every reliable writer a node creates returns at once when its send window is full
//! (`WhenFull::Fail`: the sample is dropped and counted) and has a window of 65,536 samples
//! (`rosnode::qos::RELIABLE_SEND_WINDOW`): at 1 kHz that is 65 s, longer than any DDS
//! participant lease (RustDDS 50 s, Fast DDS 20 s, Cyclone 10 s), so a reader that stopped
//! acknowledging (SIGSTOPped, killed, gone from the Wi-Fi) should be dropped by discovery
//! before the window fills, and the live readers keep every sample (the test below covers
//! 12 s of a dead reader, not a full lease). Why not best-effort for `state` and
//! `voltage_command`: reliable is what rclcpp's defaults (and `ros2 topic echo`) match, and
//! reliable repair over a lossy link costs the loop nothing now. Measured
//! (`tests/tests/loop_stalls.rs`): with ros2-client's default instead (wait up to 100 ms,
//! RustDDS's 8,192-sample window), two reliable readers SIGSTOPped then SIGKILLed stalled
//! plant_sim's `state` publish 100–1,155 ms per call with 378 samples dropped in a 14 s run,
//! and hw_bridge's 100 ms with 85 dropped; with this choice no sample is dropped and no publish
//! waits for the readers, on plant_sim, hw_bridge and the controller (the test runs them with a
//! 1,000-sample window, which the stopped readers fill, so the writers replace themselves; see
//! below). How long the calls take beside a baseline without stopped readers, against the 1 ms
//! goal, is in BENCHMARKS.md ("Readers that stop acknowledging").
//!
//! A reader that is alive but slower than the writer (a workstation behind a link capped below
//! the telemetry rate) is never dropped by its lease and fills any window: measured over a
//! 1 Mbit/s cap with the workstation's recorder reliable, the robot's `state` window was full
//! 65 s in, every later `state` went to nobody and the robot, its controller on board, fell.
//! So the loop's writers (`state` of plant_sim and hw_bridge, the controller's
//! `voltage_command`) replace themselves when their window is full
//! (`rosnode::LoopPublisher::publish_renewing`): the slow reader loses its backlog and matches
//! the new writer, the local readers miss a few periods (measured: no state dropped, the robot
//! up through 80 s of the cap). `BALANCEBOT_RELIABLE_SEND_WINDOW` sets the window (samples);
//! docs/deployment.md runs the robot with 10,000 (10 s at 1 kHz), which also bounds what a
//! long partition leaves to repair.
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

use crate::RosMessage;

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

/// The default node names (each remappable with `-r __node:=…`), which are also the sections of
/// a parameter file.
pub const PLANT_SIM_NODE: &str = "plant_sim";
pub const CONTROLLER_NODE: &str = "controller";
pub const DISTURBANCE_NODE: &str = "disturbance";
pub const RECORDER_NODE: &str = "recorder";
pub const HW_BRIDGE_NODE: &str = "hw_bridge";

/// The QoS a topic's publishers offer (rosnode turns each into its profile).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QosClass {
    /// Reliable, volatile, keep-last 10.
    Reliable,
    /// rclcpp's sensor-data profile: best-effort, volatile, keep-last 5.
    SensorData,
    /// `clock`: reliable keep-last 1 published, read best-effort.
    Clock,
    /// `disturbance`: reliable, deep enough for a lookahead batch.
    Disturbance,
    /// Status topics: reliable.
    Status,
}

impl QosClass {
    /// Publishers of this class are best-effort (what a bag's offered QoS records).
    pub fn best_effort(self) -> bool {
        self == QosClass::SensorData
    }
}

/// One topic of the contract.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Topic {
    /// Name relative to the node's namespace (remappable), e.g. `controller/status`.
    pub name: &'static str,
    /// ROS 2 type, e.g. `sensor_msgs/msg/Imu`.
    pub type_name: &'static str,
    pub qos: QosClass,
}

/// Every topic of the table above, `clock` first (it sets the log time of the others in a bag).
pub const TOPICS: [Topic; 8] = [
    Topic {
        name: CLOCK,
        type_name: crate::rosgraph_msgs::Clock::TYPE_NAME,
        qos: QosClass::Clock,
    },
    Topic {
        name: STATE,
        type_name: crate::StateEstimate::TYPE_NAME,
        qos: QosClass::Reliable,
    },
    Topic {
        name: IMU,
        type_name: crate::sensor_msgs::Imu::TYPE_NAME,
        qos: QosClass::SensorData,
    },
    Topic {
        name: JOINT_STATES,
        type_name: crate::sensor_msgs::JointState::TYPE_NAME,
        qos: QosClass::SensorData,
    },
    Topic {
        name: VOLTAGE_COMMAND,
        type_name: crate::VoltageCommand::TYPE_NAME,
        qos: QosClass::Reliable,
    },
    Topic {
        name: DISTURBANCE,
        type_name: crate::AppliedDisturbance::TYPE_NAME,
        qos: QosClass::Disturbance,
    },
    Topic {
        name: CONTROLLER_STATUS,
        type_name: crate::ControllerStatus::TYPE_NAME,
        qos: QosClass::Status,
    },
    Topic {
        name: BRIDGE_STATUS,
        type_name: crate::BridgeStatus::TYPE_NAME,
        qos: QosClass::Status,
    },
];

/// The topic called `name` (relative or absolute), if it is one of the contract's.
pub fn topic(name: &str) -> Option<&'static Topic> {
    let relative = name.trim_start_matches('/');
    TOPICS.iter().find(|t| t.name == relative)
}

/// The most control periods a lockstep disturbance node publishes ahead of the newest tick; a
/// plant keeps up to twice as many early disturbances.
pub const MAX_DISTURBANCE_LOOKAHEAD_PERIODS: usize = 250;

/// How often a lockstep plant re-sends its current clock and state while it waits, ms.
pub const LOCKSTEP_RESEND_MS: u64 = 100;

/// Wheel joint names in `joint_states`.
pub const WHEEL_JOINTS: [&str; 2] = ["left_wheel_joint", "right_wheel_joint"];

/// Frame of the state and the wheel joints (the robot's base).
pub const STATE_FRAME: &str = "base_link";
/// Frame of the IMU, fixed to the body.
pub const IMU_FRAME: &str = "imu_link";

/// The `state` message of a state `[x, ẋ, θ, θ̇]` (m, m/s, rad, rad/s), in [`STATE_FRAME`]:
/// what plant_sim (the ground truth) and hw_bridge (its estimate) publish alike.
pub fn state_message(
    stamp: crate::builtin_interfaces::Time,
    position_m: f64,
    velocity_m_s: f64,
    tilt_rad: f64,
    tilt_rate_rad_s: f64,
) -> crate::StateEstimate {
    crate::StateEstimate {
        header: crate::std_msgs::Header::new(stamp, STATE_FRAME),
        position: position_m,
        velocity: velocity_m_s,
        tilt: tilt_rad,
        tilt_rate: tilt_rate_rad_s,
    }
}

/// Both wheels' `joint_states`: angle `x / r` (rad) and rate `ẋ / r` (rad/s), no effort. Both
/// wheels turn together because the motion is planar.
pub fn wheel_joint_states(
    stamp: crate::builtin_interfaces::Time,
    position_m: f64,
    velocity_m_s: f64,
    wheel_radius_m: f64,
) -> crate::sensor_msgs::JointState {
    crate::sensor_msgs::JointState {
        header: crate::std_msgs::Header::new(stamp, STATE_FRAME),
        name: WHEEL_JOINTS.iter().map(|name| name.to_string()).collect(),
        position: vec![position_m / wheel_radius_m; WHEEL_JOINTS.len()],
        velocity: vec![velocity_m_s / wheel_radius_m; WHEEL_JOINTS.len()],
        effort: Vec::new(),
    }
}

/// The line a node prints on stdout once it is ready (its endpoints matched), for launchers.
pub const READY_LINE_PREFIX: &str = "balancebot-ready";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_relative() {
        for (i, a) in TOPICS.iter().enumerate() {
            assert!(!a.name.starts_with('/'), "{}", a.name);
            assert!(
                TOPICS[i + 1..].iter().all(|b| b.name != a.name),
                "{}",
                a.name
            );
        }
        assert_eq!(
            topic("/controller/status").unwrap().type_name,
            "balancebot_msgs/msg/ControllerStatus"
        );
        assert!(topic("/tf").is_none());
    }
}

//! Package `balancebot_msgs`: the project's own messages (units in `msgs/balancebot_msgs/msg/*.msg`).

use crate::std_msgs::Header;
use crate::type_names::{ros_message, ros_service};
use serde::{Deserialize, Serialize};

/// The state `[x, ẋ, θ, θ̇]`; `header.stamp` is the time it holds at.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StateEstimate {
    pub header: Header,
    /// Wheel-axle position, forward positive (m).
    pub position: f64,
    /// m/s.
    pub velocity: f64,
    /// Tilt from upright, positive leaning forward (REP-103 pitch) (rad).
    pub tilt: f64,
    /// rad/s.
    pub tilt_rate: f64,
}
ros_message!(StateEstimate, "balancebot_msgs", "StateEstimate");

/// A motor command; `header.stamp` is the stamp of the state it answers.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VoltageCommand {
    pub header: Header,
    /// V, positive drives forward.
    pub voltage: f64,
    pub saturated: bool,
}
ros_message!(VoltageCommand, "balancebot_msgs", "VoltageCommand");

/// A disturbance as applied, split by injection point.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AppliedDisturbance {
    pub header: Header,
    pub profile: String,
    /// `body-force` | `pitch-torque` | `voltage` | `position-offset`.
    pub injection: String,
    pub value: f64,
    /// N.
    pub body_force: f64,
    /// N·m.
    pub pitch_torque: f64,
    /// V.
    pub voltage: f64,
    /// m.
    pub position_offset: f64,
}
ros_message!(AppliedDisturbance, "balancebot_msgs", "AppliedDisturbance");

/// The controller's state, once per step.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControllerStatus {
    pub header: Header,
    pub strategy: String,
    /// False while a safety cutoff holds zero.
    pub active: bool,
    pub cutoff_reason: String,
    pub saturated: bool,
    /// V.
    pub voltage: f64,
    /// NaN unless the strategy is SMC.
    pub sliding_surface: f64,
    pub fuzzy_activations: Vec<f64>,
    /// rad.
    pub tilt_reference: f64,
    /// Measured step period (s).
    pub loop_period: f64,
    /// s.
    pub compute_time: f64,
    pub rejected_inputs: u32,
    pub last_rejection: String,
    /// The controller's own diagnostics, names and values in parallel (e.g. `mpc_fallbacks`).
    pub diagnostic_names: Vec<String>,
    pub diagnostic_values: Vec<f64>,
}
ros_message!(ControllerStatus, "balancebot_msgs", "ControllerStatus");

/// The hardware bridge's arming, link and fault state (`hw_bridge/status`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BridgeStatus {
    pub header: Header,
    pub armed: bool,
    /// `up` | `connecting` | `down`.
    pub link: String,
    /// `calibrating` | `kalman` | `complementary`.
    pub estimator: String,
    /// `BridgeStatus::FAULT_*` bits raised since the previous status message.
    pub faults: u32,
    pub last_fault: String,
    /// The MCU's active fault bits (docs/protocol.md, section 7).
    pub mcu_faults: u32,
    pub bad_frames: u64,
    pub frames_ok: u64,
    /// s, NaN before the first command.
    pub command_age: f64,
    /// V.
    pub voltage: f64,
    pub reconnects: u32,
}
ros_message!(BridgeStatus, "balancebot_msgs", "BridgeStatus");

impl BridgeStatus {
    pub const FAULT_LINK_TIMEOUT: u32 = 1 << 0;
    pub const FAULT_LINK_CLOSED: u32 = 1 << 1;
    pub const FAULT_COMMAND_TIMEOUT: u32 = 1 << 2;
    pub const FAULT_TILT_CUTOFF: u32 = 1 << 3;
    pub const FAULT_VOLTAGE_LIMITED: u32 = 1 << 4;
    pub const FAULT_ESTIMATE_STALE: u32 = 1 << 5;
    pub const FAULT_BAD_FRAME: u32 = 1 << 6;
    pub const FAULT_MCU_FAULT: u32 = 1 << 7;
    pub const FAULT_MCU_DISARMED: u32 = 1 << 8;
    pub const FAULT_ARM_REFUSED: u32 = 1 << 9;
    pub const FAULT_NON_FINITE_COMMAND: u32 = 1 << 10;
}

/// `balancebot_msgs/srv/SetStrategy` (marker type naming the service).
#[derive(Clone, Copy, Debug)]
pub struct SetStrategy;

#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SetStrategyRequest {
    pub strategy: String,
}

#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SetStrategyResponse {
    pub success: bool,
    pub message: String,
}
ros_service!(
    SetStrategy,
    SetStrategyRequest,
    SetStrategyResponse,
    "balancebot_msgs",
    "SetStrategy"
);

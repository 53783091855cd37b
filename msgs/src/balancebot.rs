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
}
ros_message!(ControllerStatus, "balancebot_msgs", "ControllerStatus");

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

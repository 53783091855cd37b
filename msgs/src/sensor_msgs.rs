//! `sensor_msgs`: inertial measurements and joint states.

use crate::geometry_msgs::{Quaternion, Vector3};
use crate::std_msgs::Header;
use crate::type_names::ros_message;
use serde::{Deserialize, Serialize};

/// `sensor_msgs/msg/Imu`. Covariances are row-major 3×3; element 0 = -1 marks "not provided".
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Imu {
    pub header: Header,
    pub orientation: Quaternion,
    pub orientation_covariance: [f64; 9],
    pub angular_velocity: Vector3,
    pub angular_velocity_covariance: [f64; 9],
    pub linear_acceleration: Vector3,
    pub linear_acceleration_covariance: [f64; 9],
}
ros_message!(Imu, "sensor_msgs", "Imu");

/// The covariance that says "this estimate is not provided" (REP-145).
pub const COVARIANCE_NOT_PROVIDED: [f64; 9] = [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];

/// `sensor_msgs/msg/JointState`: parallel arrays, each empty or as long as `name`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}
ros_message!(JointState, "sensor_msgs", "JointState");

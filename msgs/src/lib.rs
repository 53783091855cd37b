//! balancebot's message types: the CDR wire layouts of every ROS 2 type the nodes exchange.
//!
//! One module per ROS 2 package; each struct lists its fields in `.msg` order, which is the CDR
//! order, and implements ros2-client's [`Message`] and [`RosMessage`] (its type names).
//! [`cdr`] encodes and decodes whole samples (encapsulation header included), and
//! [`ros2msg_schema`] gives the `ros2msg` schema text a rosbag2 writer stores.
//!
//! ```
//! use balancebot_msgs::{RosMessage, StateEstimate, cdr};
//! assert_eq!(StateEstimate::TYPE_NAME, "balancebot_msgs/msg/StateEstimate");
//! assert_eq!(StateEstimate::DDS_TYPE_NAME, "balancebot_msgs::msg::dds_::StateEstimate_");
//! let state = StateEstimate { tilt: 0.1, ..Default::default() };
//! let bytes = cdr::encode(&state).unwrap();
//! assert_eq!(cdr::decode::<StateEstimate>(&bytes).unwrap(), state);
//! ```

#[cfg(feature = "dds")]
pub use ros2_client::Message;

/// A message type: serde-encodable as CDR (ros2-client's `Message` when the `dds` feature is on).
#[cfg(not(feature = "dds"))]
pub trait Message: serde::Serialize + serde::de::DeserializeOwned {}

pub mod cdr;
mod schema;
mod type_names;

pub use schema::{ros2msg_schema, ros2msg_text};
pub use type_names::{RosMessage, RosService};

pub mod balancebot;
pub mod builtin_interfaces;
pub mod geometry_msgs;
pub mod rcl_interfaces;
pub mod rosgraph_msgs;
pub mod sensor_msgs;
pub mod std_msgs;
pub mod std_srvs;
pub mod topics;

pub use balancebot::{
    AppliedDisturbance, BridgeStatus, ControllerStatus, SetStrategy, SetStrategyRequest,
    SetStrategyResponse, StateEstimate, VoltageCommand,
};

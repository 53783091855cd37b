//! The ROS 2 plumbing every balancebot node binary shares: `--ros-args`, name resolution, DDS
//! participants that honour the ROS discovery variables, QoS profiles, parameters and `/rosout`.
//!
//! ```no_run
//! use balancebot_msgs::sensor_msgs::Imu;
//! let (mut node, _clap_args) = rosnode::RosNode::from_env("imu_publisher").unwrap();
//! let imu = node.publisher::<Imu>("imu", rosnode::qos::sensor_data()).unwrap();
//! imu.publish(Imu::default()).unwrap();
//! ```

pub mod args;
pub mod console;
pub mod discovery;
pub mod names;
mod node;
pub mod qos;
pub mod rt;
pub mod signals;
pub mod static_peers;
pub mod throttle;
pub mod topics;
mod wait;

pub use args::{ArgsError, ParamOverride, Remap, RosArgs};
pub use discovery::{DdsConfig, DiscoveryRange, EnvError};
pub use names::NameError;
pub use node::{
    LoopPublisher, NodeError, NodeSetup, PublishFailures, Published, RosNode, ServiceFraming,
    load_parameters,
};
pub use ros2_client::log::LogLevel;
pub use ros2_client::{Client, Publisher, Server, Subscription};
pub use signals::{StopFlag, stop_flag};

pub use wait::{MAX_SAMPLES_PER_DRAIN, Waiter, drain, receive, try_take};

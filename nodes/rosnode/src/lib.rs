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
pub mod discovery;
pub mod names;
mod node;
pub mod qos;
pub mod signals;
pub mod topics;

pub use args::{ArgsError, ParamOverride, Remap, RosArgs};
pub use discovery::{DdsConfig, DiscoveryRange, EnvError};
pub use names::NameError;
pub use node::{NodeError, NodeSetup, RosNode, ServiceFraming, load_parameters};
pub use ros2_client::log::LogLevel;
pub use ros2_client::{Client, Publisher, Server, Subscription};
pub use signals::{StopFlag, stop_flag};

use std::time::{Duration, Instant};

/// Waits up to `timeout` for the next sample of `subscription`, polling (ros2-client's own
/// waits have no timeout). A sample that does not decode is returned as the error it is.
pub fn receive<M: serde::de::DeserializeOwned + 'static>(
    subscription: &Subscription<M>,
    timeout: Duration,
) -> Result<Option<M>, ros2_client::ReadError> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some((message, _info)) = subscription.take()? {
            return Ok(Some(message));
        }
        let now = Instant::now();
        if now >= deadline {
            return Ok(None);
        }
        // 200 µs keeps a 1 kHz loop's added latency small without spinning a core.
        std::thread::sleep((deadline - now).min(Duration::from_micros(200)));
    }
}

//! The ROS 2 and DDS names of message and service types.

use crate::Message;
#[cfg(feature = "dds")]
use ros2_client::{MessageTypeName, ServiceTypeName};

/// A message type with its ROS 2 names.
pub trait RosMessage: Message {
    /// ROS 2 package, e.g. `sensor_msgs`.
    const PACKAGE: &'static str;
    /// Type name inside the package, e.g. `Imu`.
    const NAME: &'static str;
    /// Full ROS 2 name, e.g. `sensor_msgs/msg/Imu` (rosbag2's topic type).
    const TYPE_NAME: &'static str;
    /// The DDS type name ROS 2 RMWs use, e.g. `sensor_msgs::msg::dds_::Imu_`.
    const DDS_TYPE_NAME: &'static str;

    /// The name as ros2-client wants it when creating a topic.
    #[cfg(feature = "dds")]
    fn message_type_name() -> MessageTypeName {
        MessageTypeName::new(Self::PACKAGE, Self::NAME)
    }
}

/// A service type: its request and response messages and its ROS 2 names.
pub trait RosService {
    type Request: Message + Clone + 'static;
    type Response: Message + 'static;
    /// ROS 2 package, e.g. `std_srvs`.
    const PACKAGE: &'static str;
    /// Service name inside the package, e.g. `Trigger`.
    const NAME: &'static str;
    /// Full ROS 2 name, e.g. `std_srvs/srv/Trigger`.
    const TYPE_NAME: &'static str;
    /// DDS type of the request topic, e.g. `std_srvs::srv::dds_::Trigger_Request_`.
    const DDS_REQUEST_TYPE_NAME: &'static str;
    /// DDS type of the reply topic, e.g. `std_srvs::srv::dds_::Trigger_Response_`.
    const DDS_RESPONSE_TYPE_NAME: &'static str;

    /// The name as ros2-client wants it when creating a client or server.
    #[cfg(feature = "dds")]
    fn service_type_name() -> ServiceTypeName {
        ServiceTypeName::new(Self::PACKAGE, Self::NAME)
    }
}

/// Implements [`Message`] and [`RosMessage`] for a struct of package `$package`.
macro_rules! ros_message {
    ($type:ident, $package:literal, $name:literal) => {
        impl $crate::Message for $type {}
        impl $crate::RosMessage for $type {
            const PACKAGE: &'static str = $package;
            const NAME: &'static str = $name;
            const TYPE_NAME: &'static str = concat!($package, "/msg/", $name);
            const DDS_TYPE_NAME: &'static str = concat!($package, "::msg::dds_::", $name, "_");
        }
    };
}

/// Implements [`Message`] for both halves and [`RosService`] for the marker type `$service`.
macro_rules! ros_service {
    ($service:ident, $request:ident, $response:ident, $package:literal, $name:literal) => {
        impl $crate::Message for $request {}
        impl $crate::Message for $response {}
        impl $crate::RosService for $service {
            type Request = $request;
            type Response = $response;
            const PACKAGE: &'static str = $package;
            const NAME: &'static str = $name;
            const TYPE_NAME: &'static str = concat!($package, "/srv/", $name);
            const DDS_REQUEST_TYPE_NAME: &'static str =
                concat!($package, "::srv::dds_::", $name, "_Request_");
            const DDS_RESPONSE_TYPE_NAME: &'static str =
                concat!($package, "::srv::dds_::", $name, "_Response_");
        }
    };
}

pub(crate) use ros_message;
pub(crate) use ros_service;

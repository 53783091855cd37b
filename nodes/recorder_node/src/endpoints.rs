//! Type-erased subscriptions and publishers that take and give CDR bytes, for every message
//! type of the catalogue.

use balancebot_msgs::rosgraph_msgs::Clock;
use balancebot_msgs::sensor_msgs::{Imu, JointState};
use balancebot_msgs::{
    AppliedDisturbance, BridgeStatus, ControllerStatus, RosMessage, StateEstimate, VoltageCommand,
    cdr,
};
use ros2_client::QosProfile;
use rosnode::{Publisher, RosNode, Subscription};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// One received sample as a bag stores it.
#[derive(Clone, Debug, PartialEq)]
pub struct RawSample {
    /// The complete CDR sample (encapsulation header included).
    pub data: Vec<u8>,
    /// The publisher's source timestamp, ns since the epoch.
    pub source_ns: Option<i64>,
    /// When this process received it (RustDDS's receive instant), ns since the epoch.
    pub received_ns: Option<i64>,
    /// For `rosgraph_msgs/msg/Clock`: the time it carries, ns.
    pub clock_ns: Option<i64>,
}

/// A subscription handing out samples as CDR bytes.
pub trait RawSubscription {
    /// The next sample, if one is waiting.
    fn take_raw(&self) -> Result<Option<RawSample>, String>;
}

/// A publisher taking samples as CDR bytes.
pub trait RawPublisher {
    /// Decodes `data` as the publisher's type and publishes it.
    fn publish_raw(&self, data: &[u8]) -> Result<(), String>;
    /// Subscriptions matched so far; `node` must be the node that created the publisher.
    fn matched_subscriptions(&self, node: &ros2_client::Node) -> usize;
}

struct TypedSubscription<M> {
    subscription: Subscription<M>,
    clock_of: fn(&M) -> Option<i64>,
}

impl<M> RawSubscription for TypedSubscription<M>
where
    M: Serialize + DeserializeOwned + 'static,
{
    fn take_raw(&self) -> Result<Option<RawSample>, String> {
        let Some((message, info)) = self.subscription.take().map_err(|e| format!("{e:?}"))? else {
            return Ok(None);
        };
        let data = cdr::encode(&message).map_err(|e| e.to_string())?;
        Ok(Some(RawSample {
            data,
            source_ns: info.source_timestamp().map(|t| t.to_nanos()),
            received_ns: info.received_timestamp().map(|t| t.to_nanos()),
            clock_ns: (self.clock_of)(&message),
        }))
    }
}

struct TypedPublisher<M: Serialize> {
    publisher: Publisher<M>,
}

impl<M> RawPublisher for TypedPublisher<M>
where
    M: Serialize + DeserializeOwned,
{
    fn publish_raw(&self, data: &[u8]) -> Result<(), String> {
        let message: M = cdr::decode(data).map_err(|e| e.to_string())?;
        self.publisher
            .publish(message)
            .map(|_| ())
            .map_err(|_| "the DDS writer refused the sample".to_string())
    }

    fn matched_subscriptions(&self, node: &ros2_client::Node) -> usize {
        self.publisher.get_subscription_count(node)
    }
}

fn no_clock<M>(_: &M) -> Option<i64> {
    None
}

fn clock_time(clock: &Clock) -> Option<i64> {
    Some(clock.clock.as_nanos())
}

fn typed_subscription<M>(
    node: &mut RosNode,
    topic: &str,
    qos: QosProfile,
    clock_of: fn(&M) -> Option<i64>,
) -> Result<Box<dyn RawSubscription>, String>
where
    M: RosMessage + Serialize + DeserializeOwned + 'static,
{
    let subscription = node
        .subscription::<M>(topic, qos)
        .map_err(|e| e.to_string())?;
    Ok(Box::new(TypedSubscription {
        subscription,
        clock_of,
    }))
}

fn typed_publisher<M>(
    node: &mut RosNode,
    topic: &str,
    qos: QosProfile,
) -> Result<Box<dyn RawPublisher>, String>
where
    M: RosMessage + Serialize + DeserializeOwned + 'static,
{
    let publisher = node.publisher::<M>(topic, qos).map_err(|e| e.to_string())?;
    Ok(Box::new(TypedPublisher { publisher }))
}

/// A raw subscription to `topic` of ROS type `type_name`; an error for a type the project
/// does not know.
pub fn subscribe(
    node: &mut RosNode,
    type_name: &str,
    topic: &str,
    qos: QosProfile,
) -> Result<Box<dyn RawSubscription>, String> {
    match type_name {
        Clock::TYPE_NAME => typed_subscription::<Clock>(node, topic, qos, clock_time),
        StateEstimate::TYPE_NAME => typed_subscription::<StateEstimate>(node, topic, qos, no_clock),
        Imu::TYPE_NAME => typed_subscription::<Imu>(node, topic, qos, no_clock),
        JointState::TYPE_NAME => typed_subscription::<JointState>(node, topic, qos, no_clock),
        VoltageCommand::TYPE_NAME => {
            typed_subscription::<VoltageCommand>(node, topic, qos, no_clock)
        }
        AppliedDisturbance::TYPE_NAME => {
            typed_subscription::<AppliedDisturbance>(node, topic, qos, no_clock)
        }
        ControllerStatus::TYPE_NAME => {
            typed_subscription::<ControllerStatus>(node, topic, qos, no_clock)
        }
        BridgeStatus::TYPE_NAME => typed_subscription::<BridgeStatus>(node, topic, qos, no_clock),
        other => Err(format!("type {other} is not one of balancebot's messages")),
    }
}

/// A raw publisher on `topic` of ROS type `type_name`; an error for a type the project does
/// not know.
pub fn advertise(
    node: &mut RosNode,
    type_name: &str,
    topic: &str,
    qos: QosProfile,
) -> Result<Box<dyn RawPublisher>, String> {
    match type_name {
        Clock::TYPE_NAME => typed_publisher::<Clock>(node, topic, qos),
        StateEstimate::TYPE_NAME => typed_publisher::<StateEstimate>(node, topic, qos),
        Imu::TYPE_NAME => typed_publisher::<Imu>(node, topic, qos),
        JointState::TYPE_NAME => typed_publisher::<JointState>(node, topic, qos),
        VoltageCommand::TYPE_NAME => typed_publisher::<VoltageCommand>(node, topic, qos),
        AppliedDisturbance::TYPE_NAME => typed_publisher::<AppliedDisturbance>(node, topic, qos),
        ControllerStatus::TYPE_NAME => typed_publisher::<ControllerStatus>(node, topic, qos),
        BridgeStatus::TYPE_NAME => typed_publisher::<BridgeStatus>(node, topic, qos),
        other => Err(format!("type {other} is not one of balancebot's messages")),
    }
}

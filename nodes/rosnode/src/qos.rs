//! The QoS profiles of balancebot's topics; both sides of a topic use the same one explicitly,
//! because ros2-client's defaults differ from rclcpp's.

use ros2_client::QosProfile;
use ros2_client::qos::{Durability, History, WhenFull};

/// rclcpp's `SensorDataQoS`: best-effort, keep-last 5, volatile (IMU, joint states).
pub fn sensor_data() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .history(History::KeepLast { depth: 5 })
        .durability(Durability::Volatile)
}

/// Reliable, keep-last 10, volatile: state estimates, voltage commands, disturbances
/// (rclcpp's default profile).
pub fn reliable() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .history(History::KeepLast { depth: 10 })
        .durability(Durability::Volatile)
}

/// Publishing `/clock`: reliable keep-last 1, which both rclcpp's best-effort `ClockQoS`
/// subscribers and reliable ones accept.
pub fn clock_publisher() -> QosProfile {
    reliable().history(History::KeepLast { depth: 1 })
}

/// Reading `/clock`: best-effort keep-last 1 (rclcpp's `ClockQoS`), so that best-effort
/// publishers such as `ros2 bag play --clock` match too.
pub fn clock_subscription() -> QosProfile {
    sensor_data().history(History::KeepLast { depth: 1 })
}

/// `disturbance`: [`reliable`], but deep enough on both sides for a lockstep disturbance node's
/// batch published ahead ([`crate::topics::MAX_DISTURBANCE_LOOKAHEAD_PERIODS`]): a keep-last-10
/// reader cache would evict most of a batch before the plant takes it.
pub fn disturbance() -> QosProfile {
    let depth = 2 * crate::topics::MAX_DISTURBANCE_LOOKAHEAD_PERIODS + 10;
    reliable().history(History::KeepLast { depth })
}

/// Controller status: reliable, keep-last 10, like [`reliable`]; a separate name so that it
/// can change (e.g. to best-effort at high rates) without touching the control loop topics.
pub fn status() -> QosProfile {
    reliable()
}

/// Services: reliable keep-last 10, volatile (rmw's services default).
pub fn services() -> QosProfile {
    reliable()
}

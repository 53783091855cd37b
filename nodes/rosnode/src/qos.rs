//! The QoS profiles of balancebot's topics; both sides of a topic use the same one explicitly,
//! because ros2-client's defaults differ from rclcpp's.
//!
//! # Publishing never waits
//! Every reliable profile here is `WhenFull::Fail`: a publish whose reliable send window is
//! full returns `WouldBlock` at once (the node counts it as a drop) instead of waiting for
//! acknowledgements (ros2-client's default waits 100 ms, and a subscriber that was SIGKILLed
//! or left the network never acknowledges: that stalled the control loops). RustDDS 0.15.1
//! keeps one send window per writer for all its reliable readers, of `max_samples` of the
//! writer's resource limits (default 8192), and a reader that stopped acknowledging holds
//! it until its participant's lease runs out (50 s for a RustDDS peer, 20 s Fast DDS, 10 s
//! Cyclone DDS). So [`crate::RosNode::publisher`] gives every reliable writer a window of
//! [`RELIABLE_SEND_WINDOW`] samples: 65 s at 1 kHz, longer than any of those leases, so the
//! window of a 1 kHz topic never fills before a dead reader is dropped and its live readers
//! keep getting every sample (`msgs/src/topics.rs` and docs/deployment.md say the same).
//! A reader that is alive but slower than the writer is never dropped, though, and fills any
//! window; so a loop's writer with a full window replaces itself ([`reliable_send_window`]).

use ros2_client::QosProfile;
use ros2_client::qos::{Durability, History, WhenFull};
use std::sync::OnceLock;

/// rclcpp's `SensorDataQoS`: best-effort, keep-last 5, volatile (IMU, joint states).
pub fn sensor_data() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .history(History::KeepLast { depth: 5 })
        .durability(Durability::Volatile)
}

/// What a node's reliable writers do when their send window is full:
/// `BALANCEBOT_RELIABLE_PUBLISH` in the environment, read once per process ([`publish_mode`]).
/// Only [`PublishMode::Renew`] is for use; the other two bring back the old behaviours, for
/// comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PublishMode {
    /// Unset (or `renew`): the publish returns at once; a loop's writer replaces itself
    /// ([`crate::LoopPublisher::publish_renewing`]).
    Renew,
    /// `drop`: the publish returns at once and the sample is dropped; the full writer is
    /// kept, as before the replacement existed (tests/python/test_two_hosts.py fails with it).
    Drop,
    /// `wait`: ros2-client's default, the publish waits up to 100 ms for room in a window of
    /// RustDDS's default 8192 samples, or of `BALANCEBOT_RELIABLE_SEND_WINDOW` when that is
    /// set (`tests/tests/loop_stalls.rs` fails with it, as the nodes did before).
    Wait,
}

impl PublishMode {
    fn parse(text: Option<&str>) -> Result<PublishMode, crate::EnvError> {
        match text.map(str::trim) {
            None | Some("") | Some("renew") => Ok(PublishMode::Renew),
            Some("drop") => Ok(PublishMode::Drop),
            Some("wait") => Ok(PublishMode::Wait),
            Some(other) => Err(crate::EnvError(format!(
                "BALANCEBOT_RELIABLE_PUBLISH: {other:?} is not renew, drop or wait"
            ))),
        }
    }
}

/// `BALANCEBOT_RELIABLE_PUBLISH`, parsed the first time it is asked for
/// ([`crate::RosNode::new`] asks before the participant exists, so a bad value stops the node
/// with one line).
pub fn publish_mode() -> Result<PublishMode, crate::EnvError> {
    static MODE: OnceLock<Result<PublishMode, crate::EnvError>> = OnceLock::new();
    MODE.get_or_init(|| {
        PublishMode::parse(std::env::var("BALANCEBOT_RELIABLE_PUBLISH").ok().as_deref())
    })
    .clone()
}

/// Whether reliable writers wait for room ([`PublishMode::Wait`]).
pub fn legacy_blocking_publish() -> bool {
    publish_mode() == Ok(PublishMode::Wait)
}

/// Whether a loop's reliable writer whose window is full is replaced ([`PublishMode::Renew`]).
pub fn renew_full_writers() -> bool {
    publish_mode().unwrap_or(PublishMode::Renew) == PublishMode::Renew
}

/// The reliable send window of every reliable writer a node creates, samples: how many
/// unacknowledged samples its slowest reliable reader may owe before a publish is refused
/// (by default; [`reliable_send_window`]).
pub const RELIABLE_SEND_WINDOW: i32 = 65_536;

/// The largest window `BALANCEBOT_RELIABLE_SEND_WINDOW` may ask for: 2²⁰ samples, 17 min at
/// 1 kHz (RustDDS keeps every unacknowledged sample, so the window is also memory).
pub const MAX_RELIABLE_SEND_WINDOW: i32 = 1 << 20;

/// The send window of reliable writers: `BALANCEBOT_RELIABLE_SEND_WINDOW` if set (a whole
/// number of samples in 1‥=[`MAX_RELIABLE_SEND_WINDOW`]), else [`RELIABLE_SEND_WINDOW`].
///
/// # A slow reader, not only a dead one
/// A reliable reader that is alive but slower than the writer (a workstation behind a link
/// capped below the telemetry rate, or busy) is never dropped by its lease, so it fills any
/// window: measured over a 1 Mbit/s cap, the robot's `state` window was full 65 s in, and every
/// later `state` went to nobody, the robot's own controller included, which fell. So a loop's
/// writer is replaced when its window is full ([`crate::LoopPublisher::publish_renewing`]):
/// the slow reader loses its backlog, the local readers a few periods. A smaller window trades
/// more replacements for a shorter repair after a partition (a 30 s backlog repaired over the
/// link holds the workstation's recorder behind it for longer than the partition).
///
/// Read once per process, like [`publish_mode`].
pub fn reliable_send_window() -> Result<i32, crate::EnvError> {
    Ok(asked_send_window()?.unwrap_or(RELIABLE_SEND_WINDOW))
}

/// The window a node's reliable writers are made with, or `None` where RustDDS keeps its own
/// (8192 samples): the `wait` comparison without `BALANCEBOT_RELIABLE_SEND_WINDOW`. With a
/// window asked for, `wait` gets it too, so that the stall test fills it in seconds with
/// either behaviour.
pub fn writer_send_window() -> Result<Option<i32>, crate::EnvError> {
    let asked = asked_send_window()?;
    Ok(if legacy_blocking_publish() && asked.is_none() {
        None
    } else {
        Some(asked.unwrap_or(RELIABLE_SEND_WINDOW))
    })
}

/// `BALANCEBOT_RELIABLE_SEND_WINDOW`, parsed the first time it is asked for; `None` if unset.
fn asked_send_window() -> Result<Option<i32>, crate::EnvError> {
    static WINDOW: OnceLock<Result<Option<i32>, crate::EnvError>> = OnceLock::new();
    WINDOW
        .get_or_init(|| match std::env::var("BALANCEBOT_RELIABLE_SEND_WINDOW") {
            Err(_) => Ok(None),
            Ok(text) => parse_send_window(&text).map(Some),
        })
        .clone()
}

fn parse_send_window(text: &str) -> Result<i32, crate::EnvError> {
    match text.trim().parse::<i32>() {
        Ok(n) if (1..=MAX_RELIABLE_SEND_WINDOW).contains(&n) => Ok(n),
        _ => Err(crate::EnvError(format!(
            "BALANCEBOT_RELIABLE_SEND_WINDOW: {text:?} is not a whole number of samples in 1..={MAX_RELIABLE_SEND_WINDOW}"
        ))),
    }
}

/// Reliable, keep-last 10, volatile: state estimates, voltage commands, disturbances
/// (rclcpp's default profile). A publish never waits for a full send window (module docs).
pub fn reliable() -> QosProfile {
    let when_full = if legacy_blocking_publish() {
        WhenFull::DEFAULT
    } else {
        WhenFull::Fail
    };
    QosProfile::publisher_default()
        .reliability_reliable(when_full)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn publish_mode_is_renew_drop_or_wait() {
        assert_eq!(PublishMode::parse(None).unwrap(), PublishMode::Renew);
        assert_eq!(PublishMode::parse(Some("")).unwrap(), PublishMode::Renew);
        assert_eq!(
            PublishMode::parse(Some("renew")).unwrap(),
            PublishMode::Renew
        );
        assert_eq!(
            PublishMode::parse(Some(" drop")).unwrap(),
            PublishMode::Drop
        );
        assert_eq!(PublishMode::parse(Some("wait")).unwrap(), PublishMode::Wait);
        for bad in ["wiat", "Wait", "block", "0"] {
            let e = PublishMode::parse(Some(bad)).unwrap_err().0;
            assert!(e.starts_with("BALANCEBOT_RELIABLE_PUBLISH: "), "{e}");
            assert!(e.contains("renew, drop or wait"), "{e}");
        }
    }

    #[test]
    fn send_window_is_a_bounded_whole_number_of_samples() {
        assert_eq!(parse_send_window("5000").unwrap(), 5000);
        assert_eq!(parse_send_window(" 1 ").unwrap(), 1);
        for bad in ["0", "-3", "1.5", "lots", "", "1048577"] {
            let e = parse_send_window(bad).unwrap_err().0;
            assert!(e.starts_with("BALANCEBOT_RELIABLE_SEND_WINDOW: "), "{e}");
            assert!(e.contains("1..=1048576"), "{e}");
        }
    }
}

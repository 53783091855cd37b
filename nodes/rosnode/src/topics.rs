//! The topic contract, as the node binaries use it: [`balancebot_msgs::topics`] (names, types,
//! QoS classes, the lockstep and realtime contracts, written down there), the time mode of a
//! node, and the lockstep re-send period as a `Duration`.

pub use balancebot_msgs::topics::*;
use serde::Deserialize;
use std::time::Duration;

/// How a node follows time (`run.time_mode`): `lockstep` follows the contract (sim time, one
/// control period per command), `realtime` runs fixed-rate loops on the wall clock.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TimeMode {
    Lockstep,
    #[default]
    Realtime,
}

/// How often a lockstep plant re-sends its current clock and state while it waits.
pub const LOCKSTEP_RESEND: Duration = Duration::from_millis(LOCKSTEP_RESEND_MS);

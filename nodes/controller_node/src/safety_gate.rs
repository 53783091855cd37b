//! The safety cutoff in the loop: when the controller may drive the motors, and why not.
//!
//! - A non-finite state is refused for that sample only (the next finite one is used).
//! - A fall (|tilt| past `safety.fall_tilt_limit_rad`), or a tilt-rate or position limit, latches
//!   the cutoff. The latch releases by itself once a finite state is back within every limit and
//!   |tilt| is inside **half** the fall limit: a robot set back upright (or a simulation reset)
//!   resumes, while one lying near the limit does not chatter on and off. No service resets it
//!   earlier, on purpose: the only safe state to restart from is near upright.
//! - Stale state (realtime) is decided by the loop, which knows the clock ([`stale_reason`]).

use controller::safety::{SafetyConfig, SafetyCutoff};
use plant_sim::State;
use std::time::Duration;

/// Latching fall detection plus per-sample non-finite rejection.
#[derive(Clone, Debug)]
pub struct SafetyGate {
    config: SafetyConfig,
    latched: Option<SafetyCutoff>,
}

impl SafetyGate {
    pub fn new(config: SafetyConfig) -> SafetyGate {
        SafetyGate {
            config,
            latched: None,
        }
    }

    /// New limits; a latched cutoff stays latched until the release condition holds.
    pub fn set_config(&mut self, config: SafetyConfig) {
        self.config = config;
    }

    /// `Ok` when `state` may be controlled, else the cutoff holding (latched or this sample's).
    pub fn check(&mut self, state: &State) -> Result<(), SafetyCutoff> {
        let verdict = self.config.check(state);
        if let Some(latched) = self.latched {
            let back_upright =
                verdict.is_ok() && state.tilt_rad.abs() <= 0.5 * self.config.fall_tilt_limit_rad;
            if !back_upright {
                return Err(latched);
            }
            self.latched = None;
        }
        match verdict {
            Err(cutoff @ SafetyCutoff::NonFiniteState { .. }) => Err(cutoff),
            Err(cutoff) => {
                self.latched = Some(cutoff);
                Err(cutoff)
            }
            Ok(()) => Ok(()),
        }
    }

    pub fn latched(&self) -> Option<SafetyCutoff> {
        self.latched
    }
}

/// Why the newest state is too old to control with, if it is: `age` is how long ago it was
/// received (`None`: never), the limit `stale_state_periods` control periods.
pub fn stale_reason(
    age: Option<Duration>,
    stale_state_periods: u32,
    period_s: f64,
) -> Option<String> {
    let limit_s = f64::from(stale_state_periods) * period_s;
    match age {
        None => Some("no state received yet".to_string()),
        Some(age) if age.as_secs_f64() > limit_s => Some(format!(
            "stale state: newest is {:.1} ms old (limit {stale_state_periods} periods = {:.1} ms)",
            age.as_secs_f64() * 1e3,
            limit_s * 1e3
        )),
        Some(_) => None,
    }
}

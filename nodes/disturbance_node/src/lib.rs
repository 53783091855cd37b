//! The disturbance node's logic: which profile value to publish when, and as what message.
//!
//! The node plays one [`disturbance::Disturbance`] (profile + injection point, from the
//! `disturbance` section of the parameter files) on the `disturbance` topic:
//! - **lockstep**: one `AppliedDisturbance` for every `clock` tick, stamped with that tick and
//!   holding the profile's value there (a repeated tick is answered again: the value is a
//!   function of time, so the answer is the same);
//! - **realtime**: one message every `run.publish_period_s` of wall time.
//!
//! The `disturbance/trigger` service (std_srvs/srv/Trigger) plays the profile again from now:
//! the profile's own `start_s` is then counted from the moment of the trigger.

use balancebot_msgs::AppliedDisturbance;
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::std_msgs::Header;
use disturbance::{Disturbance, DisturbanceConfig};
use params::{ParamError, Validate};
use serde::Deserialize;

/// How the node follows time: the one definition all nodes share.
pub use rosnode::topics::TimeMode;

/// The node's own parameters, `run.*` beside the library's `disturbance` section.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    pub time_mode: TimeMode,
    /// Realtime publishing period, s.
    pub publish_period_s: f64,
    /// Realtime: stop after this long, s (0 = until stopped).
    pub duration_s: f64,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            time_mode: TimeMode::Realtime,
            publish_period_s: 0.001,
            duration_s: 0.0,
        }
    }
}

impl Validate for RunConfig {
    fn validate(&self) -> Result<(), ParamError> {
        params::require_positive("publish_period_s", self.publish_period_s)?;
        params::require_non_negative("duration_s", self.duration_s)
    }
}

/// The profile being played and where its time origin currently is.
pub struct Player {
    config: DisturbanceConfig,
    disturbance: Disturbance,
    /// Time the profile's clock starts from: 0 as scheduled, the trigger time after a trigger.
    origin_s: f64,
}

impl Player {
    pub fn new(config: DisturbanceConfig) -> Result<Player, ParamError> {
        let disturbance = config.build()?;
        Ok(Player {
            config,
            disturbance,
            origin_s: 0.0,
        })
    }

    /// Plays the profile again with its `start_s` counted from `now_s`.
    pub fn trigger(&mut self, now_s: f64) {
        self.origin_s = now_s;
    }

    /// The message for time `stamp` (the profile's clock is the stamp).
    pub fn message_at(&self, stamp: Time) -> AppliedDisturbance {
        self.message_for(stamp.as_secs_f64(), stamp)
    }

    /// The message holding the profile's value at `profile_time_s`, stamped `stamp` (realtime:
    /// the profile runs on time since start, the stamp is ROS wall-clock time).
    pub fn message_for(&self, profile_time_s: f64, stamp: Time) -> AppliedDisturbance {
        let value = self.disturbance.value(profile_time_s - self.origin_s);
        let injected = self.disturbance.injection.inject(value);
        AppliedDisturbance {
            header: Header::new(stamp, "base_link"),
            profile: self.config.profile.name().to_string(),
            injection: injection_name(self.disturbance.injection).to_string(),
            value,
            body_force: injected.input.body_force_n,
            pitch_torque: injected.input.pitch_torque_n_m,
            voltage: injected.input.voltage_v,
            position_offset: injected.position_reference_offset_m,
        }
    }
}

/// The parameter-file spelling of an injection point.
pub fn injection_name(injection: disturbance::Injection) -> &'static str {
    match injection {
        disturbance::Injection::BodyForce => "body-force",
        disturbance::Injection::PitchTorque => "pitch-torque",
        disturbance::Injection::Voltage => "voltage",
        disturbance::Injection::PositionOffset => "position-offset",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn time(seconds: f64) -> Time {
        Time::from_secs_f64(seconds).unwrap()
    }

    #[test]
    fn paper_impulse_is_on_for_exactly_200_lockstep_ticks() {
        let player = Player::new(DisturbanceConfig::paper_impulse()).unwrap();
        let on = (0..10_000)
            .map(|k| player.message_at(time(k as f64 * 0.001)))
            .filter(|m| m.body_force != 0.0)
            .count();
        assert_eq!(on, 200);
        let m = player.message_at(time(1.0));
        assert_eq!(
            (m.injection.as_str(), m.profile.as_str()),
            ("body-force", "pulse")
        );
        assert!((m.value - 1.05).abs() < 1e-12 && m.body_force == m.value && m.voltage == 0.0);
        assert_eq!(m.header.stamp, time(1.0));
    }

    #[test]
    fn trigger_replays_the_profile_from_now() {
        let mut player = Player::new(DisturbanceConfig::paper_impulse()).unwrap();
        assert_eq!(player.message_at(time(3.5)).value, 0.0);
        player.trigger(3.0);
        // start_s = 1 s after the trigger
        assert_eq!(player.message_at(time(3.99)).value, 0.0);
        assert!(player.message_at(time(4.0)).value > 1.0);
        assert_eq!(player.message_at(time(4.2)).value, 0.0);
    }

    #[test]
    fn every_injection_point_fills_its_own_field() {
        for (name, injection) in [
            ("voltage", disturbance::Injection::Voltage),
            ("pitch-torque", disturbance::Injection::PitchTorque),
            ("position-offset", disturbance::Injection::PositionOffset),
        ] {
            let config = DisturbanceConfig {
                injection,
                ..DisturbanceConfig::paper_impulse()
            };
            let m = Player::new(config).unwrap().message_at(time(1.1));
            let fields = [m.body_force, m.pitch_torque, m.voltage, m.position_offset];
            assert_eq!(fields.iter().filter(|v| **v != 0.0).count(), 1, "{name}");
            assert_eq!(m.injection, name);
        }
    }
}

//! The disturbance node's logic: which profile value to publish when, and as what message.
//!
//! The node plays one [`disturbance::Disturbance`] (profile + injection point, from the
//! `disturbance` section of the parameter files) on the `disturbance` topic:
//! - **lockstep**: one `AppliedDisturbance` for every control period, stamped with that
//!   period's `t_k` and holding the profile's value there. The value is a function of time, so
//!   the node publishes up to `run.lookahead_s` ahead of the newest `clock` tick
//!   ([`LockstepSchedule`]): the plant then seldom waits for this node, and the loop's period
//!   is one plant → controller → plant round trip. A tick off the `run.control_period_s` grid
//!   is answered on its own, and a repeated tick (the plant re-sends while it waits) gets what
//!   was published ahead of it again;
//! - **realtime**: one message every `run.publish_period_s` of wall time.
//!
//! The `disturbance/trigger` service (std_srvs/srv/Trigger) plays the profile again from now:
//! the profile's own `start_s` is then counted from the moment of the trigger (in lockstep,
//! the periods already published ahead keep their values: a trigger shows at most
//! `run.lookahead_s` of sim time later).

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
    /// Realtime: stop after this long, s (0 = until stopped). Lockstep: the run's length;
    /// nothing is published ahead past it (0 = no end).
    pub duration_s: f64,
    /// Lockstep: the plant's control period, s (the grid of the `clock` ticks).
    pub control_period_s: f64,
    /// Lockstep: how far ahead of the newest tick to publish, s of sim time (0 = answer each
    /// tick only).
    pub lookahead_s: f64,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            time_mode: TimeMode::Realtime,
            publish_period_s: 0.001,
            duration_s: 0.0,
            control_period_s: 0.001,
            lookahead_s: 0.05,
        }
    }
}

impl Validate for RunConfig {
    fn validate(&self) -> Result<(), ParamError> {
        params::require_positive("publish_period_s", self.publish_period_s)?;
        params::require_non_negative("duration_s", self.duration_s)?;
        params::require_positive("control_period_s", self.control_period_s)?;
        params::require_non_negative("lookahead_s", self.lookahead_s)?;
        if self.lookahead_s / self.control_period_s > MAX_LOOKAHEAD_PERIODS as f64 {
            return Err(ParamError::new(
                "lookahead_s",
                format!(
                    "{} s is more than {MAX_LOOKAHEAD_PERIODS} control periods of {} s, the most a plant's lockstep contract allows ahead",
                    self.lookahead_s, self.control_period_s
                ),
            ));
        }
        Ok(())
    }
}

/// The most periods a lockstep node publishes ahead (the topic contract's limit).
pub const MAX_LOOKAHEAD_PERIODS: u64 = rosnode::topics::MAX_DISTURBANCE_LOOKAHEAD_PERIODS as u64;

/// Which stamps a lockstep disturbance node publishes for each `clock` tick.
///
/// Stamps are `t_j = t_0 + j · period`, computed from the integer `j` as plant_sim computes its
/// own, so they match the plant's ticks bit for bit. Ahead-publishing runs in batches: once
/// less than half the lookahead is left, the next batch tops it up, so most ticks need nothing.
#[derive(Clone, Debug)]
pub struct LockstepSchedule {
    period_s: f64,
    lookahead_periods: u64,
    /// Index of the last period of the run, when it has an end.
    last_index: Option<u64>,
    /// `t_0`: the first tick.
    origin_s: Option<f64>,
    /// Highest index published so far.
    published_through: Option<u64>,
    last_tick: Option<Time>,
}

impl LockstepSchedule {
    pub fn new(run: &RunConfig) -> LockstepSchedule {
        let periods = |seconds: f64| (seconds / run.control_period_s).round() as u64;
        LockstepSchedule {
            period_s: run.control_period_s,
            lookahead_periods: periods(run.lookahead_s),
            last_index: (run.duration_s > 0.0).then(|| periods(run.duration_s)),
            origin_s: None,
            published_through: None,
            last_tick: None,
        }
    }

    fn stamp(&self, origin_s: f64, index: u64) -> Time {
        Time::from_secs_f64(origin_s + index as f64 * self.period_s).unwrap_or_default()
    }

    /// The stamps to publish, in order, now that `tick` arrived.
    pub fn on_tick(&mut self, tick: Time) -> Vec<Time> {
        let repeated = self.last_tick == Some(tick);
        self.last_tick = Some(tick);
        let origin_s = *self.origin_s.get_or_insert(tick.as_secs_f64());
        let index = ((tick.as_secs_f64() - origin_s) / self.period_s).round();
        if index < 0.0 || self.stamp(origin_s, index as u64) != tick {
            // not on this node's grid (another control period): answer the tick alone
            return vec![tick];
        }
        let index = index as u64;
        let end = index + self.lookahead_periods;
        let end = self.last_index.map_or(end, |last| end.min(last).max(index));
        let covered = self.published_through.filter(|&through| through >= index);
        let (first, last) = match covered {
            // the plant re-sends while it waits: what it may have missed, again
            Some(through) if repeated => (index, through),
            Some(through) if through >= end || through - index >= self.lookahead_periods / 2 => {
                return Vec::new();
            }
            Some(through) => (through + 1, end),
            None => (index, end),
        };
        self.published_through = self.published_through.max(Some(last));
        (first..=last).map(|j| self.stamp(origin_s, j)).collect()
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

    fn lockstep_run(lookahead_s: f64, duration_s: f64) -> RunConfig {
        RunConfig {
            time_mode: TimeMode::Lockstep,
            lookahead_s,
            duration_s,
            ..RunConfig::default()
        }
    }

    /// Plays ticks t_0 … t_n as plant_sim stamps them, through `schedule`.
    fn play(schedule: &mut LockstepSchedule, ticks: u64) -> Vec<Vec<Time>> {
        (0..=ticks)
            .map(|k| schedule.on_tick(time(k as f64 * 0.001)))
            .collect()
    }

    #[test]
    fn without_lookahead_every_tick_is_answered_alone() {
        let mut schedule = LockstepSchedule::new(&lockstep_run(0.0, 0.0));
        for (k, published) in play(&mut schedule, 100).into_iter().enumerate() {
            assert_eq!(published, [time(k as f64 * 0.001)]);
        }
        // a re-sent tick is answered again
        assert_eq!(schedule.on_tick(time(0.1)), [time(0.1)]);
    }

    #[test]
    fn ahead_publishing_covers_every_period_once_and_stops_at_the_end() {
        let mut schedule = LockstepSchedule::new(&lockstep_run(0.05, 1.0));
        let published = play(&mut schedule, 1000);
        let stamps: Vec<Time> = published.iter().flatten().copied().collect();
        // each of the run's 1001 stamps exactly once, in order, equal to the plant's own
        let expected: Vec<Time> = (0..=1000).map(|k| time(k as f64 * 0.001)).collect();
        assert_eq!(stamps, expected);
        // in batches: most ticks publish nothing, none publishes its own stamp late
        let batches = published.iter().filter(|p| !p.is_empty()).count();
        assert!((35..=45).contains(&batches), "{batches} batches");
        let mut published_so_far = 0;
        for (k, batch) in published.iter().enumerate() {
            published_so_far += batch.len();
            assert!(
                published_so_far > k,
                "tick {k} was not covered when it came"
            );
        }
    }

    #[test]
    fn a_repeated_tick_gets_what_was_published_ahead_again() {
        let mut schedule = LockstepSchedule::new(&lockstep_run(0.01, 0.0));
        let first = schedule.on_tick(time(0.0));
        assert_eq!(first.len(), 11);
        assert_eq!(schedule.on_tick(time(0.0)), first);
    }

    #[test]
    fn a_tick_off_the_grid_is_answered_alone() {
        // the plant runs at 200 Hz while this node was told 1 kHz... and then at an odd phase
        let mut schedule = LockstepSchedule::new(&lockstep_run(0.01, 0.0));
        assert_eq!(schedule.on_tick(time(0.0)).len(), 11);
        assert_eq!(schedule.on_tick(time(0.0004)), [time(0.0004)]);
        assert_eq!(schedule.on_tick(time(0.005)), Vec::<Time>::new());
    }

    #[test]
    fn lookahead_is_validated() {
        let mut run = lockstep_run(1.0, 0.0);
        assert!(run.validate().is_err());
        run.lookahead_s = -0.1;
        assert!(run.validate().is_err());
        run.lookahead_s = 0.25;
        assert!(run.validate().is_ok());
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

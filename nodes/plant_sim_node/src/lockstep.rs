//! Lockstep (sim-time) mode: `balancebot::runner`'s closed loop with the controller and the
//! disturbance in other processes, following the contract of `rosnode::topics`.
//!
//! [`LockstepBook`] is the pure part: which period is open, which of its inputs have arrived,
//! and closing a period exactly as `run_closed_loop` does. [`run`] moves it over DDS.

use crate::Outcome;
use crate::config::RunConfig;
use crate::shell::{Shell, disturbance_is_finite};
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::{AppliedDisturbance, VoltageCommand};
use disturbance::Injected;
use plant_sim::simulator::{Simulator, StepReport};
use plant_sim::trajectory::{Sample, Trajectory};
use plant_sim::{PlantInput, State};
use rosnode::StopFlag;
use rosnode::topics::{DISTURBANCE, LOCKSTEP_RESEND, VOLTAGE_COMMAND};
use rosnode::{LogLevel, MAX_SAMPLES_PER_DRAIN, Waiter};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// What became of an offered command or disturbance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Offer {
    /// The first one stamped `t_k`: it is the period's input.
    Accepted,
    /// Stamped `t_k`, but the period already has one (a re-sent answer): ignored.
    Repeated,
    /// A disturbance stamped after `t_k` (the disturbance node publishes ahead): kept for the
    /// period it is stamped with.
    Early,
    /// Not stamped `t_k` (an answer to an earlier re-sent state, or a stranger), or an early
    /// disturbance beyond [`MAX_EARLY_DISTURBANCES`]: ignored.
    WrongStamp,
    /// A disturbance stamped `t_k` with a non-finite field: counts as arrived, adds nothing.
    NonFinite,
    /// A disturbance while the run does not wait for them: ignored, so runs stay reproducible.
    NotWaitedFor,
}

/// How many inputs were ignored, and why.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IgnoredCounts {
    pub commands_wrong_stamp: u64,
    pub commands_repeated: u64,
    pub disturbances_wrong_stamp: u64,
    pub disturbances_repeated: u64,
    pub disturbances_non_finite: u64,
    pub disturbances_not_waited_for: u64,
    /// Early disturbances beyond [`MAX_EARLY_DISTURBANCES`] ahead: dropped (the period asks
    /// for its own again when it comes).
    pub disturbances_too_early: u64,
}

/// How many disturbances stamped after the open period a plant keeps: twice what a
/// disturbance node may publish ahead.
pub const MAX_EARLY_DISTURBANCES: usize = 2 * rosnode::topics::MAX_DISTURBANCE_LOOKAHEAD_PERIODS;

/// One closed period: its trajectory row, and what the plant did (`None` for the last row,
/// which is not integrated).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosedPeriod {
    pub sample: Sample,
    pub report: Option<StepReport>,
}

/// The bookkeeping of a lockstep run of `periods` periods (rows `0..=periods`).
#[derive(Clone, Debug)]
pub struct LockstepBook {
    start_s: f64,
    period_s: f64,
    periods: usize,
    wait_for_disturbance: bool,
    k: usize,
    command: Option<VoltageCommand>,
    disturbance: Option<AppliedDisturbance>,
    /// Disturbances stamped after `t_k`, by stamp: the first one for each stamp.
    early_disturbances: BTreeMap<Time, AppliedDisturbance>,
    ignored: IgnoredCounts,
}

impl LockstepBook {
    /// A run starting at `start_s` (the simulator's clock) with `periods` periods of `period_s`.
    pub fn new(start_s: f64, period_s: f64, periods: usize, wait_for_disturbance: bool) -> Self {
        LockstepBook {
            start_s,
            period_s,
            periods,
            wait_for_disturbance,
            k: 0,
            command: None,
            disturbance: None,
            early_disturbances: BTreeMap::new(),
            ignored: IgnoredCounts::default(),
        }
    }

    /// The open period's index `k`.
    pub fn period_index(&self) -> usize {
        self.k
    }

    pub fn periods(&self) -> usize {
        self.periods
    }

    /// True once row `periods` (the final state) is closed.
    pub fn finished(&self) -> bool {
        self.k > self.periods
    }

    /// `t_k`, computed as the runner does (an integer count, never an accumulated sum).
    pub fn time_s(&self) -> f64 {
        self.start_s + self.k as f64 * self.period_s
    }

    /// `t_k` as a stamp; configuration limits keep it representable.
    pub fn stamp(&self) -> Time {
        Time::from_secs_f64(self.time_s()).unwrap_or_default()
    }

    pub fn ignored(&self) -> IgnoredCounts {
        self.ignored
    }

    pub fn offer_command(&mut self, command: VoltageCommand) -> Offer {
        if command.header.stamp != self.stamp() {
            self.ignored.commands_wrong_stamp += 1;
            Offer::WrongStamp
        } else if self.command.is_some() {
            self.ignored.commands_repeated += 1;
            Offer::Repeated
        } else {
            self.command = Some(command);
            Offer::Accepted
        }
    }

    pub fn offer_disturbance(&mut self, disturbance: AppliedDisturbance) -> Offer {
        let stamp = disturbance.header.stamp;
        if !self.wait_for_disturbance {
            self.ignored.disturbances_not_waited_for += 1;
            Offer::NotWaitedFor
        } else if stamp > self.stamp() && !self.finished() {
            if self.early_disturbances.contains_key(&stamp) {
                self.ignored.disturbances_repeated += 1;
                Offer::Repeated
            } else if self.early_disturbances.len() >= MAX_EARLY_DISTURBANCES {
                self.ignored.disturbances_too_early += 1;
                Offer::WrongStamp
            } else {
                self.early_disturbances.insert(stamp, disturbance);
                Offer::Early
            }
        } else if stamp != self.stamp() {
            self.ignored.disturbances_wrong_stamp += 1;
            Offer::WrongStamp
        } else if self.disturbance.is_some() {
            self.ignored.disturbances_repeated += 1;
            Offer::Repeated
        } else if !disturbance_is_finite(&disturbance) {
            self.ignored.disturbances_non_finite += 1;
            // Arrived but unusable: the period goes on without it rather than stalling.
            self.disturbance = Some(AppliedDisturbance {
                header: disturbance.header,
                ..AppliedDisturbance::default()
            });
            Offer::NonFinite
        } else {
            self.disturbance = Some(disturbance);
            Offer::Accepted
        }
    }

    /// What the open period still waits for, e.g. `["voltage_command"]`; empty when complete.
    pub fn missing(&self) -> Vec<&'static str> {
        let mut missing = Vec::new();
        if self.command.is_none() {
            missing.push(VOLTAGE_COMMAND);
        }
        if self.wait_for_disturbance && self.disturbance.is_none() {
            missing.push(DISTURBANCE);
        }
        missing
    }

    pub fn inputs_complete(&self) -> bool {
        !self.finished() && self.missing().is_empty()
    }

    /// Closes the open period as `balancebot::runner::run_closed_loop` does: row `k` is `t_k`,
    /// the state at `t_k` and the input held over `[t_k, t_k + period)`, integrated unless `k`
    /// is the last row. `None` while inputs are missing.
    pub fn close_period(&mut self, simulator: &mut Simulator) -> Option<ClosedPeriod> {
        if !self.inputs_complete() {
            return None;
        }
        let command = self.command.take()?;
        let disturbance = self.disturbance.take();
        let time_s = self.time_s();
        let state = simulator.state();
        let (value, injected) = match &disturbance {
            Some(d) => (d.value, injected(d)),
            None => (0.0, Injected::default()),
        };
        let input = injected.applied_to(PlantInput {
            voltage_v: command.voltage,
            ..PlantInput::default()
        });
        let mut sample = Sample {
            time_s,
            state,
            commanded_voltage_v: command.voltage,
            applied_voltage_v: input.voltage_v,
            disturbance: value,
            controller_saturated: command.saturated,
            plant_saturated: false,
            rejected_non_finite_input: false,
        };
        let mut report = None;
        if self.k < self.periods {
            let step = simulator.advance(input, self.period_s);
            sample.applied_voltage_v = step.applied_voltage_v;
            sample.plant_saturated = step.saturated;
            sample.rejected_non_finite_input = step.rejected_non_finite_input;
            report = Some(step);
        }
        self.k += 1;
        self.take_early_disturbance();
        Some(ClosedPeriod { sample, report })
    }

    /// Moves the early disturbance stamped with the newly opened period (if one came) into it;
    /// early ones stamped between periods (another period grid) can never match: dropped.
    fn take_early_disturbance(&mut self) {
        let stamp = self.stamp();
        let later = self.early_disturbances.split_off(&stamp);
        let skipped = std::mem::replace(&mut self.early_disturbances, later).len() as u64;
        self.ignored.disturbances_wrong_stamp += skipped;
        if let Some(disturbance) = self.early_disturbances.remove(&stamp) {
            // offered again now that it is on time: the finite check and counts apply as usual
            self.offer_disturbance(disturbance);
        }
    }
}

/// The additions a disturbance message makes to the plant input (the position offset is the
/// controller's business, it is carried but never applied here).
fn injected(disturbance: &AppliedDisturbance) -> Injected {
    Injected {
        input: PlantInput {
            voltage_v: disturbance.voltage,
            body_force_n: disturbance.body_force,
            pitch_torque_n_m: disturbance.pitch_torque,
        },
        position_reference_offset_m: disturbance.position_offset,
    }
}

/// Runs the lockstep loop over `shell` until the last row, a stop request or a timeout.
pub fn run(
    shell: &mut Shell,
    simulator: &mut Simulator,
    run_config: &RunConfig,
    stop: &StopFlag,
) -> Outcome {
    let started = Instant::now();
    let mut book = LockstepBook::new(
        simulator.time_s(),
        run_config.control_period_s,
        run_config.periods(),
        run_config.wait_for_disturbance,
    );
    let wait_limit = Duration::from_secs_f64(run_config.startup_timeout_s);
    let mut trajectory = Trajectory::default();
    // The input the plant was last integrated under: the accelerometer's ẍ at t_k uses it
    // (zero before the first period).
    let mut held_input = PlantInput::default();
    let mut warned_disturbance_not_waited = false;
    // When the t_0 command arrived: the loop's own speed is measured from there, without
    // the discovery time before it.
    let mut connected_at = None;
    let mut error = None;
    // Parks the loop until a command or disturbance arrives: the answer is taken as it comes.
    let waiter = Waiter::new();
    shell.log(
        LogLevel::Info,
        &format!(
            "lockstep: {} periods of {} s{}",
            book.periods(),
            run_config.control_period_s,
            if run_config.wait_for_disturbance {
                ", waiting for the disturbance each period"
            } else {
                ""
            }
        ),
    );
    'periods: while !book.finished() {
        let stamp = book.stamp();
        let state: State = simulator.state();
        shell.publish_step(simulator, &state, &held_input, stamp);
        let wait_started = Instant::now();
        let mut last_sent = wait_started;
        loop {
            if stop.is_set() {
                break 'periods;
            }
            let commands = shell.take_commands(Some(&waiter));
            let drained = commands.len() < MAX_SAMPLES_PER_DRAIN;
            for command in commands {
                if book.offer_command(command) == Offer::Accepted && book.period_index() == 0 {
                    connected_at = Some(Instant::now());
                    shell.announce_ready();
                }
            }
            let disturbances = shell.take_disturbances(Some(&waiter));
            let drained = drained && disturbances.len() < MAX_SAMPLES_PER_DRAIN;
            for disturbance in disturbances {
                match book.offer_disturbance(disturbance) {
                    Offer::NonFinite => shell.log(
                        LogLevel::Warn,
                        &format!(
                            "disturbance stamped {} s has a non-finite force, torque or voltage: ignored",
                            book.time_s()
                        ),
                    ),
                    Offer::NotWaitedFor if !warned_disturbance_not_waited => {
                        warned_disturbance_not_waited = true;
                        shell.log(
                            LogLevel::Warn,
                            "disturbances arrive but run.wait_for_disturbance is false: ignored, so that the run stays reproducible",
                        );
                    }
                    _ => {}
                }
            }
            if book.inputs_complete() {
                break;
            }
            let now = Instant::now();
            if now.duration_since(wait_started) >= wait_limit {
                let what = book.missing().join(" and ");
                error = Some(if book.period_index() == 0 {
                    format!(
                        "lockstep start-up: no {what} stamped t_0 = {} s arrived within run.startup_timeout_s = {} s (is its node running, on the same ROS_DOMAIN_ID and topic names?)",
                        book.time_s(),
                        run_config.startup_timeout_s
                    )
                } else {
                    format!(
                        "lockstep stalled at period {}: no {what} stamped {} s arrived within run.startup_timeout_s = {} s",
                        book.period_index(),
                        book.time_s(),
                        run_config.startup_timeout_s
                    )
                });
                break 'periods;
            }
            if now.duration_since(last_sent) >= LOCKSTEP_RESEND {
                // Samples written before discovery matched are lost: say t_k again.
                shell.publish_clock_and_state(&state, stamp);
                last_sent = now;
            }
            if drained {
                // Both subscriptions are armed: an arrival unparks at once.
                waiter.park_until((last_sent + LOCKSTEP_RESEND).min(wait_started + wait_limit));
            }
        }
        let Some(closed) = book.close_period(simulator) else {
            break;
        };
        if let Some(report) = closed.report {
            held_input = report.applied_input;
            if report.rejected_non_finite_input {
                shell.log(
                    LogLevel::Warn,
                    &format!(
                        "period at {} s: non-finite input (voltage command {}) rejected by the plant, zero applied",
                        closed.sample.time_s, closed.sample.commanded_voltage_v
                    ),
                );
            }
            if report.non_finite_state {
                shell.log(
                    LogLevel::Warn,
                    &format!(
                        "period at {} s: integration diverged, state held at its last finite value",
                        closed.sample.time_s
                    ),
                );
            }
        }
        trajectory.samples.push(closed.sample);
    }
    let ignored = book.ignored();
    let periods_done = trajectory.samples.len().saturating_sub(1);
    let sim_s = trajectory
        .samples
        .last()
        .map(|s| s.time_s - book.start_s)
        .unwrap_or(0.0);
    let wall_s = started.elapsed().as_secs_f64().max(1e-9);
    let connected_s = connected_at.map(|at| at.elapsed().as_secs_f64().max(1e-9));
    let connection = match connected_s {
        Some(after_s) => format!(
            "connected after {:.3} s, then {:.0} periods/s, real-time factor {:.3}",
            wall_s - after_s,
            periods_done as f64 / after_s,
            sim_s / after_s
        ),
        None => "never connected".to_string(),
    };
    let summary = format!(
        "plant_sim lockstep: {periods_done} periods ({sim_s} s sim time) in {wall_s:.3} s wall ({connection}), overall real-time factor {:.3}; ignored commands: {} wrong stamp, {} repeated; ignored disturbances: {} wrong stamp, {} repeated, {} non-finite, {} not waited for, {} too far ahead{}",
        sim_s / wall_s,
        ignored.commands_wrong_stamp,
        ignored.commands_repeated,
        ignored.disturbances_wrong_stamp,
        ignored.disturbances_repeated,
        ignored.disturbances_non_finite,
        ignored.disturbances_not_waited_for,
        ignored.disturbances_too_early,
        if book.finished() {
            ""
        } else {
            " (stopped early)"
        },
    );
    Outcome {
        trajectory,
        summary,
        error,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use balancebot_msgs::std_msgs::Header;
    use plant_sim::params::PlantConfig;

    fn command(time_s: f64, voltage: f64) -> VoltageCommand {
        VoltageCommand {
            header: Header::new(Time::from_secs_f64(time_s).unwrap(), ""),
            voltage,
            saturated: false,
        }
    }

    fn disturbance(time_s: f64, body_force: f64) -> AppliedDisturbance {
        AppliedDisturbance {
            header: Header::new(Time::from_secs_f64(time_s).unwrap(), ""),
            body_force,
            value: body_force,
            ..AppliedDisturbance::default()
        }
    }

    fn simulator() -> Simulator {
        let mut config = PlantConfig::default();
        config.initial_state.tilt_rad = 0.05;
        Simulator::from_config(&config).unwrap()
    }

    #[test]
    fn only_the_first_command_stamped_t_k_counts() {
        let mut book = LockstepBook::new(0.0, 0.001, 2, false);
        assert_eq!(book.missing(), ["voltage_command"]);
        assert_eq!(book.offer_command(command(0.001, 1.0)), Offer::WrongStamp);
        assert_eq!(book.offer_command(command(0.0, 1.0)), Offer::Accepted);
        assert_eq!(book.offer_command(command(0.0, 2.0)), Offer::Repeated);
        assert!(book.inputs_complete());
        let mut sim = simulator();
        let closed = book.close_period(&mut sim).unwrap();
        assert_eq!(closed.sample.commanded_voltage_v, 1.0);
        assert_eq!(book.period_index(), 1);
        // A late duplicate answer to t_0 is now a wrong stamp.
        assert_eq!(book.offer_command(command(0.0, 1.0)), Offer::WrongStamp);
        let ignored = book.ignored();
        assert_eq!(
            (ignored.commands_wrong_stamp, ignored.commands_repeated),
            (2, 1)
        );
    }

    #[test]
    fn disturbances_published_ahead_wait_for_their_own_period() {
        let mut sim = simulator();
        let mut book = LockstepBook::new(0.0, 0.001, 4, true);
        // (stamp, force) in arrival order, and what the book makes of each; 0.0015 s is off
        // the period grid: kept for now, dropped once the period after it opens
        let offers = [
            (0.0, 1.0, Offer::Accepted),
            (0.001, 2.0, Offer::Early),
            (0.001, 9.0, Offer::Repeated),
            (0.0015, 7.0, Offer::Early),
            (0.002, f64::NAN, Offer::Early),
        ];
        for (time_s, force_n, expected) in offers {
            let offer = book.offer_disturbance(disturbance(time_s, force_n));
            assert_eq!(offer, expected, "disturbance stamped {time_s} s");
        }
        book.offer_command(command(0.0, 0.0));
        let first = book.close_period(&mut sim).unwrap();
        assert_eq!(first.report.unwrap().applied_input.body_force_n, 1.0);
        // period 1 already has its disturbance: only the command is missing
        assert_eq!(book.missing(), ["voltage_command"]);
        book.offer_command(command(0.001, 0.0));
        let second = book.close_period(&mut sim).unwrap();
        assert_eq!(second.report.unwrap().applied_input.body_force_n, 2.0);
        // the non-finite one counts as arrived (and adds nothing) in its own period
        assert_eq!(book.missing(), ["voltage_command"]);
        book.offer_command(command(0.002, 0.0));
        let third = book.close_period(&mut sim).unwrap();
        assert_eq!(third.report.unwrap().applied_input.body_force_n, 0.0);
        assert_eq!(book.missing(), ["voltage_command", "disturbance"]);
        let ignored = book.ignored();
        assert_eq!(
            (
                ignored.disturbances_repeated,
                ignored.disturbances_wrong_stamp,
                ignored.disturbances_non_finite
            ),
            (1, 1, 1)
        );
    }

    #[test]
    fn a_plant_keeps_a_bounded_number_of_early_disturbances() {
        let mut book = LockstepBook::new(0.0, 0.001, 10_000, true);
        for k in 1..=MAX_EARLY_DISTURBANCES + 3 {
            let offer = book.offer_disturbance(disturbance(k as f64 * 0.001, 1.0));
            let expected = if k <= MAX_EARLY_DISTURBANCES {
                Offer::Early
            } else {
                Offer::WrongStamp
            };
            assert_eq!(offer, expected, "disturbance {k}");
        }
        assert_eq!(book.ignored().disturbances_too_early, 3);
    }

    #[test]
    fn nothing_closes_until_every_awaited_input_is_there() {
        let mut sim = simulator();
        let mut book = LockstepBook::new(0.0, 0.001, 1, true);
        assert_eq!(book.close_period(&mut sim), None);
        book.offer_command(command(0.0, 0.5));
        assert_eq!(book.missing(), ["disturbance"]);
        assert_eq!(book.close_period(&mut sim), None);
        assert_eq!(
            book.offer_disturbance(disturbance(0.0, 2.0)),
            Offer::Accepted
        );
        let closed = book.close_period(&mut sim).unwrap();
        assert_eq!(closed.report.unwrap().applied_input.body_force_n, 2.0);
        assert_eq!(closed.sample.disturbance, 2.0);
    }

    #[test]
    fn non_finite_disturbances_arrive_as_nothing() {
        let mut sim = simulator();
        let mut book = LockstepBook::new(0.0, 0.001, 1, true);
        book.offer_command(command(0.0, 0.5));
        assert_eq!(
            book.offer_disturbance(disturbance(0.0, f64::NAN)),
            Offer::NonFinite
        );
        let report = book.close_period(&mut sim).unwrap().report.unwrap();
        assert_eq!(report.applied_input.body_force_n, 0.0);
        assert!(!report.rejected_non_finite_input);
    }

    #[test]
    fn disturbances_are_ignored_unless_waited_for() {
        let mut book = LockstepBook::new(0.0, 0.001, 1, false);
        assert_eq!(
            book.offer_disturbance(disturbance(0.0, 1.0)),
            Offer::NotWaitedFor
        );
        assert_eq!(book.missing(), ["voltage_command"]);
    }

    /// A controller that answers with a fixed sequence of voltages.
    struct Scripted(std::array::IntoIter<f64, 6>);

    impl controller::Controller for Scripted {
        fn name(&self) -> &'static str {
            "scripted"
        }
        fn update(&mut self, _state: &State, _period_s: f64) -> controller::ControlOutput {
            controller::ControlOutput {
                voltage_v: self.0.next().unwrap_or(0.0),
                saturated: false,
            }
        }
        fn reset(&mut self) {}
    }

    #[test]
    fn the_book_reproduces_run_closed_loop_row_for_row() {
        let voltages = [0.3, -1.0, 2.0, f64::NAN, 0.7, -0.0];
        let period_s = 0.002;
        let periods = voltages.len() - 1;
        let mut scripted = Scripted(voltages.into_iter());
        let expected = balancebot::runner::run_closed_loop(
            &mut simulator(),
            &mut scripted,
            None,
            period_s,
            periods as f64 * period_s,
        );
        let mut sim = simulator();
        let mut book = LockstepBook::new(0.0, period_s, periods, false);
        let mut trajectory = Trajectory::default();
        for &voltage in &voltages {
            assert_eq!(
                book.offer_command(command(book.time_s(), voltage)),
                Offer::Accepted
            );
            trajectory
                .samples
                .push(book.close_period(&mut sim).unwrap().sample);
        }
        assert!(book.finished());
        assert_eq!(trajectory.to_csv(), expected.to_csv());
        assert_eq!(trajectory.samples.len(), expected.samples.len());
        assert!(trajectory.samples[3].rejected_non_finite_input);
    }
}

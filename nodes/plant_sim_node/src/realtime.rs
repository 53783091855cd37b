//! Realtime mode: a fixed-rate wall-clock loop that integrates the plant under the newest
//! command, with a watchdog that zeroes a command (or disturbance) once it is too old.
//!
//! Until the first voltage command arrives the plant holds its initial state (published every
//! period, not integrated), so that a tilted start does not fall during discovery; its time 0
//! is that first command. Then each cycle `k` (deadline `start + k·period`): publish `state`,
//! `imu`, `joint_states` for the state at the plant's time; take the newest command and
//! disturbance; integrate the elapsed periods under them. Stamps are the system time at the
//! first command plus the plant's time, so they are ROS (wall-clock) times that advance exactly
//! with the plant. Missed deadlines are counted and integrated in the next cycle, so the plant
//! keeps pace with the wall clock.

use crate::Outcome;
use crate::config::RunConfig;
use crate::shell::{Shell, disturbance_is_finite};
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::{AppliedDisturbance, VoltageCommand};
use disturbance::Injected;
use plant_sim::PlantInput;
use plant_sim::simulator::Simulator;
use plant_sim::trajectory::{Sample, Trajectory};
use rosnode::LogLevel;
use rosnode::StopFlag;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// A change of a watchdog's verdict, to be logged once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Transition {
    /// The newest value became older than the timeout; carries its age, s.
    Expired { age_s: f64 },
    /// A fresh value arrived after an expiry (or for the first time).
    Resumed,
}

/// The newest value of an input and when it arrived; stale values read as absent.
#[derive(Clone, Debug)]
pub struct Watchdog<T> {
    timeout: Duration,
    newest: Option<(T, Instant)>,
    fresh: bool,
}

impl<T: Clone> Watchdog<T> {
    pub fn new(timeout: Duration) -> Self {
        Watchdog {
            timeout,
            newest: None,
            fresh: false,
        }
    }

    /// Records `value` as the newest, received at `now`.
    pub fn receive(&mut self, value: T, now: Instant) {
        self.newest = Some((value, now));
    }

    /// The newest value if it is younger than the timeout at `now`, and the transition (if
    /// any) since the previous call.
    pub fn poll(&mut self, now: Instant) -> (Option<T>, Option<Transition>) {
        let current = self
            .newest
            .as_ref()
            .filter(|(_, at)| now.saturating_duration_since(*at) < self.timeout);
        let transition = match (self.fresh, current.is_some()) {
            (false, true) => Some(Transition::Resumed),
            (true, false) => Some(Transition::Expired {
                age_s: self
                    .newest
                    .as_ref()
                    .map(|(_, at)| now.saturating_duration_since(*at).as_secs_f64())
                    .unwrap_or(0.0),
            }),
            _ => None,
        };
        self.fresh = current.is_some();
        (current.map(|(value, _)| value.clone()), transition)
    }
}

/// Deadline bookkeeping of a fixed-rate loop: which cycle is due, and how many were missed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cadence {
    start: Instant,
    period: Duration,
    cycle: u64,
    missed: u64,
}

impl Cadence {
    pub fn new(start: Instant, period: Duration) -> Self {
        Cadence {
            start,
            period,
            cycle: 0,
            missed: 0,
        }
    }

    /// The deadline of the current cycle.
    pub fn deadline(&self) -> Instant {
        let offset_ns = (self.period.as_nanos() as u64).saturating_mul(self.cycle);
        self.start + Duration::from_nanos(offset_ns)
    }

    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    pub fn missed(&self) -> u64 {
        self.missed
    }

    /// Moves on to the next deadline after `now`; returns how many periods that skipped
    /// (1 when on time, more when deadlines were missed).
    pub fn advance(&mut self, now: Instant) -> u64 {
        let elapsed = now.saturating_duration_since(self.start);
        let due = (elapsed.as_nanos() / self.period.as_nanos().max(1)) as u64 + 1;
        let next = due.max(self.cycle + 1);
        let skipped = next - self.cycle;
        self.missed += skipped - 1;
        self.cycle = next;
        skipped
    }
}

/// Runs the realtime loop until `duration_s` (0 = forever) or a stop request.
pub fn run(
    shell: &mut Shell,
    simulator: &mut Simulator,
    run_config: &RunConfig,
    record: bool,
    stop: &StopFlag,
) -> Outcome {
    let period = Duration::from_secs_f64(run_config.control_period_s);
    let timeout = Duration::from_secs_f64(run_config.command_timeout_s);
    let start_plant_s = simulator.time_s();
    let mut commands: Watchdog<VoltageCommand> = Watchdog::new(timeout);
    let mut disturbances: Watchdog<AppliedDisturbance> = Watchdog::new(timeout);
    let mut held_input = PlantInput::default();
    let mut trajectory = Trajectory::default();
    let mut commands_expired = false;
    let hold_started = Instant::now();
    let Some(first_command) = hold_initial_state(shell, simulator, period, stop) else {
        return Outcome {
            trajectory,
            summary: format!(
                "plant_sim realtime: never connected (initial state held {:.3} s, no voltage command arrived)",
                hold_started.elapsed().as_secs_f64()
            ),
            error: None,
        };
    };
    // The plant's time 0 is now, at its first command; stamps advance with the plant from
    // this system time (later than every stamp of the hold).
    let start_epoch_s = epoch_s();
    let started = Instant::now();
    let held_s = (started - hold_started).as_secs_f64();
    commands.receive(first_command, started);
    let mut cadence = Cadence::new(started, period);
    shell.log(
        LogLevel::Info,
        &format!(
            "realtime: period {} s, watchdog {} s, {}",
            run_config.control_period_s,
            run_config.command_timeout_s,
            if run_config.duration_s > 0.0 {
                format!("for {} s", run_config.duration_s)
            } else {
                "until stopped".to_string()
            }
        ),
    );
    while !stop.is_set() {
        let plant_time_s = simulator.time_s() - start_plant_s;
        if run_config.duration_s > 0.0 && plant_time_s >= run_config.duration_s - 1e-12 {
            break;
        }
        let state = simulator.state();
        let stamp = Time::from_secs_f64(start_epoch_s + plant_time_s).unwrap_or_default();
        shell.publish_step(simulator, &state, &held_input, stamp);

        let now = Instant::now();
        for command in shell.take_commands(None) {
            commands.receive(command, now);
        }
        for disturbance in shell.take_disturbances(None) {
            if disturbance_is_finite(&disturbance) {
                disturbances.receive(disturbance, now);
            } else {
                shell.log(
                    LogLevel::Warn,
                    "disturbance with a non-finite force, torque or voltage: ignored",
                );
            }
        }
        let (command, command_change) = commands.poll(now);
        match command_change {
            Some(Transition::Expired { age_s }) => {
                commands_expired = true;
                shell.log(
                    LogLevel::Warn,
                    &format!(
                        "watchdog: no command for {:.0} ms, voltage zeroed",
                        age_s * 1e3
                    ),
                );
            }
            // The first command is announced by the ready line, not as a resumption.
            Some(Transition::Resumed) if commands_expired => {
                shell.log(LogLevel::Info, "commands resumed");
            }
            _ => {}
        }
        let (disturbance, disturbance_change) = disturbances.poll(now);
        if let Some(Transition::Expired { age_s }) = disturbance_change {
            shell.log(
                LogLevel::Info,
                &format!(
                    "no disturbance for {:.0} ms: disturbance zeroed",
                    age_s * 1e3
                ),
            );
        }
        let injected = disturbance
            .as_ref()
            .map(|d| Injected {
                input: PlantInput {
                    voltage_v: d.voltage,
                    body_force_n: d.body_force,
                    pitch_torque_n_m: d.pitch_torque,
                },
                position_reference_offset_m: d.position_offset,
            })
            .unwrap_or_default();
        let commanded_voltage_v = command.as_ref().map(|c| c.voltage).unwrap_or(0.0);
        let input = injected.applied_to(PlantInput {
            voltage_v: commanded_voltage_v,
            ..PlantInput::default()
        });

        let skipped = cadence.advance(Instant::now());
        let report = simulator.advance(input, skipped as f64 * run_config.control_period_s);
        held_input = report.applied_input;
        if report.rejected_non_finite_input {
            shell.log(
                LogLevel::Warn,
                &format!(
                    "non-finite input (voltage command {commanded_voltage_v}) rejected by the plant, zero applied"
                ),
            );
        }
        if record {
            trajectory.samples.push(Sample {
                time_s: plant_time_s,
                state,
                commanded_voltage_v,
                applied_voltage_v: report.applied_voltage_v,
                disturbance: disturbance.as_ref().map(|d| d.value).unwrap_or(0.0),
                controller_saturated: command.as_ref().is_some_and(|c| c.saturated),
                plant_saturated: report.saturated,
                rejected_non_finite_input: report.rejected_non_finite_input,
            });
        }
        let deadline = cadence.deadline();
        let now = Instant::now();
        if deadline > now {
            std::thread::sleep(deadline - now);
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    let sim_s = simulator.time_s() - start_plant_s;
    let summary = format!(
        "plant_sim realtime: {} cycles ({sim_s:.3} s plant time) in {wall_s:.3} s wall, real-time factor {:.3}, {} missed deadlines; initial state held {held_s:.3} s until the first command",
        cadence.cycle(),
        sim_s / wall_s.max(1e-9),
        cadence.missed()
    );
    Outcome {
        trajectory,
        summary,
        error: None,
    }
}

fn epoch_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// Publishes the initial state every period, with the wall clock's stamps and without
/// integrating, until the first voltage command arrives (returned; the ready line is printed
/// then), or `None` on a stop request. Without the hold a tilted start would fall during
/// discovery, before any controller could answer.
fn hold_initial_state(
    shell: &mut Shell,
    simulator: &Simulator,
    period: Duration,
    stop: &StopFlag,
) -> Option<VoltageCommand> {
    let state = simulator.state();
    let mut cadence = Cadence::new(Instant::now(), period);
    while !stop.is_set() {
        let stamp = Time::from_secs_f64(epoch_s()).unwrap_or_default();
        shell.publish_step(simulator, &state, &PlantInput::default(), stamp);
        if let Some(command) = shell.take_commands(None).pop() {
            shell.announce_ready();
            return Some(command);
        }
        cadence.advance(Instant::now());
        let deadline = cadence.deadline();
        let now = Instant::now();
        if deadline > now {
            std::thread::sleep(deadline - now);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn watchdog_expires_and_resumes_once_each() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut watchdog = Watchdog::new(ms(50));
        assert_eq!(watchdog.poll(t0), (None, None));
        watchdog.receive(1.5, t0);
        assert_eq!(
            watchdog.poll(t0 + ms(10)),
            (Some(1.5), Some(Transition::Resumed))
        );
        assert_eq!(watchdog.poll(t0 + ms(49)), (Some(1.5), None));
        let (value, transition) = watchdog.poll(t0 + ms(60));
        assert_eq!(value, None);
        match transition {
            Some(Transition::Expired { age_s }) => assert!((age_s - 0.06).abs() < 1e-9),
            other => panic!("expected an expiry, got {other:?}"),
        }
        assert_eq!(watchdog.poll(t0 + ms(70)), (None, None));
        watchdog.receive(-2.0, t0 + ms(80));
        assert_eq!(
            watchdog.poll(t0 + ms(80)),
            (Some(-2.0), Some(Transition::Resumed))
        );
    }

    #[test]
    fn cadence_counts_missed_deadlines() {
        let t0 = Instant::now();
        let period = Duration::from_millis(1);
        let mut cadence = Cadence::new(t0, period);
        assert_eq!(cadence.deadline(), t0);
        // On time: half a period into cycle 0.
        assert_eq!(cadence.advance(t0 + Duration::from_micros(500)), 1);
        assert_eq!(cadence.deadline(), t0 + period);
        // Woke at 3.2 periods: cycles 1..3 are gone, two of them missed.
        assert_eq!(cadence.advance(t0 + Duration::from_micros(3200)), 3);
        assert_eq!(cadence.cycle(), 4);
        assert_eq!(cadence.missed(), 2);
        // Early wake-ups never move backwards.
        assert_eq!(cadence.advance(t0), 1);
        assert_eq!(cadence.cycle(), 5);
    }
}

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
//!
//! Two threads, so that nothing DDS does can delay a cycle: the *loop thread* owns the
//! simulator, waits for each absolute deadline (`rosnode::rt::Periodic`), reads the newest
//! command and disturbance from a [`Mailbox`], integrates, and hands each state to the *I/O
//! thread* through a bounded channel; it never allocates, never logs and never calls DDS
//! after it started (tests/alloc.rs counts). The I/O thread (the node's main thread) wakes on
//! each state and on each DDS sample, publishes (timed, never waiting: `rosnode::qos`),
//! puts the inputs in the mailbox with their arrival time, logs, and keeps the trajectory.

use crate::Outcome;
use crate::config::RunConfig;
use crate::outputs;
use crate::shell::{Shell, disturbance_is_finite};
use balancebot_msgs::AppliedDisturbance;
use balancebot_msgs::builtin_interfaces::Time;
use disturbance::Injected;
use plant_sim::simulator::Simulator;
use plant_sim::trajectory::{Sample, Trajectory};
use plant_sim::{PlantInput, State};
use rosnode::rt::{Periodic, TimingReport, monotonic_ns};
use rosnode::{LogLevel, StopFlag, Waiter};
use std::sync::Mutex;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::thread::Thread;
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

/// The newest input of one kind and when the I/O thread took it, for the loop thread. The
/// loop only ever `try_lock`s: if the I/O thread holds the lock that instant, the value is
/// read a cycle later; the loop never waits for it.
pub struct Mailbox<T> {
    slot: Mutex<Option<(T, Instant)>>,
}

impl<T: Copy> Default for Mailbox<T> {
    fn default() -> Self {
        Mailbox {
            slot: Mutex::new(None),
        }
    }
}

impl<T: Copy> Mailbox<T> {
    /// Replaces the value (the I/O thread).
    pub fn put(&self, value: T, received: Instant) {
        if let Ok(mut slot) = self.slot.lock() {
            *slot = Some((value, received));
        }
    }

    /// The value put since the last take, if any and if the lock is free (the loop thread).
    pub fn try_take(&self) -> Option<(T, Instant)> {
        self.slot.try_lock().ok().and_then(|mut slot| slot.take())
    }
}

/// A voltage command as the loop needs it (no strings: nothing to allocate).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CommandIn {
    pub voltage_v: f64,
    pub saturated: bool,
}

/// A disturbance as the loop needs it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DisturbanceIn {
    pub injected: Injected,
    pub value: f64,
}

/// What the loop thread tells the I/O thread.
#[derive(Clone, Copy, Debug)]
enum FromLoop {
    /// Publish this state (`accel`: the axle acceleration for the IMU).
    Publish {
        state: State,
        accel_m_s2: f64,
        stamp: Time,
    },
    /// A trajectory row (only when recording).
    Row(Sample),
    /// The first command arrived: the loop is connected.
    Connected,
    Expired {
        commands: bool,
        age_s: f64,
    },
    CommandsResumed,
    NonFiniteInput {
        voltage_v: f64,
    },
    /// The loop has ended (its summary is its thread's result).
    Finished,
}

/// How the loop thread's run went.
struct LoopResult {
    /// `None`: stopped before the first command.
    timing: Option<(Periodic, f64, f64)>,
    held_s: f64,
    channel_full: u64,
}

/// Capacity of the loop → I/O channel: 4 s of states at 1 kHz (with rows) before the loop
/// starts dropping them (counted) rather than waiting.
const CHANNEL_CAPACITY: usize = 8192;

/// Runs the realtime loop until `duration_s` (0 = forever) or a stop request.
pub fn run(
    shell: &mut Shell,
    simulator: &mut Simulator,
    run_config: &RunConfig,
    record: bool,
    stop: &StopFlag,
) -> Outcome {
    let (to_io, from_loop) = std::sync::mpsc::sync_channel::<FromLoop>(CHANNEL_CAPACITY);
    let commands: Mailbox<CommandIn> = Mailbox::default();
    let disturbances: Mailbox<DisturbanceIn> = Mailbox::default();
    let io_thread = std::thread::current();
    let mut trajectory = Trajectory::default();
    let mut refused = RefusedInputs::default();
    let started = Instant::now();
    let result = std::thread::scope(|scope| {
        let loop_thread = std::thread::Builder::new()
            .name("plant_sim loop".to_string())
            .spawn_scoped(scope, || {
                let channel = LoopChannel {
                    sender: to_io,
                    io_thread,
                    full: 0,
                };
                run_loop(
                    simulator,
                    run_config,
                    record,
                    stop,
                    channel,
                    &commands,
                    &disturbances,
                )
            })
            .expect("starting the plant's loop thread");
        refused = io_loop(
            shell,
            &from_loop,
            &commands,
            &disturbances,
            &mut trajectory,
            &loop_thread,
            run_config,
        );
        loop_thread.join()
    });
    let result = match result {
        Ok(result) => result,
        Err(_) => {
            return Outcome {
                trajectory,
                summary: "plant_sim realtime: the loop thread panicked".to_string(),
                error: Some("the realtime loop thread panicked".to_string()),
            };
        }
    };
    let Some((periodic, sim_s, wall_s)) = result.timing else {
        return Outcome {
            trajectory,
            summary: format!(
                "plant_sim realtime: never connected (initial state held {:.3} s, no voltage command arrived)",
                started.elapsed().as_secs_f64()
            ),
            error: None,
        };
    };
    let report = TimingReport {
        node: shell.node_name().to_string(),
        options: run_config.realtime_options().describe(),
        cycles: periodic.cycle(),
        missed: periodic.missed(),
        wake_latency: periodic.wake_latency().summary(),
        other: Vec::new(),
        publishers: shell.publish_stats().to_vec(),
        wake_histogram_us: periodic.wake_latency().nonzero_buckets_us(),
        late_wakeups: periodic.stalls().events().to_vec(),
    };
    let mut summary = format!(
        "plant_sim realtime: {} cycles ({sim_s:.3} s plant time) in {wall_s:.3} s wall, real-time factor {:.3}, {} missed deadlines; wake-up latency {}; longest publish {:.3} ms (longest that waited in DDS {:.3} ms), {} dropped; initial state held {:.3} s until the first command",
        periodic.cycle(),
        sim_s / wall_s.max(1e-9),
        periodic.missed(),
        report.wake_latency,
        report.longest_publish_us() / 1e3,
        report.longest_blocked_publish_us() / 1e3,
        report.dropped(),
        result.held_s,
    );
    summary.push_str(&format!("; inputs: {}", refused.describe()));
    if result.channel_full > 0 {
        summary.push_str(&format!(
            "; {} states not handed to the I/O thread (its queue was full)",
            result.channel_full
        ));
    }
    rosnode::outln!("{}", report.line());
    Outcome {
        trajectory,
        summary,
        error: None,
    }
}

/// The loop thread's end of the channel: sends never wait (a full queue drops, counted) and
/// wake the I/O thread.
struct LoopChannel {
    sender: SyncSender<FromLoop>,
    io_thread: Thread,
    full: u64,
}

impl LoopChannel {
    fn send(&mut self, message: FromLoop) {
        match self.sender.try_send(message) {
            Ok(()) => self.io_thread.unpark(),
            Err(TrySendError::Full(_)) => self.full += 1,
            Err(TrySendError::Disconnected(_)) => {}
        }
    }
}

/// Inputs the I/O thread refused before they reached the loop (or only counted), for the stop
/// summary (`inputs: name=count …`): plant_sim has no status topic.
#[derive(Debug, Default)]
struct RefusedInputs {
    /// Voltage commands with a non-finite voltage (the loop applies zero for them).
    non_finite_commands: u64,
    /// Voltage commands stamped earlier than the one before (counted only: the plant applies
    /// the newest to arrive).
    commands_stamped_backwards: u64,
    /// Disturbances with a non-finite field: ignored.
    non_finite_disturbances: u64,
}

impl RefusedInputs {
    fn describe(&self) -> String {
        format!(
            "non_finite_commands={} commands_stamped_backwards={} non_finite_disturbances={}",
            self.non_finite_commands, self.commands_stamped_backwards, self.non_finite_disturbances
        )
    }
}

/// The I/O thread: publishes what the loop hands over, takes the inputs into the mailboxes,
/// logs; returns what it refused once the loop thread has finished.
fn io_loop(
    shell: &mut Shell,
    from_loop: &Receiver<FromLoop>,
    commands: &Mailbox<CommandIn>,
    disturbances: &Mailbox<DisturbanceIn>,
    trajectory: &mut Trajectory,
    loop_thread: &std::thread::ScopedJoinHandle<'_, LoopResult>,
    run_config: &RunConfig,
) -> RefusedInputs {
    let mut refused = RefusedInputs::default();
    let waiter = Waiter::new();
    let mut newest_command_stamp: Option<Time> = None;
    let mut logged_start = false;
    loop {
        let mut finished = false;
        while let Ok(message) = from_loop.try_recv() {
            match message {
                FromLoop::Publish {
                    state,
                    accel_m_s2,
                    stamp,
                } => {
                    shell.publish_clock_and_state(&state, stamp);
                    shell.publish_sensor_messages(&state, accel_m_s2, stamp);
                }
                FromLoop::Row(sample) => trajectory.samples.push(sample),
                FromLoop::Connected => {
                    shell.announce_ready();
                    if !logged_start {
                        logged_start = true;
                        shell.log(
                            LogLevel::Info,
                            &format!(
                                "realtime: period {} s, watchdog {} s, {}; {}",
                                run_config.control_period_s,
                                run_config.command_timeout_s,
                                if run_config.duration_s > 0.0 {
                                    format!("for {} s", run_config.duration_s)
                                } else {
                                    "until stopped".to_string()
                                },
                                run_config.realtime_options().describe()
                            ),
                        );
                    }
                }
                FromLoop::Expired {
                    commands: true,
                    age_s,
                } => shell.log(
                    LogLevel::Warn,
                    &format!(
                        "watchdog: no command for {:.0} ms, voltage zeroed",
                        age_s * 1e3
                    ),
                ),
                FromLoop::Expired {
                    commands: false,
                    age_s,
                } => shell.log(
                    LogLevel::Info,
                    &format!(
                        "no disturbance for {:.0} ms: disturbance zeroed",
                        age_s * 1e3
                    ),
                ),
                FromLoop::CommandsResumed => shell.log(LogLevel::Info, "commands resumed"),
                FromLoop::NonFiniteInput { voltage_v } => shell.log(
                    LogLevel::Warn,
                    &format!(
                        "non-finite input (voltage command {voltage_v}) rejected by the plant, zero applied"
                    ),
                ),
                FromLoop::Finished => finished = true,
            }
        }
        if finished || loop_thread.is_finished() {
            return refused;
        }
        let now = Instant::now();
        let taken = shell.take_commands(Some(&waiter));
        for command in &taken {
            // Counted here; the loop applies zero for it (the simulator refuses it) until the
            // next command, and logs that (FromLoop::NonFiniteInput).
            if !command.voltage.is_finite() {
                refused.non_finite_commands += 1;
            }
            if newest_command_stamp.is_some_and(|newest| command.header.stamp < newest) {
                refused.commands_stamped_backwards += 1;
            }
            newest_command_stamp = Some(command.header.stamp);
        }
        if let Some(command) = taken.last() {
            commands.put(
                CommandIn {
                    voltage_v: command.voltage,
                    saturated: command.saturated,
                },
                now,
            );
        }
        for disturbance in shell.take_disturbances(Some(&waiter)) {
            if disturbance_is_finite(&disturbance) {
                disturbances.put(disturbance_in(&disturbance), now);
            } else {
                refused.non_finite_disturbances += 1;
                shell.log(
                    LogLevel::Warn,
                    &format!(
                        "disturbance with a non-finite field: ignored ({} so far)",
                        refused.non_finite_disturbances
                    ),
                );
            }
        }
        // Woken by the loop's next state or by a DDS sample; the timeout only bounds how long
        // a stopped loop thread goes unnoticed.
        waiter.park_until(Instant::now() + IO_WAIT_LIMIT);
    }
}

/// Longest park of the I/O thread between looks at the loop thread.
const IO_WAIT_LIMIT: Duration = Duration::from_millis(20);

fn disturbance_in(d: &AppliedDisturbance) -> DisturbanceIn {
    DisturbanceIn {
        injected: Injected {
            input: PlantInput {
                voltage_v: d.voltage,
                body_force_n: d.body_force,
                pitch_torque_n_m: d.pitch_torque,
            },
            position_reference_offset_m: d.position_offset,
        },
        value: d.value,
    }
}

/// The loop thread: the hold, then the fixed-rate loop. Allocation-free after start.
fn run_loop(
    simulator: &mut Simulator,
    run_config: &RunConfig,
    record: bool,
    stop: &StopFlag,
    mut channel: LoopChannel,
    commands: &Mailbox<CommandIn>,
    disturbances: &Mailbox<DisturbanceIn>,
) -> LoopResult {
    let period_ns = (run_config.control_period_s * 1e9).round() as u64;
    let spin_ns = run_config.realtime_options().spin_ns();
    let timeout = Duration::from_secs_f64(run_config.command_timeout_s);
    let hold_started = Instant::now();
    // Made before the thread counts as a loop thread: the hold runs on it, and it is restarted
    // (not made again) at the first command, so neither phase allocates.
    let mut periodic = Periodic::new(monotonic_ns(), period_ns, spin_ns);
    rosnode::rt::mark_loop_thread(true);
    let first_command = hold_initial_state(simulator, &mut periodic, stop, &mut channel, commands);
    let held_s = hold_started.elapsed().as_secs_f64();
    let Some(first_command) = first_command else {
        channel.send(FromLoop::Finished);
        return LoopResult {
            timing: None,
            held_s,
            channel_full: channel.full,
        };
    };
    channel.send(FromLoop::Connected);
    let start_plant_s = simulator.time_s();
    let mut command_watchdog: Watchdog<CommandIn> = Watchdog::new(timeout);
    let mut disturbance_watchdog: Watchdog<DisturbanceIn> = Watchdog::new(timeout);
    let mut held_input = PlantInput::default();
    let mut commands_expired = false;
    // The plant's time 0 is now, at its first command; stamps advance with the plant from
    // this system time (later than every stamp of the hold).
    let start_epoch_s = epoch_s();
    let started = Instant::now();
    command_watchdog.receive(first_command, started);
    periodic.restart(monotonic_ns());
    while !stop.is_set() {
        let plant_time_s = simulator.time_s() - start_plant_s;
        if run_config.duration_s > 0.0 && plant_time_s >= run_config.duration_s - 1e-12 {
            break;
        }
        let state = simulator.state();
        let stamp = Time::from_secs_f64(start_epoch_s + plant_time_s).unwrap_or_default();
        let accel_m_s2 = outputs::axle_acceleration_m_s2(simulator, &state, &held_input);
        channel.send(FromLoop::Publish {
            state,
            accel_m_s2,
            stamp,
        });

        let now = Instant::now();
        if let Some((command, received)) = commands.try_take() {
            command_watchdog.receive(command, received);
        }
        if let Some((disturbance, received)) = disturbances.try_take() {
            disturbance_watchdog.receive(disturbance, received);
        }
        let (command, command_change) = command_watchdog.poll(now);
        match command_change {
            Some(Transition::Expired { age_s }) => {
                commands_expired = true;
                channel.send(FromLoop::Expired {
                    commands: true,
                    age_s,
                });
            }
            // The first command is announced by the ready line, not as a resumption.
            Some(Transition::Resumed) if commands_expired => {
                channel.send(FromLoop::CommandsResumed);
            }
            _ => {}
        }
        let (disturbance, disturbance_change) = disturbance_watchdog.poll(now);
        if let Some(Transition::Expired { age_s }) = disturbance_change {
            channel.send(FromLoop::Expired {
                commands: false,
                age_s,
            });
        }
        let injected = disturbance.map(|d| d.injected).unwrap_or_default();
        let commanded_voltage_v = command.map(|c| c.voltage_v).unwrap_or(0.0);
        let input = injected.applied_to(PlantInput {
            voltage_v: commanded_voltage_v,
            ..PlantInput::default()
        });

        let skipped = periodic.advance(monotonic_ns());
        let report = simulator.advance(input, skipped as f64 * run_config.control_period_s);
        held_input = report.applied_input;
        if report.rejected_non_finite_input {
            channel.send(FromLoop::NonFiniteInput {
                voltage_v: commanded_voltage_v,
            });
        }
        if record {
            channel.send(FromLoop::Row(Sample {
                time_s: plant_time_s,
                state,
                commanded_voltage_v,
                applied_voltage_v: report.applied_voltage_v,
                disturbance: disturbance.map(|d| d.value).unwrap_or(0.0),
                controller_saturated: command.is_some_and(|c| c.saturated),
                plant_saturated: report.saturated,
                rejected_non_finite_input: report.rejected_non_finite_input,
            }));
        }
        // A signal ends the sleep early: look at the stop flag, then wait on.
        while periodic.wait().is_none() && !stop.is_set() {}
    }
    let wall_s = started.elapsed().as_secs_f64();
    let sim_s = simulator.time_s() - start_plant_s;
    rosnode::rt::mark_loop_thread(false);
    channel.send(FromLoop::Finished);
    LoopResult {
        timing: Some((periodic, sim_s, wall_s)),
        held_s,
        channel_full: channel.full,
    }
}

fn epoch_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// Publishes the initial state every period, with the wall clock's stamps and without
/// integrating, until the first voltage command arrives (returned), or `None` on a stop
/// request. Without the hold a tilted start would fall during discovery, before any controller
/// could answer.
fn hold_initial_state(
    simulator: &Simulator,
    periodic: &mut Periodic,
    stop: &StopFlag,
    channel: &mut LoopChannel,
    commands: &Mailbox<CommandIn>,
) -> Option<CommandIn> {
    let state = simulator.state();
    let accel_m_s2 = outputs::axle_acceleration_m_s2(simulator, &state, &PlantInput::default());
    periodic.restart(monotonic_ns());
    while !stop.is_set() {
        let stamp = Time::from_secs_f64(epoch_s()).unwrap_or_default();
        channel.send(FromLoop::Publish {
            state,
            accel_m_s2,
            stamp,
        });
        if let Some((command, _)) = commands.try_take() {
            return Some(command);
        }
        periodic.advance(monotonic_ns());
        while periodic.wait().is_none() && !stop.is_set() {}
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
}

//! The `hw_bridge` node's loop: serial frames in, estimate out over DDS; commands in over DDS,
//! through the safety supervisor, motor frames out.
//!
//! One thread, one loop. Each pass waits in one `ppoll` for the serial port, the DDS readers
//! (`voltage_command`, `disturbance`: their wake-ups make an eventfd readable,
//! [`rosnode::Waiter::with_fd`]) and the next control period tick, whichever comes first (no
//! busy polling: at 1 kHz the loop wakes about three times per period); then it reads what
//! the port has, decodes it, feeds the estimator and the supervisor; drains
//! `voltage_command` (each new command goes to the MCU at once, followed by a CommandOrigin
//! frame naming the IMU sample its state came from, in one write) and `disturbance`; once per
//! control period tick the supervisor (every timeout is checked there), refresh the motor
//! command if none went out, the arm/disarm services on the first tick every 10 ms, and the
//! host heartbeat and the status on their own periods. Publishing never waits for a reader
//! (`rosnode::qos`); every publish is timed, and the node prints its `balancebot-timing` line
//! when it stops (ticks, ticks later than one period, tick lateness, each publisher's calls,
//! drops and longest call).
//!
//! `state` is published for the IMU samples that fall on the control period's grid (device
//! time), stamped with the wall-clock time of their arrival; `imu` and `joint_states` with the
//! states that fall on their own grids (`telemetry.*_rate_hz`), with the same stamp.
//! Safety time is this process's monotonic clock.

use crate::config::{BridgeConfig, LONG_ABOUT, NODE_NAME, TelemetryConfig};
use crate::link::{SerialLink, WriteOutcome};
use crate::status;
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::geometry_msgs::{Quaternion, Vector3};
use balancebot_msgs::sensor_msgs::{COVARIANCE_NOT_PROVIDED, Imu, JointState};
use balancebot_msgs::std_msgs::Header;
use balancebot_msgs::std_srvs::{Trigger, TriggerRequest, TriggerResponse};
use balancebot_msgs::{AppliedDisturbance, BridgeStatus, StateEstimate, VoltageCommand};
use clap::Parser;
use hw_bridge::calibration::CalibrationProgress;
use hw_bridge::estimator::{ImuUpdate, StateEstimator};
use hw_bridge::protocol::{
    Frame, FrameDecoder, FrameEncoder, FrameError, ImuSample, McuFaults, Message, MotorCommand,
    external_input,
};
use hw_bridge::safety::{
    Action, Fault, LinkState, SafetyInput, SafetyOutput, SafetySupervisor, WheelVoltages,
};
use hw_bridge::units::TimestampUnwrapper;
use plant_sim::State;
use plant_sim::trajectory::{Sample, Trajectory};
use rosnode::rt::{LatencyHistogram, StallEvent, StallLog, TimingReport};
use rosnode::topics::{
    self, DISTURBANCE, IMU, JOINT_STATES, READY_LINE_PREFIX, STATE, VOLTAGE_COMMAND,
};
use rosnode::{
    LogLevel, LoopPublisher, NodeSetup, RosArgs, RosNode, Server, StopFlag, Subscription, Waiter,
    drain, qos,
};
use std::collections::VecDeque;
use std::io::Write as _;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Longest a serial read or write may take once the port is ready (a write to a full buffer
/// drops the frame after it).
pub const SERIAL_POLL: Duration = Duration::from_micros(200);

pub use rosnode::topics::{
    ARM_BRIDGE as ARM_SERVICE, BRIDGE_STATUS as STATUS_TOPIC, DISARM_BRIDGE as DISARM_SERVICE,
};

/// How many published states are remembered to find the IMU sample a command answers.
const ORIGIN_MEMORY: usize = 512;

/// Faults trigger an immediate status message, but not more often than this.
const MIN_STATUS_GAP: Duration = Duration::from_millis(10);

/// How often the arm and disarm services are looked at (at most: on the first tick after).
const SERVICE_PERIOD: Duration = Duration::from_millis(10);

/// How often `arm_on_start` retries while the robot is not yet upright or calibrated.
const AUTO_ARM_RETRY: Duration = Duration::from_millis(500);

/// The node's own command line: nothing but `--help`; everything else is `--ros-args`.
#[derive(Parser, Debug)]
#[command(
    name = "hw_bridge",
    about = "balancebot's hardware bridge node: serial link to the robot's microcontroller, in place of plant_sim",
    long_about = LONG_ABOUT,
    after_help = "Usage: hw_bridge --ros-args --params-file config/hw_bridge.yaml -p port:=/dev/ttyACM0 -p arm_on_start:=true"
)]
struct Options {}

/// Runs the node with `args` (program name first).
pub fn run(args: Vec<String>) -> Result<(), String> {
    let (own_args, ros_args) = RosArgs::split(args).map_err(|e| e.to_string())?;
    if let Err(error) = Options::try_parse_from(own_args) {
        error.exit();
    }
    let node_name = ros_args.node_name.clone().unwrap_or(NODE_NAME.to_string());
    // Parameters first, so a bad file fails before any DDS participant exists.
    let parameters = rosnode::load_parameters(params::ParameterSet::new(), &ros_args, &node_name)
        .map_err(|e| e.to_string())?;
    let config = BridgeConfig::read(&parameters, &node_name).map_err(|e| e.to_string())?;
    let estimator = StateEstimator::new(config.estimation).map_err(|e| e.to_string())?;
    let safety = SafetySupervisor::new(config.safety).map_err(|e| e.to_string())?;
    let stop = rosnode::stop_flag().map_err(|e| format!("installing signal handlers: {e}"))?;
    // Before the participant exists, so that RustDDS's threads inherit the priority.
    config.run.realtime_options().apply()?;
    let setup = NodeSetup::from_env(NODE_NAME).map_err(|e| e.to_string())?;
    let node = RosNode::new(setup, &ros_args).map_err(|e| e.to_string())?;
    let mut bridge = Bridge::new(node, config, estimator, safety).map_err(|e| e.to_string())?;
    bridge.run_loop(&stop);
    bridge.finish(stop.is_set())
}

struct Endpoints {
    state: LoopPublisher<StateEstimate>,
    imu: LoopPublisher<Imu>,
    joint_states: LoopPublisher<JointState>,
    status: LoopPublisher<BridgeStatus>,
    commands: Subscription<VoltageCommand>,
    disturbances: Subscription<AppliedDisturbance>,
    arm: Server<TriggerRequest, TriggerResponse>,
    disarm: Server<TriggerRequest, TriggerResponse>,
}

struct Bridge {
    node: RosNode,
    io: Endpoints,
    config: BridgeConfig,
    estimator: StateEstimator,
    safety: SafetySupervisor,
    link: Option<SerialLink>,
    decoder: FrameDecoder,
    encoder: FrameEncoder,
    started: Instant,
    /// What the supervisor said the motors get now.
    command: WheelVoltages,
    was_armed: bool,
    last_motor_sent: Option<Instant>,
    last_command_at: Option<Instant>,
    last_origin_sent: Option<u32>,
    /// (stamp of a published state, device timestamp of its IMU sample), newest last.
    origins: VecDeque<(Time, u32)>,
    imu_clock: TimestampUnwrapper,
    publish_grid: PublishGrid,
    /// Which published states also go out as `imu` and as `joint_states`.
    imu_grid: PublishGrid,
    joints_grid: PublishGrid,
    /// Pending status fault bits and the newest fault's text.
    fault_bits: u32,
    last_fault: String,
    last_status: Option<Instant>,
    status_due: bool,
    mcu_faults: McuFaults,
    imu_config_checked: bool,
    reconnects: u32,
    opened_once: bool,
    bad_frames_logged: u64,
    calibration_restarts_logged: u64,
    auto_armed: bool,
    next_auto_arm: Instant,
    command_after_arm: bool,
    ready_at: Option<Instant>,
    trajectory: Trajectory,
    /// The push last sent to the MCU (N, N·m) and when a `disturbance` last asked for it; a
    /// zero is sent once the messages stop.
    push_sent: (f64, f64),
    push_seen: Option<Instant>,
    disturbance_warned: bool,
    tx_dropped: u64,
    /// Wakes for the port, the DDS readers and the tick in one `ppoll`.
    waiter: Waiter,
    ticks: TickTiming,
}

impl Bridge {
    fn new(
        mut node: RosNode,
        config: BridgeConfig,
        estimator: StateEstimator,
        safety: SafetySupervisor,
    ) -> Result<Bridge, rosnode::NodeError> {
        let io = Endpoints {
            state: node.loop_publisher(STATE, qos::reliable())?,
            imu: node.loop_publisher(IMU, qos::sensor_data())?,
            joint_states: node.loop_publisher(JOINT_STATES, qos::sensor_data())?,
            status: node.loop_publisher(STATUS_TOPIC, qos::status())?,
            commands: node.subscription(VOLTAGE_COMMAND, qos::reliable())?,
            disturbances: node.subscription(DISTURBANCE, qos::disturbance())?,
            arm: node.server::<Trigger>(ARM_SERVICE)?,
            disarm: node.server::<Trigger>(DISARM_SERVICE)?,
        };
        let now = Instant::now();
        let period_s = config.run.control_period_s;
        let telemetry = config.telemetry;
        Ok(Bridge {
            node,
            io,
            config,
            estimator,
            safety,
            link: None,
            decoder: FrameDecoder::new(),
            encoder: FrameEncoder::new(),
            started: now,
            command: WheelVoltages::default(),
            was_armed: false,
            last_motor_sent: None,
            last_command_at: None,
            last_origin_sent: None,
            origins: VecDeque::with_capacity(ORIGIN_MEMORY),
            imu_clock: TimestampUnwrapper::default(),
            publish_grid: PublishGrid::new(period_s),
            imu_grid: PublishGrid::with_slack(
                TelemetryConfig::period_s(telemetry.imu_rate_hz),
                0.25 * period_s,
            ),
            joints_grid: PublishGrid::with_slack(
                TelemetryConfig::period_s(telemetry.joint_states_rate_hz),
                0.25 * period_s,
            ),
            fault_bits: 0,
            last_fault: String::new(),
            last_status: None,
            status_due: true,
            mcu_faults: McuFaults::NONE,
            imu_config_checked: false,
            reconnects: 0,
            opened_once: false,
            bad_frames_logged: 0,
            calibration_restarts_logged: 0,
            auto_armed: false,
            next_auto_arm: now,
            command_after_arm: false,
            ready_at: None,
            trajectory: Trajectory::default(),
            push_sent: (0.0, 0.0),
            push_seen: None,
            disturbance_warned: false,
            tx_dropped: 0,
            waiter: Waiter::with_fd()
                .map_err(|e| rosnode::NodeError::Dds(format!("making the loop's eventfd: {e}")))?,
            ticks: TickTiming::new(period_s),
        })
    }

    fn log(&self, level: LogLevel, message: &str) {
        self.node.log(level, message);
    }

    fn now_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn run_loop(&mut self, stop: &StopFlag) {
        let period = Duration::from_secs_f64(self.config.run.control_period_s);
        let heartbeat = Duration::from_secs_f64(self.config.heartbeat_period_s);
        let status_period = Duration::from_secs_f64(self.config.status_period_s);
        let mut next_tick = Instant::now();
        let mut next_heartbeat = Instant::now();
        let mut next_service = Instant::now();
        self.log(
            LogLevel::Info,
            &format!(
                "port {} at {} baud, estimator {}, period {} s, {}{}",
                self.config.port,
                self.config.baud,
                self.config.estimator_name(),
                self.config.run.control_period_s,
                if self.config.run.duration_s > 0.0 {
                    format!("for {} s once connected", self.config.run.duration_s)
                } else {
                    "until stopped".to_string()
                },
                if self.config.arm_on_start {
                    ", arming on start"
                } else {
                    ", arm with the hw_bridge/arm service"
                }
            ),
        );
        while !stop.is_set() {
            // Wait for the port, a DDS sample or the next tick. Heartbeats and status are far
            // slower than the tick and are looked at on every pass.
            let until = next_tick.min(next_heartbeat);
            let timeout = until.saturating_duration_since(Instant::now());
            let fd = self.link.as_ref().map(SerialLink::raw_fd);
            let port_ready = match self.waiter.wait_fd(fd, timeout) {
                Ok(ready) => ready,
                Err(e) => {
                    self.log(LogLevel::Error, &format!("waiting for the port: {e}"));
                    std::thread::sleep(period.min(Duration::from_millis(1)));
                    false
                }
            };
            if port_ready {
                self.poll_serial();
            }
            self.take_commands();
            self.take_disturbances();
            let now = Instant::now();
            if now >= next_tick {
                self.ticks.tick(now.saturating_duration_since(next_tick));
                // Services at most every SERVICE_PERIOD: each look is a read system call on
                // each server's RustDDS notifications (two thousand a second if every 1 kHz
                // tick looked), and an arm request can wait 10 ms.
                if now >= next_service {
                    self.serve_arming();
                    next_service = now + SERVICE_PERIOD;
                }
                self.handle(SafetyInput::Tick);
                next_tick = if now > next_tick + period {
                    now + period
                } else {
                    next_tick + period
                };
                let refresh_due = self
                    .last_motor_sent
                    .is_none_or(|t| now.saturating_duration_since(t) >= period);
                if refresh_due {
                    self.send_motor(None);
                }
                self.auto_arm(now);
                self.expire_push(now);
            }
            if now >= next_heartbeat {
                let host_time_ms = self.started.elapsed().as_millis() as u32;
                self.send(&Message::HostHeartbeat { host_time_ms });
                next_heartbeat = now + heartbeat;
            }
            let status_gap = self.last_status.map(|t| now.saturating_duration_since(t));
            if status_gap.is_none_or(|gap| gap >= status_period)
                || (self.status_due && status_gap.is_none_or(|gap| gap >= MIN_STATUS_GAP))
            {
                self.publish_status();
            }
            if let Some(ready) = self.ready_at
                && self.config.run.duration_s > 0.0
                && ready.elapsed().as_secs_f64() >= self.config.run.duration_s
            {
                break;
            }
        }
    }

    /// Disarms, zeroes the motors, writes the CSV and prints the summary line.
    fn finish(mut self, signalled: bool) -> Result<(), String> {
        if signalled {
            self.log(LogLevel::Info, "stopped by a signal");
        }
        self.handle(SafetyInput::DisarmRequest);
        self.send_motor(None);
        self.publish_status();
        if let Some(path) = self.config.run.trajectory_csv() {
            std::fs::write(path, self.trajectory.to_csv())
                .map_err(|e| format!("run.trajectory_csv: writing {}: {e}", path.display()))?;
            self.log(
                LogLevel::Info,
                &format!(
                    "trajectory ({} rows) written to {}",
                    self.trajectory.samples.len(),
                    path.display()
                ),
            );
        }
        let stats = *self.decoder.stats();
        let connected_s = self.ready_at.map_or(0.0, |t| t.elapsed().as_secs_f64());
        let report = TimingReport {
            node: self.node.name().to_string(),
            options: self.config.run.realtime_options().describe(),
            cycles: self.ticks.ticks,
            missed: self.ticks.missed,
            wake_latency: self.ticks.lateness.summary(),
            other: Vec::new(),
            publishers: vec![
                self.io.state.stats().clone(),
                self.io.imu.stats().clone(),
                self.io.joint_states.stats().clone(),
                self.io.status.stats().clone(),
            ],
            wake_histogram_us: self.ticks.lateness.nonzero_buckets_us(),
            late_wakeups: self.ticks.late.events().to_vec(),
        };
        rosnode::outln!("{}", report.line());
        rosnode::outln!(
            "hw_bridge: {connected_s:.3} s connected, frames {} ok / {} bad ({} missed by sequence), {} reconnects, {} frames not written; {} ticks, {} later than one period, tick lateness {}; longest publish {:.3} ms (longest that waited in DDS {:.3} ms), {} dropped, {} failed",
            stats.frames_ok,
            stats.total_errors(),
            stats.frames_missed,
            self.reconnects,
            self.tx_dropped,
            report.cycles,
            report.missed,
            report.wake_latency,
            report.longest_publish_us() / 1e3,
            report.longest_blocked_publish_us() / 1e3,
            report.dropped(),
            report.publishers.iter().map(|p| p.failed).sum::<u64>()
        );
        let _ = std::io::stdout().flush();
        Ok(())
    }

    // -- safety ---------------------------------------------------------------------------

    /// Feeds `input` to the supervisor and carries out what it says; returns its faults.
    fn handle(&mut self, input: SafetyInput) -> Vec<Fault> {
        let out = self.safety.handle(self.now_s(), input);
        self.apply(out)
    }

    fn apply(&mut self, out: SafetyOutput) -> Vec<Fault> {
        self.command = out.command;
        let faults: Vec<Fault> = out.faults.iter().map(|f| f.fault).collect();
        for fault in &faults {
            self.report(fault);
        }
        if out.armed != self.was_armed {
            self.was_armed = out.armed;
            self.status_due = true;
            if out.armed {
                self.command_after_arm = false;
                self.log(LogLevel::Info, "armed");
            } else {
                self.log(LogLevel::Warn, "disarmed: motors at 0 V");
            }
        }
        for action in out.actions {
            match action {
                Action::SendArm => self.send(&Message::Arm),
                Action::SendDisarm(reason) => self.send(&Message::Disarm {
                    reason: reason as u8,
                }),
                Action::Reconnect { attempt } => self.reconnect(attempt),
            }
        }
        faults
    }

    fn report(&mut self, fault: &Fault) {
        self.fault_bits |= status::fault_bit(fault);
        self.status_due = true;
        let c = &self.config.safety;
        let text = status::describe(
            fault,
            (c.cutoff_tilt_rad, c.command_timeout_s, c.link_timeout_s),
        );
        // A noisy line can bring hundreds of bad frames a second: the count is in the status.
        if let Fault::BadFrame(_) = fault {
            self.bad_frames_logged += 1;
            let n = self.bad_frames_logged;
            if n > 10 && !n.is_power_of_two() {
                self.last_fault = text;
                return;
            }
        }
        self.log(status::fault_level(fault), &text);
        self.last_fault = text;
    }

    fn auto_arm(&mut self, now: Instant) {
        if !self.config.arm_on_start || self.auto_armed || now < self.next_auto_arm {
            return;
        }
        let Some(tilt) = self.estimator.tilt() else {
            return;
        };
        if !matches!(self.safety.link(), LinkState::Up { .. }) {
            return;
        }
        // Released without a controller behind it, the robot would simply fall: wait until
        // voltage commands are arriving.
        let timeout = Duration::from_secs_f64(self.config.safety.command_timeout_s);
        if self
            .last_command_at
            .is_none_or(|t| now.saturating_duration_since(t) > timeout)
        {
            return;
        }
        self.next_auto_arm = now + AUTO_ARM_RETRY;
        if tilt.tilt_rad.abs() > self.config.safety.arm_max_tilt_rad {
            self.log(
                LogLevel::Warn,
                &format!(
                    "arm_on_start: waiting for upright (tilt {:.3} rad, need ≤ {} rad)",
                    tilt.tilt_rad, self.config.safety.arm_max_tilt_rad
                ),
            );
            return;
        }
        self.handle(SafetyInput::ArmRequest);
        if self.safety.is_armed() {
            self.auto_armed = true;
            self.log(LogLevel::Info, "arm_on_start: armed");
        }
    }

    fn serve_arming(&mut self) {
        while let Ok(Some((id, _request))) = self.io.arm.receive_request() {
            let faults = self.handle(SafetyInput::ArmRequest);
            let refusal = faults.iter().find(|f| matches!(f, Fault::ArmRefused(_)));
            let response = match refusal {
                None if self.safety.is_armed() => TriggerResponse {
                    success: true,
                    message: "armed".into(),
                },
                Some(fault) => TriggerResponse {
                    success: false,
                    message: status::describe(fault, (0.0, 0.0, 0.0)),
                },
                None => TriggerResponse {
                    success: false,
                    message: "not armed".into(),
                },
            };
            if let Err(e) = self.io.arm.send_response(id, response) {
                self.log(
                    LogLevel::Warn,
                    &format!("{ARM_SERVICE}: reply failed: {e:?}"),
                );
            }
        }
        while let Ok(Some((id, _request))) = self.io.disarm.receive_request() {
            self.handle(SafetyInput::DisarmRequest);
            self.send_motor(None);
            let response = TriggerResponse {
                success: true,
                message: "disarmed".into(),
            };
            if let Err(e) = self.io.disarm.send_response(id, response) {
                self.log(
                    LogLevel::Warn,
                    &format!("{DISARM_SERVICE}: reply failed: {e:?}"),
                );
            }
        }
    }

    // -- serial ---------------------------------------------------------------------------

    fn reconnect(&mut self, attempt: u32) {
        self.link = None;
        if self.opened_once {
            self.reconnects += 1;
        }
        match SerialLink::open(&self.config.port, self.config.baud, SERIAL_POLL) {
            Ok(link) => {
                self.link = Some(link);
                self.opened_once = true;
                self.decoder.reset();
                // A new session may be a rebooted MCU: calibrate again, from fresh clocks.
                self.estimator.reset();
                self.imu_clock.reset();
                self.publish_grid.reset();
                self.imu_grid.reset();
                self.joints_grid.reset();
                self.imu_config_checked = false;
                self.last_origin_sent = None;
                self.origins.clear();
                self.push_sent = (0.0, 0.0);
                self.log(
                    LogLevel::Info,
                    &format!(
                        "opened {} (attempt {attempt}); calibrating: hold the robot still",
                        self.config.port
                    ),
                );
                self.handle(SafetyInput::EstimatorReady(false));
                self.handle(SafetyInput::LinkOpened);
                // One delimiter flushes whatever partial frame the MCU's decoder holds.
                self.send_raw(&[0], 1);
            }
            Err(e) => {
                self.log(LogLevel::Warn, &format!("reconnect attempt {attempt}: {e}"));
                self.handle(SafetyInput::LinkClosed);
            }
        }
    }

    fn link_lost(&mut self, why: String) {
        if self.link.take().is_some() {
            self.log(LogLevel::Error, &format!("serial link lost: {why}"));
            self.handle(SafetyInput::LinkClosed);
        }
    }

    fn send(&mut self, message: &Message) {
        if self.link.is_none() {
            return;
        }
        let bytes = self.encoder.encode(message);
        self.send_raw(&bytes, 1);
    }

    /// Writes `bytes`, which hold `frames` frames (counted as not written if the write drops).
    fn send_raw(&mut self, bytes: &[u8], frames: u64) {
        let Some(link) = &mut self.link else {
            return;
        };
        match link.write(bytes) {
            WriteOutcome::Sent => {}
            WriteOutcome::Dropped => self.tx_dropped += frames,
            WriteOutcome::Failed(e) => self.link_lost(format!("write: {e}")),
        }
    }

    /// Sends the supervisor's current command, and after it which IMU sample it answers, in one
    /// write (one system call a command, not two).
    fn send_motor(&mut self, origin: Option<u32>) {
        let command = MotorCommand::from_volts(self.command.left_v, self.command.right_v);
        self.last_motor_sent = Some(Instant::now());
        let new_origin = origin.filter(|ts| self.last_origin_sent != Some(*ts));
        if new_origin.is_some() {
            self.last_origin_sent = new_origin;
        }
        if self.link.is_none() {
            return;
        }
        let mut bytes = self.encoder.encode(&Message::MotorCommand(command));
        let mut frames = 1;
        if let Some(sample_timestamp_us) = new_origin {
            bytes.extend(self.encoder.encode(&Message::CommandOrigin {
                sample_timestamp_us,
            }));
            frames += 1;
        }
        self.send_raw(&bytes, frames);
    }

    fn poll_serial(&mut self) {
        let Some(link) = &mut self.link else {
            return;
        };
        let mut buf = [0u8; 4096];
        match link.read(&mut buf) {
            Ok(0) => {}
            Ok(n) => {
                let mut frames = Vec::new();
                self.decoder.feed_with(&buf[..n], |f| frames.push(f));
                let mut batch = Batch::default();
                for frame in frames {
                    self.on_frame(frame, &mut batch);
                }
                // Estimates first: after this process was descheduled for a while, the first
                // frame of the backlog must not find the previous estimate "stale" when the
                // backlog itself holds fresh ones.
                for input in batch.estimates {
                    self.handle(input);
                }
                if batch.valid_frames > 0 {
                    self.handle(SafetyInput::FrameReceived);
                }
                for input in batch.others {
                    self.handle(input);
                }
            }
            Err(e) => self.link_lost(format!("read: {e}")),
        }
    }

    fn on_frame(&mut self, frame: Result<Frame, FrameError>, batch: &mut Batch) {
        let frame = match frame {
            Ok(frame) => frame,
            Err(e) => {
                batch.others.push(SafetyInput::BadFrame(e.kind()));
                return;
            }
        };
        if frame.message.frame_type().is_host_to_mcu() {
            // intact but from the wrong direction (e.g. an echoing line): not a sign of life
            return;
        }
        batch.valid_frames += 1;
        match frame.message {
            Message::Imu(sample) => self.on_imu(&sample, batch),
            Message::Encoders(sample) => self.estimator.on_encoders(&sample),
            Message::McuHeartbeat(status) => {
                self.mcu_faults = status.faults;
                let expected = self.config.estimation.imu.config_byte();
                if !self.imu_config_checked {
                    self.imu_config_checked = true;
                    if status.imu_config != expected {
                        self.log(
                            LogLevel::Error,
                            &format!(
                                "the MCU's IMU ranges (imu_config 0x{:02x}) differ from estimation.imu (0x{expected:02x}): the estimate is scaled wrongly",
                                status.imu_config
                            ),
                        );
                    }
                }
                batch.others.push(SafetyInput::McuStatus {
                    armed: status.armed,
                    faults: status.faults,
                });
            }
            Message::Fault(report) => self.log(
                LogLevel::Warn,
                &format!(
                    "MCU fault report: raised {} (active {})",
                    status::mcu_fault_names(report.raised),
                    status::mcu_fault_names(report.active)
                ),
            ),
            _ => {}
        }
    }

    fn on_imu(&mut self, sample: &ImuSample, batch: &mut Batch) {
        let device_s = self.imu_clock.unwrap(sample.timestamp_us) as f64 * 1e-6;
        match self.estimator.on_imu(sample) {
            ImuUpdate::Calibrated(c) => {
                self.log(
                    LogLevel::Info,
                    &format!(
                        "calibrated from {} samples: gyro bias [{:.4}, {:.4}, {:.4}] rad/s, tilt {:.4} rad",
                        c.sample_count,
                        c.gyro_bias_rad_s[0],
                        c.gyro_bias_rad_s[1],
                        c.gyro_bias_rad_s[2],
                        c.initial_tilt_rad
                    ),
                );
                batch.estimates.push(SafetyInput::EstimatorReady(true));
                batch.estimates.push(SafetyInput::TiltEstimate {
                    tilt_rad: c.initial_tilt_rad,
                });
            }
            ImuUpdate::Estimated(tilt) => {
                batch.estimates.push(SafetyInput::TiltEstimate {
                    tilt_rad: tilt.tilt_rad,
                });
            }
            ImuUpdate::Calibrating(CalibrationProgress::Restarted(why)) => {
                self.calibration_restarts_logged += 1;
                if self.calibration_restarts_logged.is_power_of_two() {
                    self.log(
                        LogLevel::Warn,
                        &format!(
                            "calibration restarted ({why:?}): hold the robot still ({} restarts)",
                            self.calibration_restarts_logged
                        ),
                    );
                }
            }
            ImuUpdate::Gap { gap_s } => self.log(
                LogLevel::Warn,
                &format!(
                    "IMU gap of {:.1} ms: tilt filter restarted from the accelerometer",
                    gap_s * 1e3
                ),
            ),
            ImuUpdate::Calibrating(_) | ImuUpdate::Ignored => {}
        }
        let Some(state) = self.estimator.state() else {
            return;
        };
        if self.publish_grid.due(device_s) {
            self.publish(&state, sample, device_s);
        }
    }

    // -- DDS ------------------------------------------------------------------------------

    /// `state` every period; `imu` and `joint_states` with the states their rates pick (each
    /// publish also costs a wake-up of RustDDS's event loop thread).
    fn publish(&mut self, state: &State, sample: &ImuSample, device_s: f64) {
        let epoch_s = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0);
        let stamp = Time::from_secs_f64(epoch_s).unwrap_or_default();
        if self.origins.len() == ORIGIN_MEMORY {
            self.origins.pop_front();
        }
        self.origins.push_back((stamp, sample.timestamp_us));
        // the loop's writer: replaced when a reliable reader falls a window behind
        self.io.state.publish_renewing(&mut self.node, || {
            topics::state_message(
                stamp,
                state.position_m,
                state.velocity_m_s,
                state.tilt_rad,
                state.tilt_rate_rad_s,
            )
        });

        if self.imu_grid.due(device_s) {
            self.publish_imu(stamp, state, sample);
        }
        if self.joints_grid.due(device_s) {
            let r = self.config.estimation.odometry.encoder.wheel_radius_m;
            let joints = topics::wheel_joint_states(stamp, state.position_m, state.velocity_m_s, r);
            self.io.joint_states.publish_logged(&self.node, joints);
        }

        if let Some(ready) = self.ready_at
            && self.config.run.trajectory_csv().is_some()
        {
            let voltage_v = (self.command.left_v + self.command.right_v) / 2.0;
            self.trajectory.samples.push(Sample {
                time_s: ready.elapsed().as_secs_f64(),
                state: *state,
                commanded_voltage_v: voltage_v,
                applied_voltage_v: voltage_v,
                disturbance: 0.0,
                controller_saturated: false,
                plant_saturated: voltage_v.abs() >= self.config.safety.voltage_limit_v,
                rejected_non_finite_input: false,
            });
        }
    }

    fn publish_imu(&mut self, stamp: Time, state: &State, sample: &ImuSample) {
        let si = self
            .config
            .estimation
            .imu
            .to_si(sample.accel_lsb, sample.gyro_lsb);
        let bias = self
            .estimator
            .calibration()
            .map_or([0.0; 3], |c| c.gyro_bias_rad_s);
        let imu = Imu {
            header: Header::new(stamp, topics::IMU_FRAME),
            orientation: Quaternion::from_pitch(state.tilt_rad),
            orientation_covariance: COVARIANCE_NOT_PROVIDED,
            angular_velocity: Vector3 {
                x: si.gyro_rad_s[0] - bias[0],
                y: si.gyro_rad_s[1] - bias[1],
                z: si.gyro_rad_s[2] - bias[2],
            },
            angular_velocity_covariance: COVARIANCE_NOT_PROVIDED,
            linear_acceleration: Vector3 {
                x: si.accel_m_s2[0],
                y: si.accel_m_s2[1],
                z: si.accel_m_s2[2],
            },
            linear_acceleration_covariance: COVARIANCE_NOT_PROVIDED,
        };
        self.io.imu.publish_logged(&self.node, imu);
    }

    fn take_commands(&mut self) {
        let commands = drain(
            &self.io.commands,
            VOLTAGE_COMMAND,
            &self.node,
            Some(&self.waiter),
        );
        if commands.is_empty() {
            return;
        }
        let mut origin = None;
        for command in commands {
            let stamp = command.header.stamp;
            origin = self
                .origins
                .iter()
                .rev()
                .find(|(s, _)| *s == stamp)
                .map(|(_, ts)| *ts);
            self.handle(SafetyInput::Command {
                left_v: command.voltage,
                right_v: command.voltage,
            });
        }
        self.last_command_at = Some(Instant::now());
        self.send_motor(origin);
        if self.safety.is_armed() && !self.command_after_arm {
            self.command_after_arm = true;
            if self.ready_at.is_none() {
                self.ready_at = Some(Instant::now());
                let mut stdout = std::io::stdout().lock();
                let _ = writeln!(stdout, "{READY_LINE_PREFIX} {}", self.node.name());
                let _ = stdout.flush();
                self.log(
                    LogLevel::Info,
                    "calibrated, armed and commanded: loop connected",
                );
            }
        }
    }

    fn take_disturbances(&mut self) {
        let disturbances = drain(
            &self.io.disturbances,
            DISTURBANCE,
            &self.node,
            Some(&self.waiter),
        );
        let Some(newest) = disturbances.last() else {
            return;
        };
        if !self.config.hil.forward_disturbance {
            if !self.disturbance_warned {
                self.disturbance_warned = true;
                self.log(
                    LogLevel::Warn,
                    "disturbance received and ignored: a real robot cannot be pushed by a message (hil.forward_disturbance:=true forwards it to mcu_emulator)",
                );
            }
            return;
        }
        let (force_n, torque_n_m) = (newest.body_force, newest.pitch_torque);
        if !(force_n.is_finite() && torque_n_m.is_finite()) {
            self.log(
                LogLevel::Warn,
                "disturbance with a non-finite force or torque: ignored",
            );
            return;
        }
        if (newest.voltage != 0.0 || newest.position_offset != 0.0) && !self.disturbance_warned {
            self.disturbance_warned = true;
            self.log(
                LogLevel::Warn,
                "only body-force and pitch-torque disturbances are forwarded to the emulator",
            );
        }
        // Sent on change only: a disturbance node publishes every period, the emulator holds
        // the last push, and the serial line has other work.
        if (force_n, torque_n_m) != self.push_sent {
            self.send(&external_input(force_n, torque_n_m));
            self.push_sent = (force_n, torque_n_m);
        }
        self.push_seen = Some(Instant::now());
    }

    /// A push whose messages stopped is withdrawn after the command watchdog time, as plant_sim
    /// zeroes a stale disturbance (the emulator would otherwise hold it forever).
    fn expire_push(&mut self, now: Instant) {
        let timeout = Duration::from_secs_f64(self.config.safety.command_timeout_s);
        if self.push_sent != (0.0, 0.0)
            && self
                .push_seen
                .is_none_or(|t| now.saturating_duration_since(t) > timeout)
        {
            self.push_sent = (0.0, 0.0);
            self.send(&external_input(0.0, 0.0));
        }
    }

    fn publish_status(&mut self) {
        let epoch_s = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0);
        let stats = self.decoder.stats();
        let status = BridgeStatus {
            header: Header::new(Time::from_secs_f64(epoch_s).unwrap_or_default(), ""),
            armed: self.safety.is_armed(),
            link: status::link_name(self.safety.link()).into(),
            estimator: if self.estimator.is_ready() {
                self.config.estimator_name().into()
            } else {
                "calibrating".into()
            },
            faults: self.fault_bits,
            last_fault: self.last_fault.clone(),
            mcu_faults: self.mcu_faults.0,
            bad_frames: stats.total_errors(),
            frames_ok: stats.frames_ok,
            command_age: self
                .last_command_at
                .map_or(f64::NAN, |t| t.elapsed().as_secs_f64()),
            voltage: (self.command.left_v + self.command.right_v) / 2.0,
            reconnects: self.reconnects,
        };
        self.io.status.publish_logged(&self.node, status);
        self.fault_bits = 0;
        self.status_due = false;
        self.last_status = Some(Instant::now());
    }
}

/// The loop's ticks: how late each was handled after its time (the wait ends at it, unless
/// serial or DDS work was in the way), how many came later than one period, and when the
/// ones over 1 ms were (so that a benchmark can tell the machine's stalls from the node's).
struct TickTiming {
    period: Duration,
    ticks: u64,
    missed: u64,
    lateness: LatencyHistogram,
    late: StallLog,
}

impl TickTiming {
    fn new(period_s: f64) -> TickTiming {
        TickTiming {
            period: Duration::from_secs_f64(period_s),
            ticks: 0,
            missed: 0,
            lateness: LatencyHistogram::new(),
            late: StallLog::default(),
        }
    }

    fn tick(&mut self, late: Duration) {
        self.ticks += 1;
        let late_ns = late.as_nanos() as u64;
        self.lateness.record(late_ns);
        let now_ns = rosnode::rt::monotonic_ns();
        self.late
            .note(now_ns.saturating_sub(late_ns), late_ns, StallEvent::WAKE);
        if late > self.period {
            self.missed += 1;
        }
    }
}

/// Which IMU samples (by device time) are published: one per control period, on a grid that
/// starts at the first sample. A quarter period of slack makes an IMU and a control rate that
/// are equal (or multiples) meet on every grid point despite timestamp jitter; after a gap the
/// grid restarts at the sample that ends it instead of publishing a burst.
#[derive(Clone, Debug, PartialEq)]
pub struct PublishGrid {
    period_s: f64,
    slack_s: f64,
    next_s: Option<f64>,
}

impl PublishGrid {
    pub fn new(period_s: f64) -> PublishGrid {
        PublishGrid::with_slack(period_s, 0.25 * period_s)
    }

    /// A grid of `period_s` over samples that come every `slack_s / 0.25` s: a telemetry grid
    /// over the published states, whose slack is the states' jitter, not its own period's
    /// quarter (which would pick a sample a quarter of its period early).
    pub fn with_slack(period_s: f64, slack_s: f64) -> PublishGrid {
        PublishGrid {
            period_s,
            slack_s,
            next_s: None,
        }
    }

    /// True when the sample at device time `device_s` is to be published.
    pub fn due(&mut self, device_s: f64) -> bool {
        let slack_s = self.slack_s;
        if self.next_s.is_some_and(|next| device_s + slack_s < next) {
            return false;
        }
        let mut next = self.next_s.unwrap_or(device_s) + self.period_s;
        if next + slack_s <= device_s {
            next = device_s + self.period_s;
        }
        self.next_s = Some(next);
        true
    }

    pub fn reset(&mut self) {
        self.next_s = None;
    }
}

/// The supervisor inputs of one read's frames, handed over in a safe order.
#[derive(Default)]
struct Batch {
    estimates: Vec<SafetyInput>,
    valid_frames: usize,
    others: Vec<SafetyInput>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn published(grid: &mut PublishGrid, times_s: &[f64]) -> Vec<f64> {
        times_s.iter().copied().filter(|t| grid.due(*t)).collect()
    }

    #[test]
    fn equal_rates_publish_every_sample_despite_jitter() {
        let mut grid = PublishGrid::new(0.001);
        let times: Vec<f64> = (0..100)
            .map(|k| k as f64 * 0.001 + if k % 2 == 0 { 0.00002 } else { -0.00002 })
            .collect();
        assert_eq!(published(&mut grid, &times).len(), 100);
    }

    #[test]
    fn a_slower_control_rate_decimates() {
        let mut grid = PublishGrid::new(0.002);
        let times: Vec<f64> = (0..100).map(|k| k as f64 * 0.001).collect();
        let out = published(&mut grid, &times);
        assert_eq!(out.len(), 50);
        assert!(out.windows(2).all(|w| (w[1] - w[0] - 0.002).abs() < 1e-9));
    }

    /// Telemetry grids see only the published states' times.
    fn telemetry(state_period_s: f64, rate_hz: f64, jitter_s: f64) -> Vec<f64> {
        let mut states = PublishGrid::new(state_period_s);
        let mut imu =
            PublishGrid::with_slack(TelemetryConfig::period_s(rate_hz), 0.25 * state_period_s);
        (0..1000)
            .map(|k| k as f64 * 0.001 + if k % 2 == 0 { jitter_s } else { -jitter_s })
            .filter(|t| states.due(*t))
            .filter(|t| imu.due(*t))
            .collect()
    }

    #[test]
    fn telemetry_rates_pick_states() {
        // 0 Hz (the default) or at or above the control rate: every state, jitter or not
        assert_eq!(telemetry(0.001, 0.0, 0.00002).len(), 1000);
        assert_eq!(telemetry(0.002, 0.0, 0.00002).len(), 500);
        assert_eq!(telemetry(0.001, 1000.0, 0.00002).len(), 1000);
        assert_eq!(telemetry(0.001, 5000.0, 0.00002).len(), 1000);
        assert_eq!(telemetry(0.002, 1000.0, 0.0).len(), 500);
        // below it: the rate, evenly spaced, from the first state on
        let out = telemetry(0.001, 100.0, 0.00002);
        assert_eq!(out.len(), 100, "{out:?}");
        assert_eq!(out[0], 0.00002);
        assert!(
            out.windows(2).all(|w| (w[1] - w[0] - 0.01).abs() < 1e-4),
            "{out:?}"
        );
        // a rate that does not divide the control rate keeps its mean
        let out = telemetry(0.001, 300.0, 0.00002);
        assert_eq!(out.len(), 300, "{out:?}");
        assert!(out.windows(2).all(|w| w[1] - w[0] < 0.0045), "{out:?}");
    }

    #[test]
    fn a_gap_restarts_the_grid_without_a_burst() {
        let mut grid = PublishGrid::new(0.002);
        let mut times: Vec<f64> = (0..10).map(|k| k as f64 * 0.001).collect();
        times.extend((0..10).map(|k| 0.5 + k as f64 * 0.001));
        let out = published(&mut grid, &times);
        assert_eq!(out.iter().filter(|t| **t >= 0.5).count(), 5, "{out:?}");
        grid.reset();
        assert!(grid.due(0.0), "after a reset the next sample starts a grid");
    }
}

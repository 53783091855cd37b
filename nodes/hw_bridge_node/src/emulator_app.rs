//! The `mcu_emulator` binary: `McuEmulator` on a pseudo-terminal in real time, so the whole stack
//! runs hardware-in-the-loop (controller ↔ DDS ↔ hw_bridge ↔ serial ↔ emulated robot).
//!
//! The pty comes from `serialport`'s `TTYPort::pair()` (the slave is set raw there): the same
//! crate the bridge opens its port with, so there is one termios implementation on both ends, and
//! it has no dependency of its own besides the `nix` it already uses. The emulator keeps the
//! slave open itself: with no slave open, reads of the master fail with EIO between two bridge
//! sessions, and a bridge that reopens the link would find a dead pty. What it writes while no
//! bridge listens stays in the slave's buffer (the bridge flushes it on open) until the buffer
//! is full; then frames are dropped, as a UART with nobody listening loses them.
//!
//! Held upright until armed: a person holds a robot still while the bridge calibrates the gyro,
//! and lets go when the motors take over. After the first arm the robot is free for good (a
//! disarm lets it fall, as the real one would).
//!
//! HIL extras, besides the firmware's behaviour: the ExternalInput frame pushes the simulated
//! body (firmware ignores it, and so does `McuEmulator`'s firmware part: the harness applies
//! it), the truth CSV records the emulated robot's true state, and the latency CSV records when
//! each IMU frame was written and when the CommandOrigin naming that sample came back.

use crate::link::{WriteOutcome, read_available, write_frame};
use clap::Parser;
use hw_bridge::emulator::{EmulatorConfig, McuEmulator};
use hw_bridge::protocol::{FrameDecoder, Message};
use params::ParameterSet;
use serialport::{SerialPort, TTYPort};
use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The line printed on stdout once the pty and its link exist.
pub const READY_PREFIX: &str = "mcu_emulator-ready";

/// Section of `--params-file` the emulator reads.
pub const PARAMS_NODE: &str = "mcu_emulator";

/// Header of the truth CSV: the columns of `plant_sim::trajectory::Trajectory::to_csv`.
pub const TRUTH_HEADER: &str = "t,x,x_dot,theta,theta_dot,voltage";

/// Header of the latency CSV.
pub const LATENCY_HEADER: &str = "sample_timestamp_us,imu_written_s,origin_received_s,latency_s";

/// Longest wait in one read of the master: bounds how late the emulator advances (the
/// firmware's ≥ 1 kHz sample clock) when no byte arrives.
const POLL: Duration = Duration::from_micros(200);

/// The most emulated time one pass integrates, µs. When this process was not scheduled for
/// longer (a loaded machine), the emulated world pauses instead of jumping: a real robot's
/// physics never stalls, and one 50 ms step under a held command would be a push no
/// controller sees coming. Pauses are counted and reported.
const MAX_STEP_US: u64 = 5_000;

/// Truth rows are written every this many µs of emulated time.
const TRUTH_PERIOD_US: u64 = 1000;

const LONG_ABOUT: &str = "\
Plays balancebot's microcontroller (docs/protocol.md) on a pseudo-terminal: the nonlinear plant \
with the IMU and encoder models of hw_bridge::emulator (noise, bias, quantisation, latency, \
encoder resolution), the firmware's arming, command watchdog (0.1 s) and host watchdog (0.5 s), \
in real time (advanced by the wall clock, samples at imu_rate_hz / encoder_rate_hz; a scheduling stall of this process longer than 5 ms pauses the emulated world instead of integrating it in one jump, and the summary counts the pauses).

Creates a symlink at --link pointing to the pty's slave (like socat's link=), prints \
`mcu_emulator-ready <link>` on stdout, and runs until SIGINT/SIGTERM (exit 0, CSVs written, link \
removed). Point hw_bridge at it with -p port:=<link>. The robot is held upright, still, until the \
first Arm frame (as a person holds it while the bridge calibrates), then released.

HIL only: the ExternalInput frame (type 0x10) pushes the simulated body; a real MCU ignores it. Each change of the push is logged on stderr with its emulated time.

--params-file: a ROS 2 parameter file whose `mcu_emulator:` section holds EmulatorConfig keys: \
plant.* (plant_sim's PlantConfig: model, robot.*, initial_state.*, voltage_limit_v, …), \
imu.{accel_range,gyro_range}, encoder.{counts_per_revolution,wheel_radius_m}, imu_rate_hz, \
encoder_rate_hz, heartbeat_rate_hz, imu_height_above_axle_m, accel_noise_std_m_s2, \
accel_bias_m_s2, gyro_noise_std_rad_s, gyro_bias_rad_s, sensor_latency_s, actuation_latency_s, \
command_timeout_s, host_timeout_s, supply_voltage_v.

--truth-csv: t,x,x_dot,theta,theta_dot,voltage every 1 ms of emulated time (t from the start, s, \
the wall time minus the pauses; \
the true state; voltage = what the firmware drives the motors with, 0 when disarmed or its \
command watchdog fired), flushed every 0.1 s so a killed emulator leaves what it had.";

#[derive(Parser, Debug)]
#[command(name = "mcu_emulator", about = "balancebot's microcontroller emulated on a pseudo-terminal", long_about = LONG_ABOUT)]
pub struct Options {
    /// Symlink to create, pointing to the pty slave (replaced if it is a stale symlink).
    #[arg(long, value_name = "PATH")]
    pub link: PathBuf,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// ROS 2 parameter file with an `mcu_emulator:` section (EmulatorConfig keys).
    #[arg(long, value_name = "FILE")]
    pub params_file: Option<PathBuf>,
    /// Start tilt, rad (overrides plant.initial_state.tilt_rad).
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    pub initial_tilt_rad: Option<f64>,
    /// Write the emulated robot's true state here (t,x,x_dot,theta,theta_dot,voltage).
    #[arg(long, value_name = "FILE")]
    pub truth_csv: Option<PathBuf>,
    /// Write per-IMU-sample loop latencies here (sample_timestamp_us, imu_written_s,
    /// origin_received_s, latency_s; empty when no command named the sample).
    #[arg(long, value_name = "FILE")]
    pub latency_csv: Option<PathBuf>,
    /// No sensor noise and no bias (quantisation stays).
    #[arg(long)]
    pub noiseless: bool,
}

/// Parses `std::env::args()`, runs, and turns failures into one stderr line and exit code 1.
pub fn main_with_env_args() -> ExitCode {
    let options = Options::parse();
    match run(&options) {
        Ok(summary) => {
            rosnode::errln!("{summary}");
            ExitCode::SUCCESS
        }
        Err(error) => {
            rosnode::errln!("mcu_emulator: {error}");
            ExitCode::FAILURE
        }
    }
}

/// The emulator's configuration from the options.
pub fn config(options: &Options) -> Result<EmulatorConfig, String> {
    let mut config = match &options.params_file {
        Some(path) => {
            let mut set = ParameterSet::new();
            set.load_file(path).map_err(|e| e.to_string())?;
            set.read::<EmulatorConfig>(PARAMS_NODE, "")
                .map_err(|e| e.to_string())?
        }
        None => EmulatorConfig::default(),
    };
    if let Some(tilt) = options.initial_tilt_rad {
        if !tilt.is_finite() {
            return Err(format!("--initial-tilt-rad {tilt}: must be finite"));
        }
        config.plant.initial_state.tilt_rad = tilt;
    }
    if options.noiseless {
        config = config.noiseless();
    }
    Ok(config)
}

/// Points `link` at `target`, replacing a symlink already there (a previous emulator's) but never
/// a regular file or directory.
fn make_link(link: &Path, target: &str) -> Result<(), String> {
    match std::fs::symlink_metadata(link) {
        Ok(meta) if meta.file_type().is_symlink() => std::fs::remove_file(link)
            .map_err(|e| format!("--link {}: removing the old link: {e}", link.display()))?,
        Ok(_) => {
            return Err(format!(
                "--link {}: exists and is not a symlink; refusing to replace it",
                link.display()
            ));
        }
        Err(_) => {}
    }
    std::os::unix::fs::symlink(target, link).map_err(|e| format!("--link {}: {e}", link.display()))
}

fn create(
    path: &Path,
    what: &str,
    header: &str,
) -> Result<std::io::BufWriter<std::fs::File>, String> {
    let file =
        std::fs::File::create(path).map_err(|e| format!("{what} {}: {e}", path.display()))?;
    let mut writer = std::io::BufWriter::new(file);
    writeln!(writer, "{header}").map_err(|e| format!("{what} {}: {e}", path.display()))?;
    Ok(writer)
}

/// When each IMU sample was written and when a command naming it came back (first one only).
#[derive(Default)]
struct LatencyLog {
    samples: BTreeMap<u32, (f64, Option<f64>)>,
    decoder: FrameDecoder,
}

impl LatencyLog {
    fn written(&mut self, bytes: &[u8], at_s: f64) {
        let samples = &mut self.samples;
        self.decoder.feed_with(bytes, |frame| {
            if let Ok(frame) = frame
                && let Message::Imu(imu) = frame.message
            {
                samples.insert(imu.timestamp_us, (at_s, None));
            }
        });
    }

    fn answered(&mut self, sample_timestamp_us: u32, at_s: f64) {
        if let Some((_, answer)) = self.samples.get_mut(&sample_timestamp_us)
            && answer.is_none()
        {
            *answer = Some(at_s);
        }
    }

    fn write(&self, path: &Path) -> Result<(), String> {
        let mut out = create(path, "--latency-csv", LATENCY_HEADER)?;
        for (ts, (written, answered)) in &self.samples {
            let result = match answered {
                Some(a) => writeln!(out, "{ts},{written},{a},{}", a - written),
                None => writeln!(out, "{ts},{written},,"),
            };
            result.map_err(|e| format!("--latency-csv {}: {e}", path.display()))?;
        }
        out.flush()
            .map_err(|e| format!("--latency-csv {}: {e}", path.display()))
    }
}

/// Runs until SIGINT/SIGTERM; returns the summary line.
pub fn run(options: &Options) -> Result<String, String> {
    let config = config(options)?;
    let mut emulator = McuEmulator::new(config, options.seed).map_err(|e| e.to_string())?;
    let stop = rosnode::stop_flag().map_err(|e| format!("installing signal handlers: {e}"))?;
    let (mut master, slave) = TTYPort::pair().map_err(|e| format!("opening a pty pair: {e}"))?;
    master
        .set_timeout(POLL)
        .map_err(|e| format!("pty master: {e}"))?;
    let slave_path = slave
        .name()
        .ok_or_else(|| "the pty slave has no name".to_string())?;
    make_link(&options.link, &slave_path)?;
    let mut truth = match &options.truth_csv {
        Some(path) => Some(create(path, "--truth-csv", TRUTH_HEADER)?),
        None => None,
    };
    let mut latency = options.latency_csv.as_ref().map(|_| LatencyLog::default());
    {
        let mut stdout = std::io::stdout().lock();
        let _ = writeln!(stdout, "{READY_PREFIX} {}", options.link.display());
        let _ = stdout.flush();
    }

    emulator.set_held(true);
    let mut released = false;
    let mut host_frames = FrameDecoder::new();
    let mut last_push = (0i32, 0i32);
    let start = Instant::now();
    let mut emulated_us: u64 = 0;
    // wall-clock time during which the emulated world was paused, µs
    let mut paused_us: u64 = 0;
    let mut pauses = 0u64;
    let mut next_truth_us: u64 = 0;
    let mut last_flush = Instant::now();
    let mut buf = [0u8; 4096];
    let (mut sent_bytes, mut dropped_writes, mut read_errors) = (0u64, 0u64, 0u64);
    let mut result = Ok(());
    while !stop.is_set() {
        let n = match read_available(&mut master, &mut buf) {
            Ok(n) => n,
            Err(e) => {
                // The slave is held open here, so this is not a bridge leaving; keep going.
                read_errors += 1;
                if read_errors == 1 {
                    rosnode::errln!("mcu_emulator: reading the pty: {e} (further errors counted)");
                }
                std::thread::sleep(Duration::from_millis(1));
                0
            }
        };
        // Advance to now first, so that the bytes just read count as arriving now.
        let mut now_us = (start.elapsed().as_micros() as u64).saturating_sub(paused_us);
        if now_us > emulated_us + MAX_STEP_US {
            pauses += 1;
            paused_us += now_us - emulated_us - MAX_STEP_US;
            now_us = emulated_us + MAX_STEP_US;
        }
        if now_us > emulated_us {
            let out = emulator.advance((now_us - emulated_us) as f64 * 1e-6);
            emulated_us = now_us;
            if !out.is_empty() {
                match write_frame(&mut master, &out) {
                    WriteOutcome::Sent => sent_bytes += out.len() as u64,
                    WriteOutcome::Dropped => dropped_writes += 1,
                    WriteOutcome::Failed(e) => {
                        result = Err(format!("writing the pty: {e}"));
                        break;
                    }
                }
                if let Some(log) = &mut latency {
                    log.written(&out, start.elapsed().as_secs_f64());
                }
            }
        }
        if n > 0 {
            let bytes = &buf[..n];
            emulator.receive_bytes(bytes);
            let at_s = start.elapsed().as_secs_f64();
            host_frames.feed_with(bytes, |frame| match frame.map(|f| f.message) {
                Ok(Message::ExternalInput {
                    body_force_mn,
                    pitch_torque_mn_m,
                }) => {
                    let push = (body_force_mn, pitch_torque_mn_m);
                    if push != last_push {
                        // one line per change: tests find the push in emulated time by it
                        rosnode::errln!(
                            "mcu_emulator: external input {:.3} N, {:.3} N·m at t = {:.6} s (HIL)",
                            f64::from(body_force_mn) * 1e-3,
                            f64::from(pitch_torque_mn_m) * 1e-3,
                            emulator.time_s()
                        );
                        last_push = push;
                    }
                    emulator.set_external_input(
                        f64::from(body_force_mn) * 1e-3,
                        f64::from(pitch_torque_mn_m) * 1e-3,
                    );
                }
                Ok(Message::CommandOrigin {
                    sample_timestamp_us,
                }) => {
                    if let Some(log) = &mut latency {
                        log.answered(sample_timestamp_us, at_s);
                    }
                }
                _ => {}
            });
        }
        if !released && emulator.is_armed() {
            emulator.set_held(false);
            released = true;
        }
        if let Some(out) = &mut truth
            && emulated_us >= next_truth_us
        {
            let s = emulator.state();
            let row = writeln!(
                out,
                "{},{},{},{},{},{}",
                emulator.time_s(),
                s.position_m,
                s.velocity_m_s,
                s.tilt_rad,
                s.tilt_rate_rad_s,
                emulator.motor_voltage_v()
            );
            if let Err(e) = row {
                result = Err(format!("--truth-csv: {e}"));
                break;
            }
            next_truth_us = emulated_us - emulated_us % TRUTH_PERIOD_US + TRUTH_PERIOD_US;
            if last_flush.elapsed() > Duration::from_millis(100) {
                let _ = out.flush();
                last_flush = Instant::now();
            }
        }
    }
    if let Some(mut out) = truth {
        out.flush().map_err(|e| format!("--truth-csv: {e}"))?;
    }
    if let (Some(log), Some(path)) = (&latency, &options.latency_csv) {
        log.write(path)?;
    }
    // Only our own link: a newer emulator may already have replaced it.
    if std::fs::read_link(&options.link).is_ok_and(|t| t == Path::new(&slave_path)) {
        let _ = std::fs::remove_file(&options.link);
    }
    drop(slave);
    result?;
    let stats = emulator.rx_stats();
    Ok(format!(
        "mcu_emulator: {:.3} s emulated, {pauses} pauses ({:.3} s) for scheduling stalls over {} ms, {sent_bytes} bytes sent, {dropped_writes} writes dropped (nobody reading), host frames {} ok / {} bad",
        emulator.time_s(),
        paused_us as f64 * 1e-6,
        MAX_STEP_US / 1000,
        stats.frames_ok,
        stats.total_errors()
    ))
}

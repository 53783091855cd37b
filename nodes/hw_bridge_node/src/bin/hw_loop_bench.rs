//! End-to-end loop latency through the bridge, hardware-in-the-loop, from the MCU's side.
//!
//! For each rate: `mcu_emulator` (IMU and encoders at the rate) on a pty, `hw_bridge` at that
//! control period, the real `controller` (LQR, realtime, same period) over loopback DDS. The
//! emulator logs when it wrote each IMU frame to the pty and when the CommandOrigin frame naming
//! that sample came back (it follows the motor command the sample's state produced), so one
//! latency is: pty write → bridge read, decode, estimate, publish `state` → DDS → controller
//! (its realtime grid) → DDS `voltage_command` → bridge → pty → emulator read. A sample that no
//! command names within the run is *missed* (the controller answers the newest state on its
//! own grid, so it may skip one).
//!
//! Beside the latency, the bridge's CPU use (user + system time of all its threads over the
//! measured window, % of one core) and its peak RSS (`VmHWM`).
//!
//! `hw_loop_bench [--seconds 20] [--warmup-s 2] [--rates 500,1000] [--domain 158]
//! [--bridge PATH]… [--rounds 1]`; the node binaries are taken from beside this one
//! (`--bin-dir`). Several `--bridge` binaries are run in turn, round after round, so that two
//! builds are measured side by side under the same load. Prints one markdown table row per run.

use clap::Parser;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
#[command(
    name = "hw_loop_bench",
    about = "HIL loop latency through hw_bridge: IMU frame written by mcu_emulator → the motor command answering it read back"
)]
struct Options {
    /// Measured seconds per rate (after the warm-up).
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
    /// Seconds after the loop connects before measuring (discovery, first arm transients).
    #[arg(long, default_value_t = 2.0)]
    warmup_s: f64,
    /// Loop rates, Hz (IMU, encoders, bridge and controller period alike).
    #[arg(long, value_delimiter = ',', default_values_t = vec![500.0, 1000.0])]
    rates: Vec<f64>,
    /// ROS_DOMAIN_ID of the run (loopback discovery only).
    #[arg(long, default_value_t = 158)]
    domain: u16,
    /// Directory of the mcu_emulator, hw_bridge and controller binaries (default: beside this one).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// hw_bridge binaries to measure in turn (default: the one in the bin dir).
    #[arg(long)]
    bridge: Vec<PathBuf>,
    /// Rounds over the rates and the bridges.
    #[arg(long, default_value_t = 1)]
    rounds: u32,
}

struct Guard(Child);

impl Guard {
    fn signal(&self, signal: &str) {
        let _ = Command::new("kill")
            .args([&format!("-{signal}"), &self.0.id().to_string()])
            .status();
    }

    fn wait(&mut self, timeout: Duration) -> Result<std::process::ExitStatus, String> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.0.try_wait().map_err(|e| e.to_string())? {
                return Ok(status);
            }
            if Instant::now() > deadline {
                return Err(format!(
                    "pid {} did not exit within {timeout:?}",
                    self.0.id()
                ));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn(
    binary: &Path,
    args: &[String],
    dir: &Path,
    tag: &str,
    domain: u16,
) -> Result<Guard, String> {
    let out = std::fs::File::create(dir.join(format!("{tag}.out"))).map_err(|e| e.to_string())?;
    let err = std::fs::File::create(dir.join(format!("{tag}.err"))).map_err(|e| e.to_string())?;
    Command::new(binary)
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .spawn()
        .map(Guard)
        .map_err(|e| format!("starting {}: {e}", binary.display()))
}

fn wait_for_line(path: &Path, prefix: &str, timeout: Duration) -> Result<Instant, String> {
    let deadline = Instant::now() + timeout;
    loop {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        if text.lines().any(|l| l.starts_with(prefix)) {
            return Ok(Instant::now());
        }
        if Instant::now() > deadline {
            return Err(format!(
                "no '{prefix}' in {} within {timeout:?}",
                path.display()
            ));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// The `q`-quantile (nearest rank) of sorted `values`.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

struct RateResult {
    rate_hz: f64,
    samples: usize,
    latencies_s: Vec<f64>,
    cpu_percent: f64,
    peak_rss_mb: f64,
}

/// User + system time of every thread of `pid` so far, s (`/proc/<pid>/stat` fields 14–15,
/// read after the parenthesised name, which may hold spaces).
fn cpu_time_s(pid: u32) -> Result<f64, String> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).map_err(|e| e.to_string())?;
    let after_name = stat.rsplit_once(") ").map(|(_, rest)| rest).unwrap_or("");
    let fields: Vec<&str> = after_name.split_whitespace().collect();
    let ticks = |i: usize| fields.get(i).and_then(|v| v.parse::<f64>().ok());
    // SAFETY: a plain query.
    let per_s = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    match (ticks(11), ticks(12)) {
        (Some(user), Some(system)) => Ok((user + system) / per_s),
        _ => Err(format!("/proc/{pid}/stat: no utime/stime")),
    }
}

/// `VmHWM` of `pid`, MB.
fn peak_rss_mb(pid: u32) -> Result<f64, String> {
    let status =
        std::fs::read_to_string(format!("/proc/{pid}/status")).map_err(|e| e.to_string())?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map(|kb| kb / 1024.0)
        .ok_or_else(|| format!("/proc/{pid}/status: no VmHWM"))
}

fn run_rate(
    options: &Options,
    bin_dir: &Path,
    bridge_binary: &Path,
    rate_hz: f64,
) -> Result<RateResult, String> {
    let dir = std::env::temp_dir().join(format!(
        "hw_loop_bench-{}-{}",
        std::process::id(),
        rate_hz as u64
    ));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let period_s = 1.0 / rate_hz;
    let params = dir.join("emulator.yaml");
    std::fs::write(
        &params,
        format!(
            "mcu_emulator:\n  ros__parameters:\n    imu_rate_hz: {rate_hz:?}\n    encoder_rate_hz: {rate_hz:?}\n"
        ),
    )
    .map_err(|e| e.to_string())?;
    let link = dir.join("tty");
    let latency_csv = dir.join("latency.csv");
    let started = Instant::now();
    let mut emulator = spawn(
        &bin_dir.join("mcu_emulator"),
        &[
            "--link".into(),
            link.display().to_string(),
            "--params-file".into(),
            params.display().to_string(),
            "--latency-csv".into(),
            latency_csv.display().to_string(),
        ],
        &dir,
        "mcu_emulator",
        options.domain,
    )?;
    wait_for_line(
        &dir.join("mcu_emulator.out"),
        "mcu_emulator-ready",
        Duration::from_secs(10),
    )?;
    let duration_s = options.warmup_s + options.seconds + 0.5;
    let p = |kv: String| ["-p".to_string(), kv];
    let mut bridge_args = vec!["--ros-args".to_string()];
    for kv in [
        format!("port:={}", link.display()),
        "arm_on_start:=true".into(),
        format!("run.control_period_s:={period_s:?}"),
        format!("run.duration_s:={duration_s:?}"),
    ] {
        bridge_args.extend(p(kv));
    }
    let mut bridge = spawn(
        bridge_binary,
        &bridge_args,
        &dir,
        "hw_bridge",
        options.domain,
    )?;
    let mut controller_args = vec!["--ros-args".to_string()];
    for kv in [
        "run.time_mode:=realtime".to_string(),
        "strategy:=lqr".into(),
        format!("control_period_s:={period_s:?}"),
    ] {
        controller_args.extend(p(kv));
    }
    let mut controller = spawn(
        &bin_dir.join("controller"),
        &controller_args,
        &dir,
        "controller",
        options.domain,
    )?;
    let ready = wait_for_line(
        &dir.join("hw_bridge.out"),
        "balancebot-ready",
        Duration::from_secs(60),
    )?;
    let bridge_pid = bridge.0.id();
    std::thread::sleep(Duration::from_secs_f64(options.warmup_s));
    let cpu_from_s = cpu_time_s(bridge_pid)?;
    let measured = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(options.seconds));
    let cpu_percent =
        100.0 * (cpu_time_s(bridge_pid)? - cpu_from_s) / measured.elapsed().as_secs_f64();
    let peak_rss_mb = peak_rss_mb(bridge_pid)?;
    bridge.wait(Duration::from_secs_f64(duration_s + 30.0))?;
    controller.signal("INT");
    controller.wait(Duration::from_secs(10))?;
    emulator.signal("INT");
    emulator.wait(Duration::from_secs(10))?;

    // the emulator's clock starts within milliseconds of `started`
    let from_s = (ready - started).as_secs_f64() + options.warmup_s;
    let to_s = from_s + options.seconds;
    let text = std::fs::read_to_string(&latency_csv)
        .map_err(|e| format!("{}: {e}", latency_csv.display()))?;
    let mut samples = 0;
    let mut latencies_s = Vec::new();
    for line in text.lines().skip(1) {
        let fields: Vec<&str> = line.split(',').collect();
        let Some(written_s) = fields.get(1).and_then(|v| v.parse::<f64>().ok()) else {
            continue;
        };
        if !(from_s..to_s).contains(&written_s) {
            continue;
        }
        samples += 1;
        if let Some(latency) = fields.get(3).and_then(|v| v.parse::<f64>().ok()) {
            latencies_s.push(latency);
        }
    }
    latencies_s.sort_by(f64::total_cmp);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(RateResult {
        rate_hz,
        samples,
        latencies_s,
        cpu_percent,
        peak_rss_mb,
    })
}

fn main() -> std::process::ExitCode {
    let options = Options::parse();
    let bin_dir = options.bin_dir.clone().unwrap_or_else(|| {
        std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(Path::to_path_buf))
            .unwrap_or_else(|| PathBuf::from("."))
    });
    let bridges = if options.bridge.is_empty() {
        vec![bin_dir.join("hw_bridge")]
    } else {
        options.bridge.clone()
    };
    println!(
        "| round | hw_bridge | rate | IMU samples | answered | median | p99 | max | missed | CPU | peak RSS |\n|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for round in 1..=options.rounds {
        for &rate in &options.rates {
            for bridge in &bridges {
                match run_rate(&options, &bin_dir, bridge, rate) {
                    Ok(r) => {
                        let us = |s: f64| s * 1e6;
                        let answered = r.latencies_s.len();
                        println!(
                            "| {round} | {} | {} Hz | {} | {} | {:.0} µs | {:.0} µs | {:.0} µs | {} ({:.2} %) | {:.1} % | {:.1} MB |",
                            bridge.display(),
                            r.rate_hz,
                            r.samples,
                            answered,
                            us(quantile(&r.latencies_s, 0.5)),
                            us(quantile(&r.latencies_s, 0.99)),
                            us(r.latencies_s.last().copied().unwrap_or(f64::NAN)),
                            r.samples - answered,
                            100.0 * (r.samples - answered) as f64 / r.samples.max(1) as f64,
                            r.cpu_percent,
                            r.peak_rss_mb
                        );
                    }
                    Err(e) => {
                        eprintln!("hw_loop_bench: {} at {rate} Hz: {e}", bridge.display());
                        return std::process::ExitCode::FAILURE;
                    }
                }
            }
        }
    }
    std::process::ExitCode::SUCCESS
}

//! rosnode_loop_bench: the loop benchmarks of BENCHMARKS.md ("Loop over DDS"), in one run so
//! that every ratio is measured side by side on the same (shared) machine.
//!
//! `rosnode_loop_bench run` does, in order:
//! 1. **raw**: a ping-pong paced at the control period against `rosnode_loop_bench echo` (an
//!    event-driven echo: it blocks in ros2-client's `async_take`, no polling), `StateEstimate`
//!    both ways with `qos::reliable()` — the message and QoS of the `state`/`voltage_command`
//!    loop. Round trip = pong arrival − ping send, both taken by this process.
//! 2. **waits**: the same against echoes that wait the ways a node can (`echo --via …`):
//!    `receive` (`rosnode::receive`, the parked wait the nodes use), `channel` (a receiver
//!    thread blocked in `async_take` forwarding into a `std::sync::mpsc` channel, the caller in
//!    `recv_timeout`) and `sleep-poll` (take, else sleep 200 µs: the wait `rosnode::receive` had
//!    before), each with the echo's CPU while measured.
//! 3. **loop**: this process plays plant_sim in realtime: it publishes `state` every period
//!    (stamps unique, wall-clock based, like the plant's) and records when the real
//!    `controller` node (realtime mode) answers each stamp on `voltage_command`. Latency =
//!    arrival of the first command carrying stamp k − send of state k: exactly the DDS +
//!    controller part of the plant→controller→plant path. A state never answered is a missed
//!    cycle. Arrivals are taken by a thread blocked in `async_take`, so they are not quantized
//!    by a poll interval.
//! 4. **nodes**: the real `plant_sim` and `controller`, both realtime at 1 kHz, for the same
//!    time: CPU (utime+stime from /proc/<pid>/stat) and peak RSS (VmHWM) of each, and the
//!    plant's missed deadlines from its summary line.
//! 5. **lockstep** (unless `--no-lockstep`): `balancebot run --time lockstep` on the 10 s
//!    paper scenario at 1 kHz and at 200 Hz, with `--no-record` (the loop alone) and with the
//!    recorder (the default of `balancebot run`), and at 1 kHz with the disturbance node
//!    answering tick by tick (`disturbance.run.lookahead_s:=0.0`, how it worked before it
//!    published ahead); `--lockstep-runs` runs of each, round-robin, median reported;
//!    periods/s and real-time factor from the plant's summary line, against the raw round
//!    trip of step 1.
//!
//! The JSON ends with **goals**: the three checks computed from the rows above.
//!
//! Run it on a domain of its own with discovery on loopback:
//! `ROS_DOMAIN_ID=77 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST target/release/rosnode_loop_bench run`

use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::std_msgs::Header;
use balancebot_msgs::{StateEstimate, VoltageCommand};
use clap::{Parser, Subcommand};
use rosnode::{NodeSetup, RosArgs, RosNode, Subscription, qos};
use serde_json::json;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

#[derive(Parser)]
struct Options {
    #[command(subcommand)]
    mode: Mode,
}

/// How an echo waits for the next ping.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Via {
    /// `block_on(async_take())`: no timeout, the reference.
    AsyncTake,
    /// `rosnode::receive` with a timeout (the thread parks until RustDDS wakes it).
    Receive,
    /// A receiver thread in `async_take` → `std::sync::mpsc` → `recv_timeout`.
    Channel,
    /// `take`, else sleep 200 µs (rosnode::receive before it parked).
    SleepPoll,
}

#[derive(Subcommand)]
enum Mode {
    /// Echo: `bench_ping` back on `bench_pong` (StateEstimate, reliable).
    Echo {
        #[arg(long, value_enum, default_value = "async-take")]
        via: Via,
    },
    /// The benchmark (see the module docs).
    Run {
        /// Measured seconds of the raw ping-pong, of the loop and of the node pair.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Control period, s.
        #[arg(long, default_value_t = 0.001)]
        period_s: f64,
        /// Folder of plant_sim, controller, balancebot (default: this binary's).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
        /// Skip the lockstep runs.
        #[arg(long)]
        no_lockstep: bool,
        /// Only these parts (comma-separated): raw, waits, loop, nodes, lockstep.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "raw,waits,loop,nodes,lockstep"
        )]
        parts: Vec<String>,
        /// Where `balancebot run` puts its run folders.
        #[arg(long, default_value = "/tmp/rosnode_loop_bench")]
        run_dir: PathBuf,
        /// Runs of each lockstep variant, round-robin; each variant reports its median.
        #[arg(long, default_value_t = 3)]
        lockstep_runs: usize,
    },
}

fn main() -> ExitCode {
    let options = Options::parse();
    let result = match options.mode {
        Mode::Echo { via } => echo(via),
        Mode::Run {
            seconds,
            period_s,
            bin_dir,
            no_lockstep,
            parts,
            run_dir,
            lockstep_runs,
        } => {
            let bin_dir = bin_dir.unwrap_or_else(|| {
                std::env::current_exe()
                    .unwrap()
                    .parent()
                    .unwrap()
                    .to_path_buf()
            });
            let parts: Vec<String> = parts
                .into_iter()
                .filter(|part| !(no_lockstep && part == "lockstep"))
                .collect();
            run(seconds, period_s, &bin_dir, &parts, &run_dir, lockstep_runs)
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rosnode_loop_bench: {e}");
            ExitCode::FAILURE
        }
    }
}

fn node(name: &str) -> Result<RosNode, String> {
    let setup = NodeSetup::from_env(name).map_err(|e| e.to_string())?;
    RosNode::new(setup, &RosArgs::default()).map_err(|e| e.to_string())
}

fn echo(via: Via) -> Result<(), String> {
    let mut node = node("bench_echo")?;
    let subscription = node
        .subscription::<StateEstimate>("bench_ping", qos::reliable())
        .map_err(|e| e.to_string())?;
    let publisher = node
        .publisher::<StateEstimate>("bench_pong", qos::reliable())
        .map_err(|e| e.to_string())?;
    // What the nodes' waits have: a timeout to get back to other work.
    let timeout = Duration::from_millis(100);
    let publish = |message: StateEstimate| {
        let _ = publisher.publish(message);
    };
    match via {
        Via::AsyncTake => loop {
            match futures::executor::block_on(subscription.async_take()) {
                Ok((message, _)) => publish(message),
                Err(e) => eprintln!("echo: {e:?}"),
            }
        },
        Via::Receive => loop {
            match rosnode::receive(&subscription, timeout) {
                Ok(Some(message)) => publish(message),
                Ok(None) => {}
                Err(e) => eprintln!("echo: {e:?}"),
            }
        },
        Via::Channel => {
            let (send, receive) = mpsc::channel();
            std::thread::spawn(move || {
                loop {
                    match futures::executor::block_on(subscription.async_take()) {
                        Ok((message, _)) => {
                            if send.send(message).is_err() {
                                return;
                            }
                        }
                        Err(e) => eprintln!("echo: {e:?}"),
                    }
                }
            });
            loop {
                match receive.recv_timeout(timeout) {
                    Ok(message) => publish(message),
                    Err(mpsc::RecvTimeoutError::Timeout) => {}
                    Err(mpsc::RecvTimeoutError::Disconnected) => return Ok(()),
                }
            }
        }
        Via::SleepPoll => loop {
            match subscription.take() {
                Ok(Some((message, _))) => publish(message),
                Ok(None) => std::thread::sleep(Duration::from_micros(200)),
                Err(e) => eprintln!("echo: {e:?}"),
            }
        },
    }
}

/// A thread blocked in `async_take` on `subscription`: every sample's stamp (ns) and arrival.
fn arrivals<M, F>(subscription: Subscription<M>, stamp: F) -> Receiver<(i64, Instant)>
where
    M: serde::de::DeserializeOwned + Send + 'static,
    F: Fn(&M) -> i64 + Send + 'static,
{
    let (send, receive) = mpsc::channel();
    std::thread::spawn(move || {
        loop {
            match futures::executor::block_on(subscription.async_take()) {
                Ok((message, _)) => {
                    if send.send((stamp(&message), Instant::now())).is_err() {
                        return;
                    }
                }
                Err(e) => eprintln!("receive: {e:?}"),
            }
        }
    });
    receive
}

struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `binary`; its stdout is piped only when the caller reads it (a node printing to an
/// every sample: an unread pipe would fill and stall it).
fn spawn(binary: &Path, args: &[&str], piped: bool) -> Result<Reaped, String> {
    Command::new(binary)
        .args(args)
        .stdin(Stdio::null())
        .stdout(if piped { Stdio::piped() } else { Stdio::null() })
        .stderr(Stdio::null())
        .spawn()
        .map(Reaped)
        .map_err(|e| format!("{}: {e}", binary.display()))
}

/// utime + stime of `pid`, s.
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command name (which is in parentheses and may contain spaces).
    let rest = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    // utime and stime are fields 14 and 15 of stat, 12 and 13 after the name.
    (ticks(11) + ticks(12)) / 100.0
}

/// VmHWM (peak RSS) of `pid`, MB.
fn peak_rss_mb(pid: u32) -> f64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(0.0, |kb| kb / 1024.0)
}

struct Usage {
    pid: u32,
    cpu0: f64,
    wall0: Instant,
}

impl Usage {
    fn start(pid: u32) -> Usage {
        Usage {
            pid,
            cpu0: cpu_s(pid),
            wall0: Instant::now(),
        }
    }
    fn report(&self) -> serde_json::Value {
        let cpu = (cpu_s(self.pid) - self.cpu0) / self.wall0.elapsed().as_secs_f64();
        json!({"cpu_percent_of_a_core": round(100.0 * cpu, 1), "peak_rss_mb": round(peak_rss_mb(self.pid), 1)})
    }
}

fn round(v: f64, digits: i32) -> f64 {
    let scale = 10f64.powi(digits);
    (v * scale).round() / scale
}

fn stats_us(mut values_s: Vec<f64>) -> serde_json::Value {
    if values_s.is_empty() {
        return json!(null);
    }
    values_s.sort_by(f64::total_cmp);
    let at = |q: f64| values_s[((values_s.len() - 1) as f64 * q).round() as usize] * 1e6;
    json!({
        "n": values_s.len(),
        "median_us": round(at(0.5), 1),
        "p90_us": round(at(0.9), 1),
        "p99_us": round(at(0.99), 1),
        "p999_us": round(at(0.999), 1),
        "max_us": round(at(1.0), 1),
    })
}

fn time_of_ns(ns: i64) -> Time {
    Time::from_nanos(ns).unwrap_or_default()
}

fn state_message(stamp_ns: i64, k: u64) -> StateEstimate {
    let phase = k as f64 * 1e-3;
    StateEstimate {
        header: Header::new(time_of_ns(stamp_ns), "base_link"),
        position: 0.01 * phase.sin(),
        velocity: 0.01 * phase.cos(),
        tilt: 0.002 * (3.0 * phase).sin(),
        tilt_rate: 0.006 * (3.0 * phase).cos(),
    }
}

fn epoch_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

/// (stamp in ns, when it was sent or received) pairs.
type StampTimes = Vec<(i64, Instant)>;

/// Publishes `make(stamp, k)` every `period` for `seconds` after the first answer; returns
/// the send instant of each stamp and every arrival.
/// `measuring` is called once, when the measured part starts.
fn paced<M: serde::Serialize + std::fmt::Debug>(
    publisher: &rosnode::Publisher<M>,
    arrivals: &Receiver<(i64, Instant)>,
    period: Duration,
    seconds: f64,
    make: impl Fn(i64, u64) -> M,
    measuring: impl FnOnce(),
) -> Result<(StampTimes, StampTimes), String> {
    // Discovery: publish until our own stamps come back.
    let base_ns = epoch_ns();
    let started = Instant::now();
    let mut k = 0u64;
    let mut sent_stamps = std::collections::HashSet::new();
    'discovery: loop {
        if started.elapsed() > Duration::from_secs(60) {
            return Err("no answer within 60 s (discovery)".into());
        }
        let stamp = base_ns + (k as i64) * period.as_nanos() as i64;
        publisher
            .publish(make(stamp, k))
            .map_err(|e| format!("publish: {e:?}"))?;
        sent_stamps.insert(stamp);
        k += 1;
        std::thread::sleep(period);
        while let Ok((stamp, _)) = arrivals.try_recv() {
            if sent_stamps.contains(&stamp) {
                break 'discovery;
            }
        }
    }
    // One second of warm-up, not measured.
    let warm_until = Instant::now() + Duration::from_secs(1);
    while Instant::now() < warm_until {
        let stamp = base_ns + (k as i64) * period.as_nanos() as i64;
        let _ = publisher.publish(make(stamp, k));
        k += 1;
        std::thread::sleep(period);
    }
    while arrivals.try_recv().is_ok() {}
    measuring();
    let t0 = Instant::now();
    let cycles = (seconds / period.as_secs_f64()).round() as u64;
    let mut sends = Vec::with_capacity(cycles as usize);
    let mut got = Vec::with_capacity(2 * cycles as usize);
    for i in 0..cycles {
        let deadline = t0 + period * (i as u32);
        let now = Instant::now();
        if deadline > now {
            std::thread::sleep(deadline - now);
        }
        let stamp = base_ns + ((k + i) as i64) * period.as_nanos() as i64;
        let sent = Instant::now();
        publisher
            .publish(make(stamp, k + i))
            .map_err(|e| format!("publish: {e:?}"))?;
        sends.push((stamp, sent));
        while let Ok(a) = arrivals.try_recv() {
            got.push(a);
        }
    }
    let grace = Instant::now() + Duration::from_millis(300);
    while Instant::now() < grace {
        while let Ok(a) = arrivals.try_recv() {
            got.push(a);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok((sends, got))
}

/// Round trips of `sends` answered in `got` (first answer per stamp), the unanswered count,
/// and how many answers repeated an already answered stamp.
fn match_up(sends: &[(i64, Instant)], got: &[(i64, Instant)]) -> (Vec<f64>, usize, usize) {
    let mut first: HashMap<i64, Instant> = HashMap::new();
    let mut repeats = 0;
    for &(stamp, at) in got {
        if let std::collections::hash_map::Entry::Vacant(slot) = first.entry(stamp) {
            slot.insert(at);
        } else {
            repeats += 1;
        }
    }
    let mut trips = Vec::with_capacity(sends.len());
    let mut missed = 0;
    for (stamp, sent) in sends {
        match first.get(stamp) {
            Some(at) => trips.push(at.saturating_duration_since(*sent).as_secs_f64()),
            None => missed += 1,
        }
    }
    (trips, missed, repeats)
}

fn ping_pong(
    node: &mut RosNode,
    echo: &Path,
    echo_args: &[&str],
    period: Duration,
    seconds: f64,
) -> Result<serde_json::Value, String> {
    let child = spawn(echo, echo_args, false)?;
    let echo_pid = child.0.id();
    let publisher = node
        .publisher::<StateEstimate>("bench_ping", qos::reliable())
        .map_err(|e| e.to_string())?;
    let subscription = node
        .subscription::<StateEstimate>("bench_pong", qos::reliable())
        .map_err(|e| e.to_string())?;
    let received = arrivals(subscription, |m: &StateEstimate| m.header.stamp.as_nanos());
    let mut usage = None;
    let (sends, got) = paced(
        &publisher,
        &received,
        period,
        seconds,
        state_message,
        || {
            usage = Some(Usage::start(echo_pid));
        },
    )?;
    let echo_usage = usage.as_ref().map(Usage::report);
    let (trips, missed, repeats) = match_up(&sends, &got);
    drop(child);
    Ok(
        json!({"round_trip": stats_us(trips), "sent": sends.len(), "unanswered": missed, "repeated": repeats, "echo_usage_while_measured": echo_usage}),
    )
}

fn run(
    seconds: f64,
    period_s: f64,
    bin_dir: &Path,
    parts: &[String],
    run_dir: &Path,
    lockstep_runs: usize,
) -> Result<(), String> {
    let want = |part: &str| parts.iter().any(|p| p == part);
    let period = Duration::from_secs_f64(period_s);
    let me = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut report = serde_json::Map::new();
    report.insert(
        "setup".into(),
        json!({"seconds": seconds, "period_s": period_s, "cpus": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
               "loadavg": std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim()}),
    );

    // 1. raw, event-driven echo
    if want("raw") {
        let mut bench = node("loop_bench")?;
        eprintln!("raw ping-pong (event-driven echo), {seconds} s ...");
        let raw = ping_pong(&mut bench, &me, &["echo"], period, seconds)?;
        eprintln!("  {raw}");
        report.insert("raw".into(), raw.clone());
        drop(bench);
    }

    // 2. the same with the other ways to wait
    if want("waits") {
        let waits_s = (seconds / 3.0).max(10.0);
        let mut waits = serde_json::Map::new();
        for (name, via) in [
            ("receive", "receive"),
            ("channel", "channel"),
            ("sleep_poll", "sleep-poll"),
        ] {
            let mut bench = node(&format!("loop_bench_{name}"))?;
            eprintln!("raw ping-pong (echo --via {via}), {waits_s} s ...");
            let row = ping_pong(&mut bench, &me, &["echo", "--via", via], period, waits_s)?;
            eprintln!("  {row}");
            waits.insert(name.into(), row);
        }
        report.insert("raw_waits".into(), serde_json::Value::Object(waits));
    }

    // 3. state → controller (realtime) → voltage_command
    if want("loop") {
        let mut bench = node("loop_bench_plant")?;
        eprintln!("loop: this process as the plant, the controller node realtime, {seconds} s ...");
        let controller = spawn(
            &bin_dir.join("controller"),
            &[
                "--ros-args",
                "-p",
                "run.time_mode:=realtime",
                "-p",
                &format!("control_period_s:={period_s}"),
            ],
            false,
        )?;
        let publisher = bench
            .publisher::<StateEstimate>(rosnode::topics::STATE, qos::reliable())
            .map_err(|e| e.to_string())?;
        let subscription = bench
            .subscription::<VoltageCommand>(rosnode::topics::VOLTAGE_COMMAND, qos::reliable())
            .map_err(|e| e.to_string())?;
        let received = arrivals(subscription, |m: &VoltageCommand| m.header.stamp.as_nanos());
        let controller_pid = controller.0.id();
        let mut usage = None;
        let (sends, got) = paced(
            &publisher,
            &received,
            period,
            seconds,
            state_message,
            || {
                usage = Some(Usage::start(controller_pid));
            },
        )?;
        let controller_usage = usage.as_ref().map(Usage::report);
        let (latencies, missed, repeats) = match_up(&sends, &got);
        let stale = got.iter().filter(|(s, _)| *s == 0).count();
        let loop_report = json!({
            "sensor_to_command": stats_us(latencies),
            "states_sent": sends.len(),
            "missed_cycles": missed,
            "commands_repeating_a_stamp": repeats,
            "commands_without_state": stale,
            "controller_usage_while_measured": controller_usage,
        });
        eprintln!("  {loop_report}");
        report.insert("loop".into(), loop_report);
        drop(controller);
        drop(bench);
    }

    // 4. plant_sim + controller, realtime
    if want("nodes") {
        eprintln!("nodes: plant_sim + controller realtime, {seconds} s ...");
        let plant = spawn(
            &bin_dir.join("plant_sim"),
            &[
                "--ros-args",
                "-p",
                "run.time_mode:=realtime",
                "-p",
                &format!("run.control_period_s:={period_s}"),
                "-p",
                "initial_state.tilt_rad:=0.05",
            ],
            true,
        )?;
        let controller = spawn(
            &bin_dir.join("controller"),
            &[
                "--ros-args",
                "-p",
                "run.time_mode:=realtime",
                "-p",
                &format!("control_period_s:={period_s}"),
            ],
            false,
        )?;
        let mut plant = plant;
        let stdout = plant.0.stdout.take().unwrap();
        let (line_send, lines) = mpsc::channel();
        std::thread::spawn(move || {
            use std::io::BufRead;
            for line in std::io::BufReader::new(stdout)
                .lines()
                .map_while(Result::ok)
            {
                let _ = line_send.send(line);
            }
        });
        let ready_by = Instant::now() + Duration::from_secs(60);
        loop {
            match lines.recv_timeout(Duration::from_millis(100)) {
                Ok(line) if line.starts_with(rosnode::topics::READY_LINE_PREFIX) => break,
                _ if Instant::now() > ready_by => return Err("plant_sim never connected".into()),
                _ => {}
            }
        }
        std::thread::sleep(Duration::from_secs(1));
        let plant_usage = Usage::start(plant.0.id());
        let controller_usage = Usage::start(controller.0.id());
        std::thread::sleep(Duration::from_secs_f64(seconds));
        let usage =
            json!({"plant_sim": plant_usage.report(), "controller": controller_usage.report()});
        let _ = Command::new("kill")
            .args(["-INT", &plant.0.id().to_string()])
            .status();
        let summary = lines
            .recv_timeout(Duration::from_secs(20))
            .unwrap_or_default();
        let nodes = json!({
            "usage": usage,
            "plant_missed_deadlines": summary
                .split(" missed deadlines")
                .next()
                .filter(|before| before.len() < summary.len())
                .and_then(|before| before.rsplit(' ').next())
                .and_then(|n| n.parse::<u64>().ok()),
            "plant_real_time_factor": number_after(&summary, "real-time factor "),
            "plant_summary": summary,
        });
        eprintln!("  {nodes}");
        report.insert("nodes".into(), nodes);
        drop(controller);
        drop(plant);
    }

    // 5. lockstep over DDS
    if want("lockstep") {
        let balancebot = bin_dir.join("balancebot");
        // With the recorder (what `balancebot run` does by default) and without it (the loop
        // alone: the recorder is a fourth process taking every sample on the same cores);
        // and, side by side, the disturbance node answering each tick only (before it
        // published ahead).
        let at_200_hz = "controller.control_period_s:=0.005";
        let tick_by_tick = "disturbance.run.lookahead_s:=0.0";
        let variants: [(&str, &[&str], bool); 5] = [
            ("1kHz", &[], false),
            ("200Hz", &[at_200_hz], false),
            ("1kHz_recorded", &[], true),
            ("200Hz_recorded", &[at_200_hz], true),
            ("1kHz_tick_by_tick_disturbance", &[tick_by_tick], false),
        ];
        let mut measured: Vec<Vec<serde_json::Value>> = vec![Vec::new(); variants.len()];
        for run_index in 0..lockstep_runs.max(1) {
            for (variant, (name, extra, record)) in variants.iter().enumerate() {
                eprintln!(
                    "lockstep: balancebot run --time lockstep (paper scenario, {name}), run {} ...",
                    run_index + 1
                );
                let dir = run_dir.join(format!("{}-{name}-{run_index}", std::process::id()));
                let entry = lockstep_run(&balancebot, &dir, extra, *record)?;
                eprintln!("  {entry}");
                measured[variant].push(entry);
            }
        }
        let mut runs = serde_json::Map::new();
        for ((name, _, _), entries) in variants.iter().zip(measured) {
            let mut per_s: Vec<f64> = entries
                .iter()
                .filter_map(|e| e["periods_per_s"].as_f64())
                .collect();
            per_s.sort_by(f64::total_cmp);
            let median = (!per_s.is_empty()).then(|| per_s[per_s.len() / 2]);
            runs.insert(
                name.to_string(),
                json!({
                    "ok": entries.iter().all(|e| e["ok"] == true),
                    "periods_per_s_median": median,
                    "wall_us_per_period": median.map(|p| round(1e6 / p, 1)),
                    "runs": entries,
                }),
            );
        }
        report.insert("lockstep".into(), serde_json::Value::Object(runs));
    }
    let goals = goals(&report);
    eprintln!("goals: {goals}");
    report.insert("goals".into(), goals);
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::Value::Object(report)).unwrap()
    );
    Ok(())
}

/// One `balancebot run --time lockstep` of the paper scenario with LQR: its speed, from
/// plant_sim's summary line.
fn lockstep_run(
    balancebot: &Path,
    dir: &Path,
    extra: &[&str],
    record: bool,
) -> Result<serde_json::Value, String> {
    let mut args: Vec<String> = [
        "run",
        "--time",
        "lockstep",
        "--controller",
        "lqr",
        "--discovery-timeout-s",
        "60",
        "--format",
        "json",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.push("--run-dir".into());
    args.push(dir.display().to_string());
    for param in extra {
        args.push("--param".into());
        args.push(param.to_string());
    }
    if !record {
        args.push("--no-record".into());
    }
    let out = Command::new(balancebot)
        .args(&args)
        .output()
        .map_err(|e| format!("balancebot: {e}"))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    let summary = stderr
        .lines()
        .find(|l| l.contains("plant_sim lockstep:"))
        .unwrap_or("")
        .to_string();
    let per_s = summary
        .split("then ")
        .nth(1)
        .and_then(|r| r.split(" periods/s").next())
        .and_then(|v| v.trim().parse::<f64>().ok());
    if !out.status.success() {
        eprintln!("{stderr}");
    }
    Ok(json!({
        "ok": out.status.success(),
        "args": args.join(" "),
        "periods_per_s": per_s,
        "wall_us_per_period": per_s.map(|p| round(1e6 / p, 1)),
        "real_time_factor": number_after(&summary, "periods/s, real-time factor "),
        "overall_real_time_factor_with_discovery": number_after(&summary, "overall real-time factor "),
        "summary": summary,
    }))
}

/// The number that follows `label` in `text`, if any.
fn number_after(text: &str, label: &str) -> Option<f64> {
    let rest = text.split(label).nth(1)?;
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .unwrap_or(rest.len());
    rest[..end].parse().ok()
}

/// The goals, checked on the report: (a) sensor→command p99 ≤ 1.5× the raw round
/// trip and no missed cycle, (b) lockstep wall time per period ≤ 1.2× the raw round trip,
/// (c) CPU ≤ 15 % of a core and peak RSS ≤ 30 MB per node. "The raw round trip" is its
/// median; (a) is also given against the raw p99, which on a loaded machine is load noise.
fn goals(report: &serde_json::Map<String, serde_json::Value>) -> serde_json::Value {
    let get = |path: &[&str]| {
        let mut value = report.get(path[0])?;
        for key in &path[1..] {
            value = value.get(key)?;
        }
        value.as_f64()
    };
    let ratio = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => Some(round(a / b, 2)),
        _ => None,
    };
    let raw_median = get(&["raw", "round_trip", "median_us"]);
    let raw_p99 = get(&["raw", "round_trip", "p99_us"]);
    let loop_p99 = get(&["loop", "sensor_to_command", "p99_us"]);
    let missed = get(&["loop", "missed_cycles"]);
    let p99_over_raw_median = ratio(loop_p99, raw_median);
    let latency_met = p99_over_raw_median.is_some_and(|r| r <= 1.5) && missed == Some(0.0);
    let lockstep = |rate: &str| {
        let per_period = get(&["lockstep", rate, "wall_us_per_period"]);
        let over = ratio(per_period, raw_median);
        json!({"wall_us_per_period": per_period, "over_raw_median": over, "met": over.is_some_and(|r| r <= 1.2)})
    };
    let node_usage = |node: &str| {
        let cpu = get(&["nodes", "usage", node, "cpu_percent_of_a_core"]);
        let rss = get(&["nodes", "usage", node, "peak_rss_mb"]);
        json!({"cpu_percent_of_a_core": cpu, "peak_rss_mb": rss,
               "met": cpu.is_some_and(|c| c <= 15.0) && rss.is_some_and(|r| r <= 30.0)})
    };
    json!({
        "a_sensor_to_command": {
            "p99_over_raw_median": p99_over_raw_median,
            "p99_over_raw_p99": ratio(loop_p99, raw_p99),
            "median_over_raw_median": ratio(get(&["loop", "sensor_to_command", "median_us"]), raw_median),
            "missed_cycles": missed,
            "met": latency_met,
            // The same goal with the raw p99 as the reference (like against like): on a
            // machine whose tail is scheduling stalls, this is the comparable ratio.
            "met_against_raw_p99": ratio(loop_p99, raw_p99).is_some_and(|r| r <= 1.5)
                && missed == Some(0.0),
        },
        "b_lockstep": {"1kHz": lockstep("1kHz"), "200Hz": lockstep("200Hz"),
                       "1kHz_recorded": lockstep("1kHz_recorded"), "200Hz_recorded": lockstep("200Hz_recorded"),
                       "1kHz_tick_by_tick_disturbance": lockstep("1kHz_tick_by_tick_disturbance")},
        "c_usage": {"plant_sim": node_usage("plant_sim"), "controller": node_usage("controller")},
    })
}

//! Real-time loops against this machine's scheduling floor (issue 14, section 2).
//!
//! One invocation measures, side by side, the 1 kHz wake-up latency and deadline misses of
//! - `plant_sim` (realtime, 1 ms) with the real `controller` answering it (both nodes' timing
//!   lines: the plant's wake-up is its absolute-deadline `clock_nanosleep`, the controller's is
//!   from DDS waking it to taking the state, its "missed" an answer later than one period),
//! - `hw_bridge` (1 ms) on `mcu_emulator`'s pty with the controller, when the bridge has the
//!   real-time options (its `--help` names `run.realtime_priority`),
//! - `cyclictest` (Debian rt-tests, 1 ms interval, histogram to 2 ms): the floor,
//!
//! in the matrix {idle, both cores loaded by `stress-ng --cpu 2`} × {default options, real-time
//! options (SCHED_FIFO 80, mlockall, 30 µs spin where a node has one)}. cyclictest runs in the
//! same conditions: `--policy=other` beside the default options, `-p 80 -m` beside the real-time
//! ones, always with `--default-system` (it does not set `/dev/cpu_dma_latency`, which the nodes
//! do not either). `mcu_emulator` plays the microcontroller, which a host's load does not touch,
//! so it runs at SCHED_FIFO 70 (`chrt`) in every cell.
//!
//! Beside every node cell a *witness* thread of this process (1 kHz absolute-deadline loop at
//! SCHED_FIFO 99) logs its own wake-ups later than 1 ms with their CLOCK_MONOTONIC times; a
//! node's late wake-up (its timing line's `late_wakeups`) that overlaps one of them was the
//! machine stopping everything (a VM stall), not the node. The table counts both.
//!
//! Rounds interleave every cell (the load's order alternates between rounds), so drift of the
//! shared VM hits every column; each column's histograms are merged over the rounds.
//!
//! ```sh
//! cargo build --release -p plant_sim_node -p controller_node -p hw_bridge_node
//! sudo cargo bench -p balancebot_e2e --bench rt_latency -- [--seconds 8] [--rounds 3] \
//!     [--only plant,hw,cyclictest] [--domain 171] [--bin-dir target/release]
//! ```
//!
//! Needs root (or CAP_SYS_NICE + CAP_IPC_LOCK) for the real-time column, `cyclictest`,
//! `stress-ng` and `chrt` on the PATH. Every child (stress-ng's workers included) is killed on
//! every way out of a cell, panics included (drop guards), and gets SIGKILL from the kernel if
//! this process dies (PR_SET_PDEATHSIG).

use rosnode::rt::{Periodic, RealtimeOptions, StallEvent, TimingReport, monotonic_ns};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

// ---------------------------------------------------------------------------------------------
// Options

struct Options {
    seconds: f64,
    rounds: usize,
    domain: u16,
    bin_dir: PathBuf,
    plant: bool,
    hw: bool,
    cyclictest: bool,
    load_workers: u32,
    priority: i32,
    spin_us: u32,
}

const USAGE: &str = "rt_latency [--seconds S (8)] [--rounds N (3)] [--only plant,hw,cyclictest] [--domain D (171)] [--bin-dir DIR] [--load-workers N (2)] [--priority P (80)] [--spin-us U (30)]";

fn parse_options() -> Result<Options, String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf();
    let mut options = Options {
        seconds: 8.0,
        rounds: 3,
        domain: 171,
        bin_dir: std::env::var_os("BALANCEBOT_BIN_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| root.join("target/release")),
        plant: true,
        hw: true,
        cyclictest: true,
        load_workers: 2,
        priority: 80,
        spin_us: 30,
    };
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = |name: &str| args.next().ok_or(format!("{name} needs a value; {USAGE}"));
        match arg.as_str() {
            // cargo bench passes --bench to harness = false binaries
            "--bench" => {}
            "--seconds" => {
                options.seconds = value("--seconds")?
                    .parse()
                    .map_err(|e| format!("--seconds: {e}"))?
            }
            "--rounds" => {
                options.rounds = value("--rounds")?
                    .parse()
                    .map_err(|e| format!("--rounds: {e}"))?
            }
            "--domain" => {
                options.domain = value("--domain")?
                    .parse()
                    .map_err(|e| format!("--domain: {e}"))?
            }
            "--bin-dir" => options.bin_dir = PathBuf::from(value("--bin-dir")?),
            "--load-workers" => {
                options.load_workers = value("--load-workers")?
                    .parse()
                    .map_err(|e| format!("--load-workers: {e}"))?
            }
            "--priority" => {
                options.priority = value("--priority")?
                    .parse()
                    .map_err(|e| format!("--priority: {e}"))?
            }
            "--spin-us" => {
                options.spin_us = value("--spin-us")?
                    .parse()
                    .map_err(|e| format!("--spin-us: {e}"))?
            }
            "--only" => {
                let list = value("--only")?;
                options.plant = false;
                options.hw = false;
                options.cyclictest = false;
                for part in list.split(',') {
                    match part.trim() {
                        "plant" => options.plant = true,
                        "hw" => options.hw = true,
                        "cyclictest" => options.cyclictest = true,
                        other => {
                            return Err(format!(
                                "--only: unknown part '{other}' (plant, hw, cyclictest)"
                            ));
                        }
                    }
                }
            }
            "--help" | "-h" => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument '{other}'; {USAGE}")),
        }
    }
    if !options.seconds.is_finite() || options.seconds <= 0.0 || options.rounds == 0 {
        return Err("--seconds must be > 0 and --rounds ≥ 1".into());
    }
    Ok(options)
}

// ---------------------------------------------------------------------------------------------
// Children that cannot outlive a cell

/// A child process, killed (SIGKILL) and reaped when dropped, and by the kernel if this
/// process dies first. With `group`, every process whose parent it is gets SIGKILL too
/// (stress-ng's workers).
struct Guard {
    child: Child,
    name: String,
    group: bool,
}

fn command(binary: &Path, args: &[String], domain: u16) -> Command {
    let mut command = Command::new(binary);
    command
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stdin(Stdio::null());
    // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        command.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    command
}

fn spawn(mut command: Command, name: &str, out: &Path, group: bool) -> Result<Guard, String> {
    let stdout = std::fs::File::create(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let stderr_path = out.with_extension("err");
    let stderr =
        std::fs::File::create(&stderr_path).map_err(|e| format!("{}: {e}", out.display()))?;
    let child = command
        .stdout(stdout)
        .stderr(stderr)
        .spawn()
        .map_err(|e| format!("starting {name}: {e}"))?;
    Ok(Guard {
        child,
        name: name.to_string(),
        group,
    })
}

/// The pids whose parent is `pid` (from /proc).
fn children_of(pid: u32) -> Vec<u32> {
    let mut children = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return children;
    };
    for entry in entries.flatten() {
        let Some(child) = entry
            .file_name()
            .to_str()
            .and_then(|s| s.parse::<u32>().ok())
        else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{child}/stat")) else {
            continue;
        };
        // pid (comm) state ppid …: comm may hold spaces, so read after the last ')'
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().nth(1))
            .and_then(|s| s.parse::<u32>().ok());
        if ppid == Some(pid) {
            children.push(child);
        }
    }
    children
}

fn send_signal(pid: u32, signal: i32) {
    // SAFETY: a plain system call on a pid this process started.
    unsafe { libc::kill(pid as libc::pid_t, signal) };
}

impl Guard {
    fn signal(&self, signal: i32) {
        send_signal(self.child.id(), signal);
    }

    /// Waits for the child to exit on its own.
    fn wait(&mut self, timeout: Duration) -> Result<(), String> {
        let deadline = Instant::now() + timeout;
        loop {
            if self
                .child
                .try_wait()
                .map_err(|e| format!("{}: {e}", self.name))?
                .is_some()
            {
                return Ok(());
            }
            if Instant::now() > deadline {
                return Err(format!("{} did not exit within {timeout:?}", self.name));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// SIGINT, then the wait; the drop kills it if it does not stop.
    fn stop(&mut self, timeout: Duration) -> Result<(), String> {
        self.signal(libc::SIGINT);
        self.wait(timeout)
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_some() {
            return;
        }
        let workers = if self.group {
            children_of(self.child.id())
        } else {
            Vec::new()
        };
        if self.group {
            // stress-ng stops its workers on SIGTERM; whatever is left gets SIGKILL below.
            self.signal(libc::SIGTERM);
            let _ = self.wait(Duration::from_secs(3));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        for worker in workers {
            send_signal(worker, libc::SIGKILL);
        }
    }
}

fn wait_for_line(path: &Path, prefix: &str, timeout: Duration) -> Result<(), String> {
    let deadline = Instant::now() + timeout;
    loop {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        if text.lines().any(|l| l.starts_with(prefix)) {
            return Ok(());
        }
        if Instant::now() > deadline {
            return Err(format!(
                "no '{prefix}' in {} within {timeout:?}",
                path.display()
            ));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

// ---------------------------------------------------------------------------------------------
// The witness: is a late wake-up the node's or the machine's?

/// A 1 kHz absolute-deadline loop on a thread of this process at SCHED_FIFO 99 (above every
/// node), running beside each node cell; its wake-ups later than 1 ms, with their times on
/// CLOCK_MONOTONIC (the clock of the nodes' `late_wakeups`), tell whether the whole machine
/// was stopped when a node woke late (a VM stall: both late at once) or the node alone.
/// It costs a wake-up of a few µs per ms on one core.
struct Witness {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Vec<StallEvent>>>,
}

/// Two late wake-ups are the same stall when they overlap within this, ns.
const SAME_STALL_SLACK_NS: u64 = 1_000_000;

impl Witness {
    fn start() -> Result<Witness, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("rt_latency witness".into())
            .spawn(move || {
                let applied = RealtimeOptions::new(99, false, 0).apply();
                let _ = ready_tx.send(applied);
                let mut periodic = Periodic::new(monotonic_ns() + 1_000_000, 1_000_000, 0);
                while !flag.load(Ordering::Relaxed) {
                    if let Some(now) = periodic.wait() {
                        periodic.advance(now);
                    }
                }
                periodic.stalls().events().to_vec()
            })
            .map_err(|e| format!("starting the witness thread: {e}"))?;
        let mut witness = Witness {
            stop,
            thread: Some(thread),
        };
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(witness),
            Ok(Err(e)) => {
                witness.finish();
                Err(format!("witness thread: {e}"))
            }
            Err(_) => Err("the witness thread ended at once".into()),
        }
    }

    /// Stops the witness; its late wake-ups (> 1 ms).
    fn finish(&mut self) -> Vec<StallEvent> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for Witness {
    fn drop(&mut self) {
        self.finish();
    }
}

// ---------------------------------------------------------------------------------------------
// Histograms merged over rounds

/// Wake-up latencies as (bucket lower edge µs → count) with the exact maximum, merged over the
/// rounds of one cell.
#[derive(Clone, Default)]
struct Column {
    buckets: BTreeMap<u64, u64>,
    count: u64,
    max_us: f64,
    cycles: u64,
    missed: u64,
    runs: usize,
    /// cyclictest: samples past its histogram's last bucket (their values are not known, only
    /// that they are ≥ the bound; the maximum is exact).
    overflow: u64,
    /// Late wake-ups over 1 ms the node logged (`late_wakeups`, with times).
    stalls: u64,
    /// Those the witness was late for at the same time (the machine stalled).
    stalls_shared: u64,
    /// The witness's own late wake-ups over 1 ms during the cells.
    witness_stalls: u64,
}

impl Column {
    fn add_report(&mut self, report: &TimingReport) {
        for &(us, n) in &report.wake_histogram_us {
            *self.buckets.entry(us).or_default() += u64::from(n);
            self.count += u64::from(n);
        }
        self.max_us = self.max_us.max(report.wake_latency.max_us);
        self.cycles += report.cycles;
        self.missed += report.missed;
        self.runs += 1;
    }

    fn add_stalls(&mut self, report: &TimingReport, witness: &[StallEvent]) {
        self.stalls += report.late_wakeups.len() as u64;
        self.stalls_shared += report
            .late_wakeups
            .iter()
            .filter(|e| witness.iter().any(|w| w.overlaps(e, SAME_STALL_SLACK_NS)))
            .count() as u64;
        self.witness_stalls += witness.len() as u64;
    }

    fn percentile_us(&self, p: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let rank = ((p / 100.0) * self.count as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (&us, &n) in &self.buckets {
            seen += n;
            if seen >= rank {
                return (us as f64).min(self.max_us);
            }
        }
        self.max_us
    }

    fn at_least_us(&self, us: u64) -> u64 {
        self.buckets.range(us..).map(|(_, &n)| n).sum()
    }

    /// Missed cycles over all cycles (a node's `cycles` count its missed ones too).
    fn missed_pct(&self) -> f64 {
        if self.cycles == 0 {
            f64::NAN
        } else {
            100.0 * self.missed as f64 / self.cycles as f64
        }
    }
}

/// cyclictest's histogram (`-h BOUND -q`): `NNNNNN COUNT` lines, then `# Total`, `# Max
/// Latencies`, `# Histogram Overflows`.
fn parse_cyclictest(text: &str, bound_us: u64) -> Result<Column, String> {
    let mut column = Column::default();
    let mut max = None;
    for line in text.lines() {
        let line = line.trim();
        if let Some(rest) = line.strip_prefix("# Max Latencies:") {
            max = rest.split_whitespace().next().and_then(|v| v.parse().ok());
        } else if let Some(rest) = line.strip_prefix("# Histogram Overflows:") {
            column.overflow = rest
                .split_whitespace()
                .next()
                .and_then(|v| v.parse().ok())
                .unwrap_or(0);
        } else if !line.starts_with('#') {
            let mut fields = line.split_whitespace();
            if let (Some(us), Some(n)) = (fields.next(), fields.next())
                && let (Ok(us), Ok(n)) = (us.parse::<u64>(), n.parse::<u64>())
                && n > 0
            {
                *column.buckets.entry(us).or_default() += n;
                column.count += n;
            }
        }
    }
    let max: f64 = max.ok_or("cyclictest printed no '# Max Latencies'")?;
    if column.overflow > 0 {
        // unknown values ≥ the bound: counted at the bound, so percentiles stay honest
        *column.buckets.entry(bound_us).or_default() += column.overflow;
        column.count += column.overflow;
    }
    column.max_us = max;
    // a wake-up later than a whole period: cyclictest's counterpart of a missed deadline
    column.missed = column.at_least_us(PERIOD_US);
    column.cycles = column.count;
    column.runs = 1;
    Ok(column)
}

fn merge(into: &mut Column, from: &Column) {
    for (&us, &n) in &from.buckets {
        *into.buckets.entry(us).or_default() += n;
    }
    into.count += from.count;
    into.max_us = into.max_us.max(from.max_us);
    into.cycles += from.cycles;
    into.missed += from.missed;
    into.overflow += from.overflow;
    into.runs += from.runs;
    into.stalls += from.stalls;
    into.stalls_shared += from.stalls_shared;
    into.witness_stalls += from.witness_stalls;
}

// ---------------------------------------------------------------------------------------------
// Cells

const PERIOD_US: u64 = 1_000;
const CYCLICTEST_BOUND_US: u64 = 2_000;

#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Debug)]
enum Load {
    Idle,
    Loaded,
}

#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Debug)]
enum Opts {
    Default,
    Realtime,
}

#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Debug)]
enum Subject {
    PlantSim,
    PlantController,
    HwBridge,
    HwController,
    Cyclictest,
}

impl Subject {
    fn label(self) -> &'static str {
        match self {
            Subject::PlantSim => "plant_sim",
            Subject::PlantController => "controller (with plant_sim)",
            Subject::HwBridge => "hw_bridge",
            Subject::HwController => "controller (with hw_bridge)",
            Subject::Cyclictest => "cyclictest",
        }
    }
}

type Results = BTreeMap<(Subject, Load, Opts), Column>;

/// A node cell's two timing reports (the loop node's, the controller's) and the witness's late
/// wake-ups over the same time.
type Cell = (TimingReport, TimingReport, Vec<StallEvent>);

fn add(results: &mut Results, key: (Subject, Load, Opts), column: &Column) {
    merge(results.entry(key).or_default(), column);
}

struct Bench<'a> {
    options: &'a Options,
    dir: PathBuf,
    next_domain: u16,
    /// hw_bridge takes `run.spin_us`.
    hw_spin: bool,
}

impl Bench<'_> {
    fn domain(&mut self) -> u16 {
        let domain = self.next_domain;
        // ROS_DOMAIN_ID ≤ 232 (RTPS ports); a fresh one per cell so no cell hears another
        self.next_domain = if domain >= 232 { 1 } else { domain + 1 };
        domain
    }

    fn bin(&self, name: &str) -> PathBuf {
        self.options.bin_dir.join(name)
    }

    fn rt_params(&self, opts: Opts, spin: bool) -> Vec<String> {
        match opts {
            Opts::Default => Vec::new(),
            Opts::Realtime => {
                let mut kv = vec![
                    format!("run.realtime_priority:={}", self.options.priority),
                    "run.lock_memory:=true".to_string(),
                ];
                if spin {
                    kv.push(format!("run.spin_us:={}", self.options.spin_us));
                }
                kv
            }
        }
    }

    fn controller(&mut self, opts: Opts, domain: u16, tag: &str) -> Result<Guard, String> {
        let mut args = vec!["--ros-args".to_string()];
        for kv in [
            "run.time_mode:=realtime",
            "strategy:=lqr",
            "control_period_s:=0.001",
        ]
        .map(String::from)
        .into_iter()
        .chain(self.rt_params(opts, false))
        {
            args.extend(["-p".to_string(), kv]);
        }
        spawn(
            command(&self.bin("controller"), &args, domain),
            "controller",
            &self.dir.join(format!("{tag}-controller.out")),
            false,
        )
    }

    /// plant_sim realtime 1 kHz + the controller; the two timing reports.
    fn plant_cell(&mut self, opts: Opts) -> Result<Cell, String> {
        let domain = self.domain();
        let tag = format!("plant-{domain}");
        let mut args = vec!["--ros-args".to_string()];
        for kv in [
            "run.time_mode:=realtime".to_string(),
            "run.control_period_s:=0.001".into(),
            format!("run.duration_s:={:?}", self.options.seconds),
        ]
        .into_iter()
        .chain(self.rt_params(opts, true))
        {
            args.extend(["-p".to_string(), kv]);
        }
        let plant_out = self.dir.join(format!("{tag}-plant_sim.out"));
        let mut plant = spawn(
            command(&self.bin("plant_sim"), &args, domain),
            "plant_sim",
            &plant_out,
            false,
        )?;
        let mut controller = self.controller(opts, domain, &tag)?;
        let mut witness = Witness::start()?;
        plant.wait(Duration::from_secs_f64(self.options.seconds + 60.0))?;
        let witness = witness.finish();
        controller.stop(Duration::from_secs(10))?;
        let plant_report = read_report(&plant_out)?;
        let controller_report = read_report(&self.dir.join(format!("{tag}-controller.out")))?;
        Ok((plant_report, controller_report, witness))
    }

    /// mcu_emulator on a pty (SCHED_FIFO 70: it plays hardware) + hw_bridge 1 kHz + the
    /// controller; the bridge's and the controller's timing reports.
    fn hw_cell(&mut self, opts: Opts) -> Result<Cell, String> {
        let domain = self.domain();
        let tag = format!("hw-{domain}");
        let link = self.dir.join(format!("{tag}-tty"));
        let params = self.dir.join(format!("{tag}-emulator.yaml"));
        std::fs::write(
            &params,
            "mcu_emulator:\n  ros__parameters:\n    imu_rate_hz: 1000.0\n    encoder_rate_hz: 1000.0\n",
        )
        .map_err(|e| e.to_string())?;
        let emulator_out = self.dir.join(format!("{tag}-mcu_emulator.out"));
        let mut emulator_args = vec![
            "-f".to_string(),
            "70".to_string(),
            self.bin("mcu_emulator").display().to_string(),
        ];
        emulator_args.extend([
            "--link".to_string(),
            link.display().to_string(),
            "--params-file".to_string(),
            params.display().to_string(),
        ]);
        let mut emulator = spawn(
            command(Path::new("chrt"), &emulator_args, domain),
            "mcu_emulator",
            &emulator_out,
            false,
        )?;
        wait_for_line(&emulator_out, "mcu_emulator-ready", Duration::from_secs(10))?;
        let mut args = vec!["--ros-args".to_string()];
        for kv in [
            format!("port:={}", link.display()),
            "arm_on_start:=true".into(),
            "run.control_period_s:=0.001".into(),
            format!("run.duration_s:={:?}", self.options.seconds),
        ]
        .into_iter()
        .chain(self.rt_params(opts, self.hw_spin))
        {
            args.extend(["-p".to_string(), kv]);
        }
        let bridge_out = self.dir.join(format!("{tag}-hw_bridge.out"));
        let mut bridge = spawn(
            command(&self.bin("hw_bridge"), &args, domain),
            "hw_bridge",
            &bridge_out,
            false,
        )?;
        let mut controller = self.controller(opts, domain, &tag)?;
        let mut witness = Witness::start()?;
        bridge.wait(Duration::from_secs_f64(self.options.seconds + 60.0))?;
        let witness = witness.finish();
        controller.stop(Duration::from_secs(10))?;
        emulator.stop(Duration::from_secs(10))?;
        let bridge_report = read_report(&bridge_out)?;
        let controller_report = read_report(&self.dir.join(format!("{tag}-controller.out")))?;
        Ok((bridge_report, controller_report, witness))
    }

    fn cyclictest_cell(&mut self, opts: Opts) -> Result<Column, String> {
        let mut args: Vec<String> = vec![
            "-i".into(),
            PERIOD_US.to_string(),
            "-D".into(),
            format!("{}", self.options.seconds.ceil() as u64),
            "-h".into(),
            CYCLICTEST_BOUND_US.to_string(),
            "-q".into(),
            "--default-system".into(),
        ];
        match opts {
            Opts::Default => args.push("--policy=other".into()),
            Opts::Realtime => {
                args.extend(["-m".into(), "-p".into(), self.options.priority.to_string()])
            }
        }
        let out = self.dir.join("cyclictest.out");
        let mut cyclictest = spawn(
            command(Path::new("cyclictest"), &args, 0),
            "cyclictest",
            &out,
            false,
        )?;
        cyclictest.wait(Duration::from_secs_f64(self.options.seconds + 30.0))?;
        let text = std::fs::read_to_string(&out).map_err(|e| e.to_string())?;
        parse_cyclictest(&text, CYCLICTEST_BOUND_US).map_err(|e| {
            let err = std::fs::read_to_string(out.with_extension("err")).unwrap_or_default();
            format!("{e}; stderr: {}", err.trim())
        })
    }

    fn stress(&self) -> Result<Guard, String> {
        let args = vec![
            "--cpu".to_string(),
            self.options.load_workers.to_string(),
            "--timeout".into(),
            // a bound of its own, should everything else fail
            "3600s".into(),
        ];
        let guard = spawn(
            command(Path::new("stress-ng"), &args, 0),
            "stress-ng",
            &self.dir.join("stress-ng.out"),
            true,
        )?;
        // let the workers start and the scheduler settle
        std::thread::sleep(Duration::from_millis(1_500));
        Ok(guard)
    }
}

/// The cells' scratch folder, removed on every way out of the run.
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn read_report(path: &Path) -> Result<TimingReport, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    TimingReport::parse(&text).ok_or_else(|| {
        let err = std::fs::read_to_string(path.with_extension("err")).unwrap_or_default();
        let tail: Vec<&str> = err.lines().rev().take(5).collect();
        format!(
            "no balancebot-timing line in {}; stderr ends: {}",
            path.display(),
            tail.into_iter().rev().collect::<Vec<_>>().join(" | ")
        )
    })
}

fn column_of(report: &TimingReport, witness: &[StallEvent]) -> Column {
    let mut column = Column::default();
    column.add_report(report);
    column.add_stalls(report, witness);
    column
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// Whether hw_bridge's `--help` names `run.realtime_priority`, and `run.spin_us`.
fn hw_bridge_rt_options(bin: &Path) -> (bool, bool) {
    let help = Command::new(bin)
        .arg("--help")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
        .unwrap_or_default();
    (help.contains("realtime_priority"), help.contains("spin_us"))
}

// ---------------------------------------------------------------------------------------------
// Output

fn fmt_us(v: f64) -> String {
    if v.is_nan() {
        "–".into()
    } else if v >= 100.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.1}")
    }
}

fn load_label(load: Load, options: &Options) -> String {
    match load {
        Load::Idle => "idle".into(),
        Load::Loaded => format!("stress-ng --cpu {}", options.load_workers),
    }
}

fn opts_label(opts: Opts, subject: Subject, options: &Options, hw_spin: bool) -> String {
    match opts {
        Opts::Default => "default".into(),
        Opts::Realtime => {
            let spin = subject == Subject::PlantSim || (subject == Subject::HwBridge && hw_spin);
            format!(
                "FIFO {}, mlockall{}",
                options.priority,
                if spin {
                    format!(", spin {} µs", options.spin_us)
                } else {
                    String::new()
                }
            )
        }
    }
}

fn table(results: &Results, options: &Options, hw_spin: bool) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| node | load | options | wake-up p50 µs | p99 µs | max µs | cycles | missed | missed % | late wake-ups > 1 ms: the node's / at the same time as the witness's / the witness's | cyclictest p50 / p99 / max µs · wake-ups ≥ 1 period late | goal (RT options: p99 ≤ cyclictest p99 + 50 µs; missed ≤ 0.1 % idle, ≤ 1 % loaded) |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (&(subject, load, opts), column) in results {
        if subject == Subject::Cyclictest {
            continue;
        }
        let floor = results.get(&(Subject::Cyclictest, load, opts));
        let floor_text = floor.map_or("–".to_string(), |f| {
            format!(
                "{} / {} / {} · {:.3} %",
                fmt_us(f.percentile_us(50.0)),
                fmt_us(f.percentile_us(99.0)),
                fmt_us(f.max_us),
                f.missed_pct()
            )
        });
        let goal = match (opts, floor) {
            (Opts::Realtime, Some(floor)) => {
                let p99_ok = column.percentile_us(99.0) <= floor.percentile_us(99.0) + 50.0;
                let limit = if load == Load::Idle { 0.1 } else { 1.0 };
                let missed_ok = column.missed_pct() <= limit;
                format!(
                    "p99 {} · missed {}",
                    if p99_ok { "✓" } else { "✗" },
                    if missed_ok { "✓" } else { "✗" }
                )
            }
            (Opts::Realtime, None) => "(no cyclictest)".into(),
            (Opts::Default, _) => String::new(),
        };
        let stalls = if column.stalls == 0 && column.max_us > 1_000.0 {
            // the node does not log its late wake-ups (hw_bridge's ticks)
            format!("not logged / – / {}", column.witness_stalls)
        } else {
            format!(
                "{} / {} / {}",
                column.stalls, column.stalls_shared, column.witness_stalls
            )
        };
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.3} | {} | {} | {} |",
            subject.label(),
            load_label(load, options),
            opts_label(opts, subject, options, hw_spin),
            fmt_us(column.percentile_us(50.0)),
            fmt_us(column.percentile_us(99.0)),
            fmt_us(column.max_us),
            column.cycles,
            column.missed,
            column.missed_pct(),
            stalls,
            floor_text,
            goal
        );
    }
    out
}

/// Where the tails are: counts per latency band for every cell, cyclictest included.
fn histogram_table(results: &Results, options: &Options, hw_spin: bool) -> String {
    const BANDS: [(u64, u64, &str); 8] = [
        (0, 10, "< 10"),
        (10, 50, "10–50"),
        (50, 100, "50–100"),
        (100, 200, "100–200"),
        (200, 500, "200–500"),
        (500, 1_000, "500–1000"),
        (1_000, 10_000, "1–10 ms"),
        (10_000, u64::MAX, "≥ 10 ms"),
    ];
    let mut out = String::new();
    let _ = write!(out, "| wake-ups (count per band, µs) | load | options |");
    for (_, _, label) in BANDS {
        let _ = write!(out, " {label} |");
    }
    let _ = writeln!(out, " total |");
    let _ = writeln!(out, "|---|---|---|{}---|", "---|".repeat(BANDS.len()));
    let mut keys: Vec<_> = results.keys().copied().collect();
    // cyclictest first in each condition: the floor the others are read against
    keys.sort_by_key(|&(subject, load, opts)| {
        (load, opts, subject != Subject::Cyclictest, subject)
    });
    for key in keys {
        let (subject, load, opts) = key;
        let column = &results[&key];
        let _ = write!(
            out,
            "| {} | {} | {} |",
            subject.label(),
            load_label(load, options),
            opts_label(opts, subject, options, hw_spin)
        );
        for (from, to, _) in BANDS {
            let n: u64 = column.buckets.range(from..to).map(|(_, &n)| n).sum();
            let _ = write!(out, " {n} |");
        }
        let _ = writeln!(out, " {} |", column.count);
    }
    out
}

// ---------------------------------------------------------------------------------------------

fn run(options: &Options) -> Result<(), String> {
    let (hw_rt, hw_spin) = hw_bridge_rt_options(&options.bin_dir.join("hw_bridge"));
    let hw = options.hw && hw_rt;
    if options.hw && !hw {
        eprintln!(
            "rt_latency: {} has no run.realtime_priority (its --help): hw_bridge cells skipped",
            options.bin_dir.join("hw_bridge").display()
        );
    }
    for (wanted, name) in [
        (options.plant, "plant_sim"),
        (options.plant || hw, "controller"),
    ] {
        if wanted && !options.bin_dir.join(name).exists() {
            return Err(format!(
                "{} missing: cargo build --release -p plant_sim_node -p controller_node -p hw_bridge_node",
                options.bin_dir.join(name).display()
            ));
        }
    }
    let dir = std::env::temp_dir().join(format!("rt_latency-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let _scratch = Scratch(dir.clone());
    let mut bench = Bench {
        options,
        dir: dir.clone(),
        next_domain: options.domain,
        hw_spin,
    };
    let mut failures: Vec<String> = Vec::new();
    let mut cell_loads: BTreeMap<Load, Vec<f64>> = BTreeMap::new();
    let started = Instant::now();
    let start_load = load_average();
    let mut results = Results::new();
    for round in 0..options.rounds {
        let loads = if round % 2 == 0 {
            [Load::Idle, Load::Loaded]
        } else {
            [Load::Loaded, Load::Idle]
        };
        for load in loads {
            let _stress = match load {
                Load::Loaded => Some(bench.stress()?),
                Load::Idle => None,
            };
            let opts_order = if round % 2 == 0 {
                [Opts::Default, Opts::Realtime]
            } else {
                [Opts::Realtime, Opts::Default]
            };
            for opts in opts_order {
                let average = load_average();
                eprintln!("round {round} {load:?} {opts:?}: load average {average}");
                if let Some(one) = average
                    .split_whitespace()
                    .next()
                    .and_then(|v| v.parse().ok())
                {
                    cell_loads.entry(load).or_default().push(one);
                }
                if options.cyclictest {
                    match bench.cyclictest_cell(opts) {
                        Err(e) => failures
                            .push(format!("round {round} {load:?} {opts:?} cyclictest: {e}")),
                        Ok(column) => {
                            eprintln!(
                                "round {round} {load:?} {opts:?} cyclictest: p50 {} p99 {} max {} µs",
                                fmt_us(column.percentile_us(50.0)),
                                fmt_us(column.percentile_us(99.0)),
                                fmt_us(column.max_us)
                            );
                            add(&mut results, (Subject::Cyclictest, load, opts), &column);
                        }
                    }
                }
                if options.plant {
                    match bench.plant_cell(opts) {
                        Err(e) => {
                            failures.push(format!("round {round} {load:?} {opts:?} plant_sim: {e}"))
                        }
                        Ok((plant, controller, witness)) => {
                            eprintln!(
                                "round {round} {load:?} {opts:?} plant_sim: {} cycles, {} missed, {}; controller {}",
                                plant.cycles,
                                plant.missed,
                                plant.wake_latency,
                                controller.wake_latency
                            );
                            add(
                                &mut results,
                                (Subject::PlantSim, load, opts),
                                &column_of(&plant, &witness),
                            );
                            add(
                                &mut results,
                                (Subject::PlantController, load, opts),
                                &column_of(&controller, &witness),
                            );
                        }
                    }
                }
                if hw {
                    match bench.hw_cell(opts) {
                        Err(e) => {
                            failures.push(format!("round {round} {load:?} {opts:?} hw_bridge: {e}"))
                        }
                        Ok((bridge, controller, witness)) => {
                            eprintln!(
                                "round {round} {load:?} {opts:?} hw_bridge: {} cycles, {} missed, {}; controller {}",
                                bridge.cycles,
                                bridge.missed,
                                bridge.wake_latency,
                                controller.wake_latency
                            );
                            add(
                                &mut results,
                                (Subject::HwBridge, load, opts),
                                &column_of(&bridge, &witness),
                            );
                            add(
                                &mut results,
                                (Subject::HwController, load, opts),
                                &column_of(&controller, &witness),
                            );
                        }
                    }
                }
            }
        }
    }
    println!(
        "rt_latency: {} rounds × {} s per cell, {:.0} s in all; load average {} at the start, {} at the end; 1 kHz everywhere\n",
        options.rounds,
        options.seconds,
        started.elapsed().as_secs_f64(),
        start_load,
        load_average()
    );
    for (load, averages) in &cell_loads {
        let lo = averages.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = averages.iter().copied().fold(0.0, f64::max);
        println!(
            "{} cells: 1-min load average {lo:.2}–{hi:.2} at their starts",
            load_label(*load, options)
        );
    }
    println!();
    println!("{}", table(&results, options, hw_spin));
    println!("{}", histogram_table(&results, options, hw_spin));
    if !failures.is_empty() {
        println!("{} cells failed (left out of the tables):", failures.len());
        for failure in &failures {
            println!("- {failure}");
        }
        return Err(format!("{} cells failed", failures.len()));
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    let options = match parse_options() {
        Ok(options) => options,
        Err(error) => {
            eprintln!("rt_latency: {error}");
            return std::process::ExitCode::FAILURE;
        }
    };
    match run(&options) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("rt_latency: {error}");
            std::process::ExitCode::FAILURE
        }
    }
}

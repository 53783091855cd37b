//! `recorder_bench`: the recorder node's sustained rate over DDS on loopback, against a bare
//! subscriber in the same run (BENCHMARKS.md, "Recorder throughput").
//!
//! `recorder_bench run` publishes `/state` (`StateEstimate`, 100 bytes of CDR: a header with a
//! 49-character frame id and four float64, every stamp unique) at each offered rate for a fixed
//! time, paced in 1 ms batches, to two receivers in turn, each a fresh process:
//! - **sink**: `recorder_bench sink`, a bare ros2-client subscriber with the recorder's reader
//!   QoS that only counts samples (take until empty, else sleep 200 µs, the recorder's loop
//!   without the bag): the ceiling DDS itself gives on this machine;
//! - **recorder**: the real `recorder` node with `topics:=[state]`; what its bag holds
//!   afterwards (read back with rosbag) is what it recorded.
//!
//! After the last sample the publisher waits `--drain-s` for retransmissions, then the receiver
//! gets SIGINT and reports. Loss = published − received. The publisher offers reliable QoS,
//! keep-last `--publisher-depth` (default 1000, the recorder's reader depth; the project's
//! publishers use 10, see `--publisher-depth 10`). Output: one JSON line per step, then a
//! markdown table of medians over `--reps` repetitions.
//!
//! Each step runs in a fresh domain (ten, from `--domain-base`, default `ROS_DOMAIN_ID`):
//! `ROS_DOMAIN_ID=160 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST target/release/recorder_bench run`

use balancebot_msgs::StateEstimate;
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::std_msgs::Header;
use clap::{Parser, Subcommand};
use recorder_node::catalogue;
use ros2_client::qos::History;
use rosnode::{NodeSetup, RosArgs, RosNode, qos, topics};
use std::io::{BufRead, BufReader, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant};

/// The frame id that makes a StateEstimate exactly 100 bytes of CDR.
const FRAME_ID: &str = "base_link/benchmark/frame/padding/to/100/bytes/x";
/// The sink's wait when its reader is empty: the recorder's `IDLE_SLEEP`.
const SINK_IDLE: Duration = Duration::from_micros(200);
/// Stamp of sample 0 and the step between samples: the stamp carries the publish index.
const FIRST_STAMP_NS: i64 = 1_000_000_000;
const STAMP_STEP_NS: i64 = 10_000;

#[derive(Parser)]
#[command(name = "recorder_bench")]
struct Options {
    #[command(subcommand)]
    mode: Mode,
}

#[derive(Subcommand)]
enum Mode {
    /// Count `/state` samples until SIGINT, then print `received N`.
    Sink,
    /// The benchmark (see the module docs).
    Run {
        /// Offered rates, messages/s.
        #[arg(long, value_delimiter = ',', default_value = "10000,30000,100000")]
        rates: Vec<f64>,
        /// Publishing time per step, s.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// Repetitions of each (rate, receiver) step.
        #[arg(long, default_value_t = 3)]
        reps: usize,
        /// Keep-last depth of the publisher.
        #[arg(long, default_value_t = 1000)]
        publisher_depth: usize,
        /// Wait after the last sample before stopping the receiver, s.
        #[arg(long, default_value_t = 2.0)]
        drain_s: f64,
        /// Only the recorder (no sink steps).
        #[arg(long)]
        recorder_only: bool,
        /// Folder of the `recorder` binary (default: this binary's).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
        /// Steps run in domains BASE…BASE+9 (default: ROS_DOMAIN_ID).
        #[arg(long)]
        domain_base: Option<u16>,
    },
}

/// Node `name` from the environment, in `domain` if given.
fn node(name: &str, domain: Option<u16>) -> Result<RosNode, String> {
    let (_, ros_args) = RosArgs::from_env().map_err(|e| e.to_string())?;
    let mut setup = NodeSetup::from_env(name).map_err(|e| e.to_string())?;
    if let Some(domain) = domain {
        setup.dds.domain_id = domain;
    }
    RosNode::new(setup, &ros_args).map_err(|e| e.to_string())
}

/// The reader QoS the recorder uses for `/state`.
fn recorder_reader_qos() -> Result<ros2_client::QosProfile, String> {
    catalogue()
        .into_iter()
        .find(|e| e.name == topics::STATE)
        .map(|e| e.recorder_qos())
        .ok_or_else(|| "no state topic in the catalogue".to_string())
}

fn sink() -> Result<(), String> {
    let stop = rosnode::stop_flag().map_err(|e| format!("signal handlers: {e}"))?;
    let mut node = node("recorder_bench_sink", None)?;
    let subscription = node
        .subscription::<StateEstimate>(topics::STATE, recorder_reader_qos()?)
        .map_err(|e| e.to_string())?;
    println!("{} sink", topics::READY_LINE_PREFIX);
    let _ = std::io::stdout().flush();
    let mut indexes = Vec::new();
    while !stop.is_set() {
        let mut any = false;
        while let Ok(Some((message, _))) = subscription.take() {
            indexes.push(index_of(&message));
            any = true;
        }
        if !any {
            std::thread::sleep(SINK_IDLE);
        }
    }
    println!("received {}", Where::of(indexes).line());
    Ok(())
}

/// The publish index a sample carries in its stamp.
fn index_of(message: &StateEstimate) -> u64 {
    u64::try_from((message.header.stamp.as_nanos() - FIRST_STAMP_NS) / STAMP_STEP_NS).unwrap_or(0)
}

/// Where the received samples lie in the published sequence: how many arrived, the first and
/// last index, and how many are missing between them (the rest is missing at the start or end).
struct Where {
    received: u64,
    first: u64,
    last: u64,
    holes: u64,
}

impl Where {
    fn of(mut indexes: Vec<u64>) -> Where {
        indexes.sort_unstable();
        indexes.dedup();
        let (first, last) = (
            indexes.first().copied().unwrap_or(0),
            indexes.last().copied().unwrap_or(0),
        );
        let received = indexes.len() as u64;
        Where {
            received,
            first,
            last,
            holes: (last + 1 - first).saturating_sub(received),
        }
    }

    fn line(&self) -> String {
        format!(
            "{} {} {} {}",
            self.received, self.first, self.last, self.holes
        )
    }

    fn parse(line: &str) -> Result<Where, String> {
        let numbers: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .map(|v| v.parse().map_err(|e| format!("`{line}`: {e}")))
            .collect::<Result<_, _>>()?;
        match numbers[..] {
            [received, first, last, holes] => Ok(Where {
                received,
                first,
                last,
                holes,
            }),
            _ => Err(format!("`{line}` is not `received N FIRST LAST HOLES`")),
        }
    }
}

/// A receiver process whose stdout lines arrive on a channel.
struct ReceiverProcess {
    child: Child,
    lines: Receiver<String>,
}

impl ReceiverProcess {
    fn spawn(mut command: Command) -> Result<Self, String> {
        let mut child = command
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| format!("starting a receiver: {e}"))?;
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let receiver = ReceiverProcess { child, lines };
        receiver.wait_for(topics::READY_LINE_PREFIX, Duration::from_secs(30))?;
        Ok(receiver)
    }

    fn wait_for(&self, prefix: &str, timeout: Duration) -> Result<String, String> {
        let deadline = Instant::now() + timeout;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(line) if line.starts_with(prefix) => return Ok(line),
                Ok(_) => {}
                Err(_) => break,
            }
        }
        Err(format!(
            "no line starting with `{prefix}` within {timeout:?}"
        ))
    }

    /// Peak resident set of the process so far (VmHWM), kB.
    fn peak_rss_kb(&self) -> Option<u64> {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).ok()?;
        status
            .lines()
            .find_map(|l| l.strip_prefix("VmHWM:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
    }

    /// SIGINT, then waits for the exit; returns the line starting with `prefix`.
    fn stop(mut self, prefix: &str) -> Result<String, String> {
        let status = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status()
            .map_err(|e| e.to_string())?;
        if !status.success() {
            return Err("kill -INT failed".into());
        }
        let line = self.wait_for(prefix, Duration::from_secs(60));
        let deadline = Instant::now() + Duration::from_secs(30);
        while matches!(self.child.try_wait(), Ok(None)) {
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                return Err("the receiver did not exit within 30 s of SIGINT".into());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        line
    }
}

fn state(k: u64) -> StateEstimate {
    let t_s = k as f64 * 1e-5;
    StateEstimate {
        header: Header::new(
            Time::from_nanos(FIRST_STAMP_NS + STAMP_STEP_NS * k as i64).expect("in range"),
            FRAME_ID,
        ),
        position: t_s.sin(),
        velocity: t_s.cos(),
        tilt: 0.1 * (4.0 * t_s).sin(),
        tilt_rate: 0.4 * (4.0 * t_s).cos(),
    }
}

/// Publishes `rate × seconds` samples paced in 1 ms batches; returns (published, refused by
/// the writer, achieved rate of published samples).
fn publish(
    publisher: &rosnode::Publisher<StateEstimate>,
    rate: f64,
    seconds: f64,
) -> (u64, u64, f64) {
    let total = (rate * seconds) as u64;
    let start = Instant::now();
    let mut sent: u64 = 0;
    let mut refused: u64 = 0;
    while sent + refused < total {
        let due = ((start.elapsed().as_secs_f64() * rate) as u64).min(total);
        if sent + refused >= due {
            std::thread::sleep(Duration::from_millis(1));
            continue;
        }
        while sent + refused < due {
            match publisher.publish(state(sent + refused)) {
                Ok(()) => sent += 1,
                Err(_) => refused += 1,
            }
        }
    }
    (sent, refused, sent as f64 / start.elapsed().as_secs_f64())
}

fn wait_matched(node: &mut RosNode, publisher: &rosnode::Publisher<StateEstimate>) -> bool {
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        if publisher.get_subscription_count(node.inner()) >= 1 {
            // let the reliable writer-reader handshake (first heartbeat/acknack) complete
            std::thread::sleep(Duration::from_millis(500));
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

fn bag_samples(bag: &Path) -> Result<Where, String> {
    let mut indexes = Vec::new();
    rosbag::Bag::open(bag)
        .and_then(|b| {
            b.read(|topic, message| {
                if topic.name == "/state" {
                    let state: StateEstimate =
                        balancebot_msgs::cdr::decode(message.data).map_err(|e| e.to_string())?;
                    indexes.push(index_of(&state));
                }
                Ok(())
            })
        })
        .map_err(|e| e.to_string())?;
    Ok(Where::of(indexes))
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// One table row: receiver, offered rate, and per repetition (achieved rate, published,
/// received).
type Row = (String, f64, Vec<(f64, u64, u64)>);

#[allow(clippy::too_many_arguments)]
fn run(
    rates: &[f64],
    seconds: f64,
    reps: usize,
    publisher_depth: usize,
    drain_s: f64,
    recorder_only: bool,
    bin_dir: &Path,
    domain_base: u16,
) -> Result<(), String> {
    let publisher_qos = qos::reliable().history(History::KeepLast {
        depth: publisher_depth,
    });
    let mut step = 0;
    let scratch = std::env::temp_dir().join(format!("recorder-bench-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).map_err(|e| e.to_string())?;
    let receivers: &[&str] = if recorder_only {
        &["recorder"]
    } else {
        &["sink", "recorder"]
    };
    let mut rows: Vec<Row> = Vec::new();
    for &rate in rates {
        for &which in receivers {
            let mut results = Vec::new();
            for rep in 0..reps {
                // Each step in a domain of its own (cycling through ten), with a fresh
                // publisher: a receiver that has exited can stay in a participant's discovery
                // data for its lease, and a reliable writer matched to such a dead reader
                // blocks once its history is full of samples nobody acknowledges.
                let domain = domain_base + (step % 10) as u16;
                step += 1;
                let mut node = node("recorder_bench", Some(domain))?;
                let _spinner = node.spawn_spinner().map_err(|e| e.to_string())?;
                let publisher = node
                    .publisher::<StateEstimate>(topics::STATE, publisher_qos.clone())
                    .map_err(|e| e.to_string())?;
                let idle_until = Instant::now() + Duration::from_secs(30);
                while publisher.get_subscription_count(node.inner()) > 0 {
                    if Instant::now() > idle_until {
                        return Err(format!("domain {domain} still has a /state reader"));
                    }
                    std::thread::sleep(Duration::from_millis(100));
                }
                let bag = scratch.join(format!("{which}-{rate}-{rep}"));
                let receiver = if which == "sink" {
                    let mut command =
                        Command::new(std::env::current_exe().map_err(|e| e.to_string())?);
                    command.arg("sink").env("ROS_DOMAIN_ID", domain.to_string());
                    ReceiverProcess::spawn(command)?
                } else {
                    let mut command = Command::new(bin_dir.join("recorder"));
                    command
                        .args(["--ros-args", "-p", "topics:=[state]", "-p"])
                        .arg(format!("run.bag_path:={}", bag.display()))
                        .env("ROS_DOMAIN_ID", domain.to_string());
                    ReceiverProcess::spawn(command)?
                };
                if !wait_matched(&mut node, &publisher) {
                    return Err(format!("{which} never matched the publisher"));
                }
                let (published, refused, achieved) = publish(&publisher, rate, seconds);
                std::thread::sleep(Duration::from_secs_f64(drain_s));
                let peak_rss_kb = receiver.peak_rss_kb().unwrap_or(0);
                let found = if which == "sink" {
                    Where::parse(&receiver.stop("received ")?)?
                } else {
                    receiver.stop("recorder: bag")?;
                    let found = bag_samples(&bag)?;
                    let _ = std::fs::remove_dir_all(&bag);
                    found
                };
                let received = found.received;
                println!(
                    "{{\"receiver\":\"{which}\",\"offered_per_s\":{rate},\"achieved_per_s\":{achieved:.0},\"published\":{published},\"received\":{received},\"refused\":{refused},\"lost\":{},\"missing_at_start\":{},\"missing_between\":{},\"missing_at_end\":{},\"receiver_peak_rss_kb\":{peak_rss_kb}}}",
                    published.saturating_sub(received),
                    found.first,
                    found.holes.saturating_sub(refused),
                    (published + refused).saturating_sub(found.last + 1),
                );
                let _ = std::io::stdout().flush();
                results.push((achieved, published, received));
            }
            rows.push((which.to_string(), rate, results));
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    println!(
        "\npublisher: reliable, keep-last {publisher_depth}; {seconds} s per step, {reps} reps; medians\n"
    );
    println!(
        "| receiver | offered msg/s | achieved publish msg/s | received msg/s | lost (median, max) | zero-loss reps |"
    );
    println!("|---|---|---|---|---|---|");
    for (which, rate, results) in rows {
        let achieved = median(results.iter().map(|r| r.0).collect());
        let lost: Vec<f64> = results
            .iter()
            .map(|r| r.1.saturating_sub(r.2) as f64)
            .collect();
        let received_rate = median(
            results
                .iter()
                .map(|r| r.2 as f64 / (r.1 as f64 / r.0))
                .collect(),
        );
        let zero = results.iter().filter(|r| r.2 >= r.1).count();
        println!(
            "| {which} | {rate:.0} | {achieved:.0} | {received_rate:.0} | {:.0}, {:.0} | {zero}/{} |",
            median(lost.clone()),
            lost.iter().copied().fold(0.0, f64::max),
            results.len()
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let options = Options::parse();
    let result = match options.mode {
        Mode::Sink => sink(),
        Mode::Run {
            rates,
            seconds,
            reps,
            publisher_depth,
            drain_s,
            recorder_only,
            bin_dir,
            domain_base,
        } => {
            let bin_dir = bin_dir.unwrap_or_else(|| {
                std::env::current_exe()
                    .ok()
                    .and_then(|p| p.parent().map(Path::to_path_buf))
                    .unwrap_or_default()
            });
            run(
                &rates,
                seconds,
                reps,
                publisher_depth,
                drain_s,
                recorder_only,
                &bin_dir,
                domain_base.unwrap_or_else(|| {
                    std::env::var("ROS_DOMAIN_ID")
                        .ok()
                        .and_then(|d| d.parse().ok())
                        .unwrap_or(160)
                }),
            )
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("recorder_bench: {e}");
            ExitCode::FAILURE
        }
    }
}

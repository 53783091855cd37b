//! `recorder`: records balancebot's topics into a rosbag2 bag folder, as `ros2 bag record` does.

use balancebot_msgs::RosMessage;
use balancebot_msgs::rosgraph_msgs::Clock;
use params::{ParamError, Validate};
use recorder_node::provenance::Provenance;
use recorder_node::timing::{LogClock, LogTimer};
use recorder_node::{RawSubscription, Selection, catalogue, subscribe};
use rosbag::{BagWriter, TopicId, TopicSpec, WriterOptions};
use rosnode::{LogLevel, NodeSetup, RosArgs, RosNode, topics};
use serde::Deserialize;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

const NODE: &str = "recorder";

/// How long the loop sleeps when no subscription has a sample: short, because a lockstep run
/// sends thousands of samples per second into readers of bounded depth.
const IDLE_SLEEP: Duration = Duration::from_micros(200);

const HELP: &str = "\
recorder: records balancebot's topics into a rosbag2 (Jazzy, MCAP) bag folder.

Parameters (--ros-args --params-file FILE -p KEY:=VALUE):
  topics: [state, /voltage_command]   topics to record (default: all of the topic table:
                                      clock, state, imu, joint_states, voltage_command,
                                      disturbance, controller/status, hw_bridge/status)
  topics_regex: '^/controller/'       or select by pattern on the absolute name
  exclude_topics: [hw_bridge/status]  never record these (as ros2 bag record --exclude-topics)
  run.bag_path: DIR                   bag folder (default bags/recording-<unix s>-<pid>)
  run.use_sim_time: true|false        log time = newest /clock (true) or receive time
                                      (false); unset: receive time until a /clock arrives
  run.provenance_file: FILE           YAML {entries: {k: v}, attachments: [files]}
  run.flush_interval_s: 0.5           longest time a message waits in an open chunk
Prints `balancebot-ready recorder` once subscribed, and `recorder: bag DIR` on exit.
SIGINT/SIGTERM finish the bag (summary, metadata.yaml).";

/// The top-level selection parameters.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct SelectionParams {
    topics: Vec<String>,
    topics_regex: String,
    exclude_topics: Vec<String>,
}

impl Validate for SelectionParams {
    fn validate(&self) -> Result<(), ParamError> {
        Ok(())
    }
}

/// `run.*`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RunParams {
    bag_path: String,
    use_sim_time: Option<bool>,
    provenance_file: String,
    flush_interval_s: f64,
}

impl Default for RunParams {
    fn default() -> Self {
        RunParams {
            bag_path: String::new(),
            use_sim_time: None,
            provenance_file: String::new(),
            flush_interval_s: 0.5,
        }
    }
}

impl Validate for RunParams {
    fn validate(&self) -> Result<(), ParamError> {
        params::require_positive("flush_interval_s", self.flush_interval_s)
    }
}

fn wall_now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
        .unwrap_or(0)
}

fn default_bag_path() -> PathBuf {
    let seconds = wall_now_ns() / 1_000_000_000;
    PathBuf::from("bags").join(format!("recording-{seconds}-{}", std::process::id()))
}

struct Tap {
    topic: TopicId,
    is_clock: bool,
    subscription: Box<dyn RawSubscription>,
}

/// Writes `samples` (sorted by arrival) to the bag, each logged at the clock current when it
/// arrived (a `/clock` sample moves that clock first).
fn write_in_arrival_order(
    samples: std::vec::Drain<'_, (usize, recorder_node::RawSample)>,
    taps: &[Tap],
    timer: &mut LogTimer,
    writer: &mut BagWriter,
) -> Result<(), String> {
    for (index, sample) in samples {
        let tap = &taps[index];
        let received_ns = sample.received_ns.unwrap_or_else(wall_now_ns);
        if tap.is_clock
            && let Some(clock_ns) = sample.clock_ns
        {
            timer.clock(clock_ns);
        }
        let log_time = timer.log_time(received_ns);
        let publish_time = sample
            .source_ns
            .and_then(|ns| u64::try_from(ns).ok())
            .unwrap_or(log_time);
        writer
            .write(tap.topic, log_time, publish_time, &sample.data)
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn run() -> Result<(), String> {
    let (own_args, ros_args) = RosArgs::from_env().map_err(|e| e.to_string())?;
    if own_args.iter().skip(1).any(|a| a == "--help" || a == "-h") {
        rosnode::outln!("{HELP}");
        return Ok(());
    }
    if let Some(unknown) = own_args.get(1) {
        return Err(format!(
            "unexpected argument '{unknown}' (parameters go after --ros-args; see --help)"
        ));
    }
    let stop = rosnode::stop_flag().map_err(|e| format!("signal handlers: {e}"))?;
    let setup = NodeSetup::from_env(NODE).map_err(|e| e.to_string())?;
    let mut node = RosNode::new(setup, &ros_args).map_err(|e| e.to_string())?;
    let selection_params: SelectionParams = node
        .parameters()
        .read_excluding(node.name(), "", &["run"])
        .map_err(|e| e.to_string())?;
    let run: RunParams = node.read_params("run").map_err(|e| e.to_string())?;
    let selection = Selection::new(selection_params.topics, &selection_params.topics_regex)?
        .excluding(selection_params.exclude_topics);
    let provenance = if run.provenance_file.is_empty() {
        Provenance::default()
    } else {
        Provenance::load(std::path::Path::new(&run.provenance_file))?
    };
    let bag_path = if run.bag_path.is_empty() {
        default_bag_path()
    } else {
        PathBuf::from(&run.bag_path)
    };
    let options = WriterOptions {
        flush_interval: Duration::from_secs_f64(run.flush_interval_s),
        custom_data: provenance.summary(),
        ..WriterOptions::default()
    };
    let fail = |e: rosbag::BagError| e.to_string();
    let mut writer = BagWriter::create(&bag_path, options).map_err(fail)?;
    let mut entries = provenance.entries.clone();
    entries
        .entry("software_version".into())
        .or_insert_with(|| env!("CARGO_PKG_VERSION").to_string());
    entries.insert("recorder".into(), node.fully_qualified_name());
    writer.add_metadata("balancebot", entries).map_err(fail)?;
    let start_ns = u64::try_from(wall_now_ns()).unwrap_or(0);
    for path in &provenance.attachments {
        let data = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let name = path.display().to_string();
        let media_type = if name.ends_with(".yaml") || name.ends_with(".yml") {
            "application/yaml"
        } else {
            "application/octet-stream"
        };
        writer
            .attach(&name, media_type, start_ns, &data)
            .map_err(fail)?;
    }

    let mut taps = Vec::new();
    for entry in catalogue() {
        let absolute = node.resolve(entry.name).map_err(|e| e.to_string())?;
        if !selection.selects(&absolute) {
            continue;
        }
        let schema = balancebot_msgs::ros2msg_schema(entry.type_name)
            .ok_or_else(|| format!("no ros2msg schema for {}", entry.type_name))?;
        let spec = TopicSpec::new(&absolute, entry.type_name, &schema, &[entry.offered_qos()])?;
        let topic = writer.add_topic(spec).map_err(fail)?;
        let subscription = subscribe(&mut node, entry.type_name, entry.name, entry.recorder_qos())?;
        taps.push(Tap {
            topic,
            is_clock: entry.type_name == Clock::TYPE_NAME && entry.name == topics::CLOCK,
            subscription,
        });
    }
    if taps.is_empty() {
        return Err("the topic selection matches none of the topic table's topics".into());
    }
    let mode = match run.use_sim_time {
        Some(true) => LogClock::Sim,
        Some(false) => LogClock::Wall,
        None => LogClock::Auto,
    };
    node.log(
        LogLevel::Info,
        &format!(
            "recording {} topics into {} ({mode:?} log time)",
            taps.len(),
            bag_path.display()
        ),
    );
    rosnode::outln!("{} {}", topics::READY_LINE_PREFIX, node.name());
    let _ = std::io::stdout().flush();

    let mut timer = LogTimer::new(mode);
    // Samples taken but not yet written: this round's, and those held back from the last.
    let mut round: Vec<(usize, recorder_node::RawSample)> = Vec::new();
    let mut failures: u64 = 0;
    while !stop.is_set() {
        // Everything that arrived before this instant is in the readers now; what arrives while
        // they are drained one after another waits for the next round, so that a `state` taken
        // late in the round does not miss the `/clock` tick that arrived before it and sits in
        // a reader drained earlier (log times would lag the clock by the drain's duration).
        let cutoff_ns = wall_now_ns();
        let held = round.len();
        for (index, tap) in taps.iter().enumerate() {
            loop {
                match tap.subscription.take_raw() {
                    Ok(Some(sample)) => round.push((index, sample)),
                    Ok(None) => break,
                    Err(e) => {
                        failures += 1;
                        if failures <= 10 {
                            node.log(LogLevel::Warn, &format!("dropped a sample: {e}"));
                        }
                    }
                }
            }
        }
        if round.len() == held {
            writer.flush_if_due().map_err(fail)?;
            std::thread::sleep(IDLE_SLEEP);
        }
        // Arrival order across topics, so that a message gets the clock that was current when
        // it arrived, not the one of whichever reader was drained first.
        round.sort_by_key(|(_, sample)| match sample.received_ns {
            Some(ns) if ns > cutoff_ns => (true, ns),
            Some(ns) => (false, ns),
            None => (false, i64::MAX),
        });
        let due = round
            .iter()
            .position(|(_, sample)| sample.received_ns.is_some_and(|ns| ns > cutoff_ns))
            .unwrap_or(round.len());
        write_in_arrival_order(round.drain(..due), &taps, &mut timer, &mut writer)?;
    }
    // Stopping: what was held back is written too.
    round.sort_by_key(|(_, sample)| sample.received_ns.unwrap_or(i64::MAX));
    write_in_arrival_order(round.drain(..), &taps, &mut timer, &mut writer)?;
    let summary = writer.finish().map_err(fail)?;
    node.log(
        LogLevel::Info,
        &format!(
            "stopped: {} messages in {}{}",
            summary.message_count,
            summary.directory.display(),
            if failures > 0 {
                format!(", {failures} undecodable samples dropped")
            } else {
                String::new()
            }
        ),
    );
    rosnode::outln!("recorder: bag {}", summary.directory.display());
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            rosnode::errln!("recorder: {message}");
            ExitCode::FAILURE
        }
    }
}

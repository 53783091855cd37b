//! `bag_play`: publishes a bag's messages onto DDS with their recorded timing, as
//! `ros2 bag play` does (what `balancebot replay` runs).

use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::rosgraph_msgs::Clock;
use balancebot_msgs::{RosMessage, StateEstimate, VoltageCommand, cdr};
use clap::Parser;
use recorder_node::catalogue::player_qos;
use recorder_node::timing::due_after;
use recorder_node::{RawPublisher, Selection, advertise};
use rosbag::Bag;
use rosnode::{LogLevel, NodeSetup, RosArgs, RosNode, qos, topics};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// How long the player stays up after the last message, so reliable readers can still get
/// retransmissions of the final samples.
const LINGER: Duration = Duration::from_millis(500);

/// Publish a rosbag2 bag's messages with their recorded timing.
///
/// QoS per topic comes from the bag's offered_qos_profiles (else the project's defaults);
/// only balancebot's message types can be published. `--ros-args` (remaps, ROS_DOMAIN_ID
/// from the environment) work as for the other nodes.
#[derive(Parser, Debug)]
#[command(name = "bag_play", version)]
struct Options {
    /// Bag folder or .mcap file.
    bag: PathBuf,
    /// Playback speed factor.
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// Skip this much of the bag's start, s.
    #[arg(long, default_value_t = 0.0)]
    start_offset: f64,
    /// Play again from the start after the end, until stopped.
    #[arg(long = "loop")]
    repeat: bool,
    /// Only these topics (absolute or relative names); default all the bag holds.
    #[arg(long, num_args = 1..)]
    topics: Vec<String>,
    /// Publish /clock (rosgraph_msgs/msg/Clock) with each message's log time; the bag's own
    /// /clock is then not replayed.
    #[arg(long)]
    clock: bool,
    /// Before playing, wait until every publisher has a matched subscriber (at most this
    /// long, s; 0 = do not wait), as samples written before discovery are lost.
    #[arg(long, default_value_t = 0.0)]
    wait_for_subscribers_s: f64,
    /// Wait this long before playing, s.
    #[arg(long, default_value_t = 0.0)]
    delay: f64,
    /// Lockstep, as plant_sim drives the controller: ignore the recorded timing, and before
    /// each `state` wait until `voltage_command` has answered the previous one (its stamp),
    /// so that a controller sees the inputs exactly as in the recorded run whatever the load.
    #[arg(long)]
    lockstep: bool,
    /// Lockstep: longest wait for one answer, s.
    #[arg(long, default_value_t = 10.0)]
    answer_timeout_s: f64,
}

/// Lockstep playback: the newest command stamp heard and the state stamp awaiting an answer.
struct Lockstep {
    answers: rosnode::Subscription<VoltageCommand>,
    newest_answer_ns: Option<i64>,
    awaited_ns: Option<i64>,
    timeout: Duration,
}

impl Lockstep {
    /// Waits until the awaited state has been answered; an error after the timeout.
    fn wait(&mut self, stop: &rosnode::StopFlag) -> Result<(), String> {
        let Some(awaited) = self.awaited_ns else {
            return Ok(());
        };
        let deadline = Instant::now() + self.timeout;
        while self.newest_answer_ns.is_none_or(|t| t < awaited) {
            if stop.is_set() {
                return Err("stopped".into());
            }
            if Instant::now() >= deadline {
                return Err(format!(
                    "lockstep: no voltage_command answered the state stamped {awaited} ns within {:?}",
                    self.timeout
                ));
            }
            match rosnode::receive(&self.answers, Duration::from_millis(5)) {
                Ok(Some(command)) => {
                    let stamp = command.header.stamp.as_nanos();
                    self.newest_answer_ns =
                        Some(self.newest_answer_ns.map_or(stamp, |t| t.max(stamp)));
                }
                Ok(None) => {}
                Err(e) => rosnode::errln!("bag_play: undecodable voltage_command: {e:?}"),
            }
        }
        Ok(())
    }
}

struct Channel {
    publisher: Option<Box<dyn RawPublisher>>,
}

fn run() -> Result<(), String> {
    let (own_args, ros_args) = RosArgs::from_env().map_err(|e| e.to_string())?;
    let options = match Options::try_parse_from(&own_args) {
        Ok(options) => options,
        Err(e) => {
            let _ = e.print();
            std::process::exit(if e.use_stderr() { 2 } else { 0 });
        }
    };
    if !(options.rate.is_finite() && options.rate > 0.0) {
        return Err(format!("--rate {}: must be positive", options.rate));
    }
    if !(options.start_offset.is_finite() && options.start_offset >= 0.0) {
        return Err(format!(
            "--start-offset {}: must be zero or positive",
            options.start_offset
        ));
    }
    let stop = rosnode::stop_flag().map_err(|e| format!("signal handlers: {e}"))?;
    let bag = Bag::open(&options.bag).map_err(|e| e.to_string())?;
    let contents = bag.contents().map_err(|e| e.to_string())?;
    let mut node = RosNode::new(
        NodeSetup::from_env("bag_play").map_err(|e| e.to_string())?,
        &ros_args,
    )
    .map_err(|e| e.to_string())?;
    let selection = Selection::new(options.topics.clone(), "")?;
    let mut channels = Vec::new();
    for topic in &contents.topics {
        let skip_own_clock = options.clock && topic.name.trim_start_matches('/') == topics::CLOCK;
        if !selection.selects(&topic.name) || skip_own_clock || topic.message_encoding != "cdr" {
            channels.push(Channel { publisher: None });
            continue;
        }
        let offered = topic.qos_text.as_deref().and_then(rosbag::qos::parse);
        let qos = player_qos(&topic.name, offered.as_deref());
        match advertise(&mut node, &topic.type_name, &topic.name, qos) {
            Ok(publisher) => channels.push(Channel {
                publisher: Some(publisher),
            }),
            Err(e) => {
                node.log(LogLevel::Warn, &format!("not playing {}: {e}", topic.name));
                channels.push(Channel { publisher: None });
            }
        }
    }
    let clock = if options.clock {
        Some(
            node.publisher::<Clock>(topics::CLOCK, qos::clock_publisher())
                .map_err(|e| e.to_string())?,
        )
    } else {
        None
    };
    let mut lockstep = if options.lockstep {
        Some(Lockstep {
            answers: node
                .subscription::<VoltageCommand>(topics::VOLTAGE_COMMAND, qos::reliable())
                .map_err(|e| e.to_string())?,
            newest_answer_ns: None,
            awaited_ns: None,
            timeout: Duration::from_secs_f64(options.answer_timeout_s.max(0.001)),
        })
    } else {
        None
    };
    let playing = channels.iter().filter(|c| c.publisher.is_some()).count();
    if playing == 0 && clock.is_none() {
        return Err("nothing to play: no selected topic of a known type in the bag".into());
    }
    let plays_clock = clock.is_some()
        || contents
            .topics
            .iter()
            .zip(&channels)
            .any(|(topic, channel)| {
                channel.publisher.is_some() && topic.name.trim_start_matches('/') == topics::CLOCK
            });
    // ros2-client counts matched subscriptions in its spinner, which also claims `/clock`
    // (typed builtin_interfaces/Time) in this participant: only run it when no clock is played.
    let mut _spinner = None;
    if options.wait_for_subscribers_s > 0.0 && plays_clock {
        node.log(
            LogLevel::Warn,
            "--wait-for-subscribers-s is ignored while /clock is played; use --delay",
        );
    } else if options.wait_for_subscribers_s > 0.0 {
        _spinner = Some(node.spawn_spinner().map_err(|e| e.to_string())?);
        wait_for_subscribers(
            &mut node,
            &channels,
            Duration::from_secs_f64(options.wait_for_subscribers_s),
        );
    }
    std::thread::sleep(Duration::from_secs_f64(options.delay.max(0.0)));
    let first_ns = contents.log_time_range.map_or(0, |(first, _)| first);
    let start_offset = Duration::from_secs_f64(options.start_offset);
    let mut published: u64 = 0;
    let mut failures: u64 = 0;
    loop {
        let started = Instant::now();
        let mut last_clock: Option<u64> = None;
        let result = bag.read(|topic, message| {
            if stop.is_set() {
                return Err("stopped".into());
            }
            let Some(publisher) = channels.get(topic.index).and_then(|c| c.publisher.as_ref())
            else {
                return Ok(());
            };
            let Some(due) = due_after(message.log_time, first_ns, start_offset, options.rate)
            else {
                return Ok(());
            };
            if let Some(lockstep) = &mut lockstep {
                if topic.type_name == StateEstimate::TYPE_NAME {
                    lockstep.wait(&stop)?;
                    lockstep.awaited_ns = cdr::decode::<StateEstimate>(message.data)
                        .ok()
                        .map(|state| state.header.stamp.as_nanos());
                }
            } else {
                while let Some(wait) = due.checked_sub(started.elapsed()) {
                    if stop.is_set() {
                        return Err("stopped".into());
                    }
                    std::thread::sleep(wait.min(Duration::from_millis(50)));
                }
            }
            if let Some(clock) = &clock
                && last_clock != Some(message.log_time)
            {
                last_clock = Some(message.log_time);
                let time = i64::try_from(message.log_time)
                    .ok()
                    .and_then(Time::from_nanos)
                    .unwrap_or_default();
                if clock.publish(Clock { clock: time }).is_err() {
                    failures += 1;
                }
            }
            match publisher.publish_raw(message.data) {
                Ok(()) => published += 1,
                Err(e) => {
                    failures += 1;
                    if failures <= 10 {
                        rosnode::errln!("bag_play: {}: {e}", topic.name);
                    }
                }
            }
            Ok(())
        });
        let result = result
            .map_err(|e| e.to_string())
            .and_then(|_| match &mut lockstep {
                Some(lockstep) => lockstep.wait(&stop),
                None => Ok(()),
            });
        match result {
            Ok(()) => {}
            Err(_) if stop.is_set() => break,
            Err(e) => return Err(e),
        }
        if !options.repeat || stop.is_set() {
            break;
        }
    }
    std::thread::sleep(LINGER);
    node.log(
        LogLevel::Info,
        &format!("published {published} messages ({failures} failed)"),
    );
    rosnode::outln!("bag_play: published {published} messages");
    Ok(())
}

/// Waits until every publisher has a matched subscription (or `timeout` passes): a fresh
/// publisher's samples reach only the readers it has already matched.
fn wait_for_subscribers(node: &mut RosNode, channels: &[Channel], timeout: Duration) {
    let deadline = Instant::now() + timeout;
    loop {
        let unmatched: usize = channels
            .iter()
            .filter_map(|c| c.publisher.as_ref())
            .filter(|p| p.matched_subscriptions(node.inner()) == 0)
            .count();
        if unmatched == 0 {
            return;
        }
        if Instant::now() >= deadline {
            node.log(
                LogLevel::Warn,
                &format!("{unmatched} topics still have no subscriber; playing anyway"),
            );
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            rosnode::errln!("bag_play: {message}");
            ExitCode::FAILURE
        }
    }
}

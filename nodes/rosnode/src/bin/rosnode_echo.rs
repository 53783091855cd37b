//! Subscribes to one message type, prints each sample as a JSON line and republishes it
//! (interop tests: a peer sends on `input` and checks what comes back on `output`).

use balancebot_msgs::RosMessage;
use balancebot_msgs::rosgraph_msgs::Clock;
use balancebot_msgs::sensor_msgs::{Imu, JointState};
use balancebot_msgs::*;
use clap::{Parser, ValueEnum};
use rosnode::{LogLevel, RosNode, qos};
use serde::Serialize;
use std::io::Write;
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Clone, Copy, ValueEnum)]
enum MessageType {
    Imu,
    JointState,
    Clock,
    StateEstimate,
    VoltageCommand,
    AppliedDisturbance,
    ControllerStatus,
}

#[derive(Clone, Copy, ValueEnum)]
enum Profile {
    SensorData,
    Reliable,
}

#[derive(Parser)]
struct Options {
    /// Message type to echo.
    #[arg(long = "type", value_enum)]
    message_type: MessageType,
    /// Topic to read.
    #[arg(long, default_value = "ping")]
    input: String,
    /// Topic to republish on (none: only print).
    #[arg(long)]
    output: Option<String>,
    /// QoS of both topics.
    #[arg(long, value_enum, default_value = "reliable")]
    qos: Profile,
    /// Exit after this many samples (0: never).
    #[arg(long, default_value_t = 0)]
    count: u64,
    /// Give up (exit status 2) after this many seconds without reaching --count.
    #[arg(long, default_value_t = 60.0)]
    timeout: f64,
}

fn echo<M: RosMessage + Serialize + Clone + std::fmt::Debug + 'static>(
    node: &mut RosNode,
    options: &Options,
) -> Result<bool, String> {
    let profile = match options.qos {
        Profile::SensorData => qos::sensor_data(),
        Profile::Reliable => qos::reliable(),
    };
    let subscription = node
        .subscription::<M>(&options.input, profile.clone())
        .map_err(|e| e.to_string())?;
    let publisher = match &options.output {
        Some(topic) => Some(
            node.publisher::<M>(topic, profile)
                .map_err(|e| e.to_string())?,
        ),
        None => None,
    };
    eprintln!(
        "echo ready: {} on {}",
        M::TYPE_NAME,
        node.resolve(&options.input).unwrap_or_default()
    );
    let deadline = Instant::now() + Duration::from_secs_f64(options.timeout.clamp(0.0, 1e6));
    let mut received = 0;
    let stdout = std::io::stdout();
    while options.count == 0 || received < options.count {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(false);
        }
        match rosnode::receive(&subscription, left.min(Duration::from_millis(100))) {
            Ok(Some(message)) => {
                received += 1;
                let line = serde_json::to_string(&message).map_err(|e| e.to_string())?;
                let mut out = stdout.lock();
                writeln!(out, "{line}")
                    .and_then(|()| out.flush())
                    .map_err(|e| e.to_string())?;
                if let Some(publisher) = &publisher
                    && let Err(e) = publisher.publish(message)
                {
                    node.log(LogLevel::Warn, &format!("republish failed: {e:?}"));
                }
            }
            Ok(None) => {}
            Err(e) => node.log(
                LogLevel::Warn,
                &format!("dropped a malformed sample: {e:?}"),
            ),
        }
    }
    // Reliable delivery of the last echo needs the writer alive a little longer.
    std::thread::sleep(Duration::from_millis(500));
    Ok(true)
}

fn run() -> Result<bool, String> {
    let (mut node, own_args) = RosNode::from_env("echo").map_err(|e| e.to_string())?;
    let options = Options::try_parse_from(own_args).map_err(|e| e.to_string())?;
    let _spinner = node.spawn_spinner().map_err(|e| e.to_string())?;
    match options.message_type {
        MessageType::Imu => echo::<Imu>(&mut node, &options),
        MessageType::JointState => echo::<JointState>(&mut node, &options),
        MessageType::Clock => echo::<Clock>(&mut node, &options),
        MessageType::StateEstimate => echo::<StateEstimate>(&mut node, &options),
        MessageType::VoltageCommand => echo::<VoltageCommand>(&mut node, &options),
        MessageType::AppliedDisturbance => echo::<AppliedDisturbance>(&mut node, &options),
        MessageType::ControllerStatus => echo::<ControllerStatus>(&mut node, &options),
    }
}

fn main() -> ExitCode {
    match run() {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => {
            eprintln!("rosnode_echo: timed out");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("rosnode_echo: {e}");
            ExitCode::FAILURE
        }
    }
}

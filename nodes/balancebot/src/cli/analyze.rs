//! `balancebot analyze`: response metrics from bags, ours or `ros2 bag record`'s.

use super::Error;
use crate::analyze::{self, AnalyzeOptions, SignalKind, SignalSpec, TimeSource};
use crate::report;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Bag folders or .mcap files.
    #[arg(required = true, value_name = "BAG")]
    bags: Vec<PathBuf>,
    /// Tilt signal as TOPIC:FIELD; `pitch` takes the pitch of an Imu's orientation
    /// (e.g. `/imu:pitch`). Default `/state:tilt`; a bag without /state but with exactly
    /// one sensor_msgs/msg/Imu topic (a robot's `ros2 bag record`) gets that IMU's pitch.
    #[arg(long, value_name = "TOPIC:FIELD")]
    theta: Option<String>,
    /// Position signal as TOPIC:FIELD.
    #[arg(long, default_value = "/state:position", value_name = "TOPIC:FIELD")]
    x: String,
    /// Voltage signal as TOPIC:FIELD.
    #[arg(
        long,
        default_value = "/voltage_command:voltage",
        value_name = "TOPIC:FIELD"
    )]
    voltage: String,
    /// Sample times: the message header stamp, or the bag's log time.
    #[arg(long, value_enum, default_value = "header")]
    time: TimeSource,
    /// Disturbance onset, s after the first sample (default: the bag's provenance, else 0).
    #[arg(long, allow_negative_numbers = true)]
    t0: Option<f64>,
    /// Voltage limit for the saturation metrics, V.
    #[arg(long)]
    voltage_limit: Option<f64>,
    /// Output format of the metric table.
    #[arg(long, value_enum, default_value = "markdown")]
    format: report::Format,
}

pub fn run(args: Args) -> Result<(), Error> {
    let options = AnalyzeOptions {
        imu_fallback: args.theta.is_none(),
        signals: vec![
            SignalSpec::parse(
                "theta",
                "rad",
                SignalKind::Response,
                args.theta.as_deref().unwrap_or("/state:tilt"),
            )?,
            SignalSpec::parse("x", "m", SignalKind::Response, &args.x)?,
            SignalSpec::parse("voltage", "V", SignalKind::Voltage, &args.voltage)?,
        ],
        time: args.time,
        t0_s: args.t0,
        voltage_limit_v: args.voltage_limit,
    };
    let mut results = Vec::new();
    for path in &args.bags {
        results.extend(analyze::analyze_bag(path, &options)?);
    }
    print!("{}", analyze::render(&results, args.format)?);
    Ok(())
}

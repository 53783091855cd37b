//! Publishes `sensor_msgs/msg/Imu` on `imu` with predictable values (interop and smoke tests).

use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::geometry_msgs::{Quaternion, Vector3};
use balancebot_msgs::sensor_msgs::Imu;
use balancebot_msgs::std_msgs::Header;
use clap::Parser;
use rosnode::{LogLevel, RosNode, qos};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Publishes sample `n` with stamp `n` s, pitch `tilt` rad, pitch rate `n` rad/s and gravity.
#[derive(Parser)]
struct Options {
    /// Topic to publish on.
    #[arg(long, default_value = "imu")]
    topic: String,
    /// Samples per second.
    #[arg(long, default_value_t = 20.0)]
    rate: f64,
    /// Samples to publish (0: until killed).
    #[arg(long, default_value_t = 0)]
    count: u64,
    /// Tilt the orientation reports (rad, REP-103 pitch).
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    tilt: f64,
}

fn sample(n: u64, tilt: f64) -> Imu {
    Imu {
        header: Header::new(
            Time {
                sec: i32::try_from(n).unwrap_or(i32::MAX),
                nanosec: 0,
            },
            "imu_link",
        ),
        orientation: Quaternion::from_pitch(tilt),
        orientation_covariance: [0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.01],
        angular_velocity: Vector3 {
            x: 0.0,
            y: n as f64,
            z: 0.0,
        },
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: Vector3 {
            x: 0.0,
            y: 0.0,
            z: 9.81,
        },
        linear_acceleration_covariance: balancebot_msgs::sensor_msgs::COVARIANCE_NOT_PROVIDED,
    }
}

fn run() -> Result<(), String> {
    let (mut node, own_args) = RosNode::from_env("imu_publisher").map_err(|e| e.to_string())?;
    let options = Options::try_parse_from(own_args).map_err(|e| e.to_string())?;
    if !(options.rate.is_finite() && options.rate > 0.0) {
        return Err(format!("--rate {}: must be > 0", options.rate));
    }
    let publisher = node
        .publisher::<Imu>(&options.topic, qos::sensor_data())
        .map_err(|e| e.to_string())?;
    let _spinner = node.spawn_spinner().map_err(|e| e.to_string())?;
    node.log(
        LogLevel::Info,
        &format!(
            "publishing on {}",
            node.resolve(&options.topic).unwrap_or_default()
        ),
    );
    let period = Duration::from_secs_f64(1.0 / options.rate);
    let mut next = Instant::now();
    let mut n = 0;
    while options.count == 0 || n < options.count {
        n += 1;
        if let Err(e) = publisher.publish(sample(n, options.tilt)) {
            node.log(LogLevel::Warn, &format!("publish {n} failed: {e:?}"));
        }
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rosnode_imu_publisher: {e}");
            ExitCode::FAILURE
        }
    }
}

//! Sends `StateEstimate` pings on `ping`, waits for each to come back on `pong` (from
//! `rosnode_echo`) and prints the round-trip times as one JSON object.

use balancebot_msgs::StateEstimate;
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::std_msgs::Header;
use clap::Parser;
use rosnode::{RosNode, qos};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Parser)]
struct Options {
    #[arg(long, default_value_t = 10)]
    count: u32,
    /// Overall limit (s); discovery is part of it.
    #[arg(long, default_value_t = 30.0)]
    timeout: f64,
}

fn run() -> Result<bool, String> {
    let (mut node, own_args) = RosNode::from_env("ping").map_err(|e| e.to_string())?;
    let options = Options::try_parse_from(own_args).map_err(|e| e.to_string())?;
    let publisher = node
        .publisher::<StateEstimate>("ping", qos::reliable())
        .map_err(|e| e.to_string())?;
    let subscription = node
        .subscription::<StateEstimate>("pong", qos::reliable())
        .map_err(|e| e.to_string())?;
    let started = Instant::now();
    let deadline = started + Duration::from_secs_f64(options.timeout.clamp(0.0, 1e6));
    let mut first_answer = None;
    let mut round_trips = Vec::new();
    for n in 1..=options.count {
        let ping = StateEstimate {
            header: Header::new(
                Time {
                    sec: n as i32,
                    nanosec: 0,
                },
                "ping",
            ),
            position: f64::from(n),
            velocity: -f64::from(n),
            tilt: 0.01 * f64::from(n),
            tilt_rate: 0.5,
        };
        // Resent until answered: the first ones go out before discovery has matched anybody.
        'answered: loop {
            let sent = Instant::now();
            if sent >= deadline {
                return Ok(false);
            }
            publisher
                .publish(ping.clone())
                .map_err(|e| format!("publish: {e:?}"))?;
            while sent.elapsed() < Duration::from_millis(250) {
                match rosnode::receive(&subscription, Duration::from_millis(250)) {
                    Ok(Some(pong)) if pong == ping => {
                        round_trips.push(sent.elapsed().as_secs_f64());
                        first_answer.get_or_insert(started.elapsed().as_secs_f64());
                        break 'answered;
                    }
                    Ok(_) => {}
                    Err(e) => eprintln!("malformed pong: {e:?}"),
                }
            }
        }
    }
    let mut sorted = round_trips.clone();
    sorted.sort_by(f64::total_cmp);
    let report = serde_json::json!({
        "count": round_trips.len(),
        "first_answer_after_s": first_answer,
        "round_trip_median_s": sorted.get(sorted.len() / 2),
        "round_trip_max_s": sorted.last(),
    });
    println!("{report}");
    Ok(true)
}

fn main() -> ExitCode {
    match run() {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => {
            eprintln!("rosnode_ping: no answer before the timeout");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("rosnode_ping: {e}");
            ExitCode::FAILURE
        }
    }
}

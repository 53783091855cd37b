//! Two real processes over loopback: a ping/echo round trip and an IMU sample, each with a
//! timeout so that a discovery failure fails the test instead of hanging it.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// A domain of its own per test, away from 0 (other tests and engineers on this machine).
fn domain(offset: u32) -> String {
    (100 + (std::process::id() * 2 + offset) % 120).to_string()
}

fn spawn(binary: &str, domain: &str, args: &[&str]) -> KillOnDrop {
    let child = Command::new(binary)
        .args(args)
        .env("ROS_DOMAIN_ID", domain)
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {binary}: {e}"));
    KillOnDrop(child)
}

struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The first stdout line of `child`, or `None` after `timeout`.
fn first_line(child: &mut KillOnDrop, timeout: Duration) -> Option<String> {
    let stdout = child.0.stdout.take()?;
    let (send, receive) = mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = BufReader::new(stdout).read_line(&mut line);
        let _ = send.send(line);
    });
    receive.recv_timeout(timeout).ok().filter(|l| !l.is_empty())
}

#[test]
fn ping_pong_round_trips_between_two_processes() {
    let domain = domain(0);
    let _echo = spawn(
        env!("CARGO_BIN_EXE_rosnode_echo"),
        &domain,
        &[
            "--type",
            "state-estimate",
            "--input",
            "ping",
            "--output",
            "pong",
            "--timeout",
            "60",
        ],
    );
    let mut ping = spawn(
        env!("CARGO_BIN_EXE_rosnode_ping"),
        &domain,
        &["--count", "20", "--timeout", "40"],
    );
    let report = first_line(&mut ping, Duration::from_secs(50)).expect("no answer from ping");
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert_eq!(report["count"], 20, "{report}");
    let first = report["first_answer_after_s"].as_f64().unwrap();
    eprintln!("ping/echo: {report}");
    assert!(first < 20.0, "discovery took {first} s");
}

#[test]
fn imu_sample_reaches_a_subscriber_in_another_process() {
    let domain = domain(1);
    let mut echo = spawn(
        env!("CARGO_BIN_EXE_rosnode_echo"),
        &domain,
        &[
            "--type",
            "imu",
            "--input",
            "imu",
            "--qos",
            "sensor-data",
            "--count",
            "1",
            "--timeout",
            "40",
            "--ros-args",
            "-r",
            "__node:=imu_listener",
        ],
    );
    let _publisher = spawn(
        env!("CARGO_BIN_EXE_rosnode_imu_publisher"),
        &domain,
        &[
            "--rate",
            "20",
            "--tilt",
            "0.2",
            "--ros-args",
            "-r",
            "__ns:=/robot",
            "-r",
            "imu:=/imu",
        ],
    );
    let line = first_line(&mut echo, Duration::from_secs(45)).expect("no IMU sample arrived");
    let imu: serde_json::Value = serde_json::from_str(&line).unwrap();
    assert_eq!(imu["header"]["frame_id"], "imu_link");
    let y = imu["orientation"]["y"].as_f64().unwrap();
    assert!((y - (0.1f64).sin()).abs() < 1e-12, "{imu}");
    assert_eq!(imu["linear_acceleration"]["z"], 9.81);
    assert_eq!(imu["linear_acceleration_covariance"][0], -1.0);
}

//! The node set over real DDS (loopback): `balancebot run --time lockstep` starts plant_sim,
//! controller and disturbance as separate processes; their trajectory must equal the in-process
//! runner's (`balancebot sim`) to 1e-9 for every controller — the DDS shell adds no error — and
//! a second identical run must be bit-identical.
//!
//! Needs the release binaries: `cargo build --release --workspace --bins` (tests/run.sh does it
//! first). `BALANCEBOT_BIN_DIR` overrides where they are looked for.

use balancebot_e2e::bin_dir;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A DDS domain per test (tests in this file run in parallel; each gets its own 0..=9 slot,
/// offset by the process id so concurrent test processes are unlikely to collide either).
fn domain(slot: u32) -> String {
    (100 + (std::process::id() % 10) * 10 + slot).to_string()
}

fn balancebot(args: &[&str], slot: u32) -> Output {
    let binary = bin_dir().join("balancebot");
    for node in ["balancebot", "plant_sim", "controller", "disturbance"] {
        assert!(
            bin_dir().join(node).exists(),
            "{} missing: run `cargo build --release --workspace --bins` first",
            bin_dir().join(node).display()
        );
    }
    Command::new(binary)
        .args(args)
        // all DDS traffic of the test stays on loopback, discovery included
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("ROS_DOMAIN_ID", domain(slot))
        .output()
        .expect("balancebot starts")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("balancebot-e2e-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn rows(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

fn run_over_dds(strategy: &str, model: &str, dir: &Path, tag: &str, slot: u32) -> PathBuf {
    let csv = dir.join(format!("dds-{model}-{strategy}-{tag}.csv"));
    let run_dir = dir.join(format!("run-{model}-{strategy}-{tag}"));
    let out = balancebot(
        &[
            "run",
            "--controller",
            strategy,
            "--plant",
            model,
            "--time",
            "lockstep",
            "--scenario",
            "paper-impulse",
            "--param",
            "balancebot.duration_s:=3",
            "--run-dir",
            run_dir.to_str().unwrap(),
            "--output-csv",
            csv.to_str().unwrap(),
            "--discovery-timeout-s",
            "60",
        ],
        slot,
    );
    assert!(
        out.status.success(),
        "balancebot run --controller {strategy} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    csv
}

fn check_against_in_process(model: &str, repeat: bool, slot: u32) {
    let dir = scratch(&format!("lockstep-{model}"));
    for strategy in ["pd", "lqr", "smc", "flc"] {
        let in_process = dir.join(format!("sim-{strategy}.csv"));
        let out = balancebot(
            &[
                "sim",
                "--controller",
                strategy,
                "--plant",
                model,
                "--scenario",
                "paper-impulse",
                "--param",
                "balancebot.duration_s:=3",
                "--output-csv",
                in_process.to_str().unwrap(),
            ],
            slot,
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let first = run_over_dds(strategy, model, &dir, "a", slot);
        let (expected, got) = (rows(&in_process), rows(&first));
        assert_eq!(expected.len(), 3001, "{strategy}: 3 s at 1 kHz");
        assert_eq!(got.len(), expected.len(), "{strategy}: rows over DDS");
        let mut worst = 0.0f64;
        for (e, g) in expected.iter().zip(&got) {
            for (a, b) in e.iter().zip(g) {
                worst = worst.max((a - b).abs());
            }
        }
        assert!(
            worst <= 1e-9,
            "{strategy}: DDS run differs from the in-process run by {worst:e}"
        );
        // the push really happened: the run is not a trivial zero trajectory
        let peak = got.iter().map(|r| r[3].abs()).fold(0.0, f64::max);
        assert!(peak > 1e-4, "{strategy}: peak tilt {peak}");
        if repeat {
            let second = run_over_dds(strategy, model, &dir, "b", slot);
            assert_eq!(
                std::fs::read(&first).unwrap(),
                std::fs::read(&second).unwrap(),
                "{strategy}: two identical DDS runs differ"
            );
        }
    }
}

#[test]
fn lockstep_over_dds_equals_the_in_process_runner_and_repeats_bit_identically() {
    check_against_in_process("nonlinear", true, 1);
}

/// The paper preset differs from the nodes' built-in defaults in keys it does not set (e.g. no
/// position loops): the nodes must run exactly the configuration the launcher hands them.
#[test]
fn lockstep_over_dds_equals_the_in_process_runner_on_the_paper_plant() {
    check_against_in_process("paper-linear", false, 2);
}

#[test]
fn launcher_whose_nodes_find_no_peers_says_so_and_fails() {
    let dir = scratch("no-peers");
    let out = Command::new(bin_dir().join("balancebot"))
        .args([
            "run",
            "--controller",
            "lqr",
            "--discovery-timeout-s",
            "3",
            "--run-dir",
            dir.join("run").to_str().unwrap(),
        ])
        // OFF: every participant stays to itself, so nobody is ever discovered
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
        .env("ROS_DOMAIN_ID", domain(3))
        .output()
        .expect("balancebot starts");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("found no peers within 3 s"), "{stderr}");
    assert!(
        stderr.contains("ROS_AUTOMATIC_DISCOVERY_RANGE=OFF"),
        "{stderr}"
    );
}

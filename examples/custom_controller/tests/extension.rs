//! The sixth controller, written in this crate's one file and registered in its two `main`s,
//! runs in `sim`, in `compare` beside the built-in five, and as the controller node over DDS
//! (lockstep, equal to `sim` byte for byte); the tutorial shows this crate's code as it is.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn balancebot_pp(args: &[&str], domain: Option<u16>) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_balancebot-pp"));
    command.args(args);
    if let Some(domain) = domain {
        command
            .env("ROS_DOMAIN_ID", domain.to_string())
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST");
    }
    let out = command.output().expect("balancebot-pp starts");
    assert!(
        out.status.success(),
        "balancebot-pp {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("custom-controller-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn the_new_controller_balances_in_sim() {
    let out = balancebot_pp(
        &["sim", "--controller", "pole-placement", "--format", "json"],
        None,
    );
    let runs: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let run = &runs[0];
    assert_eq!(run["controller"], "pole-placement");
    let theta = &run["signals"]["theta"]["metrics"];
    assert!(
        theta["peak_deviation"].as_f64().unwrap().abs() < 0.05,
        "{theta}"
    );
    assert!(theta["settling_time_s"].as_f64().is_some(), "{theta}");
}

#[test]
fn compare_runs_it_beside_the_built_in_five_without_paper_values() {
    let dir = scratch("compare");
    let out = dir.join("report");
    balancebot_pp(
        &[
            "compare",
            "--in-process",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    );
    let csv = std::fs::read_to_string(out.join("table4_x.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(
        header[2..].iter().step_by(2).copied().collect::<Vec<_>>(),
        ["pd", "lqr", "smc", "flc", "mpc", "pole-placement"]
    );
    let settling = csv
        .lines()
        .find(|l| l.starts_with("settling_time,"))
        .unwrap();
    let cells: Vec<&str> = settling.split(',').collect();
    assert!(cells[12].parse::<f64>().is_ok(), "{settling}");
    assert_eq!(cells[13], "", "the paper has no value for it: {settling}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("| metric | PD | LQR | SMC | FLC | MPC | PP |"),
        "{report}"
    );
    assert!(out.join("trajectory-pole-placement.csv").is_file());
}

#[test]
fn the_controller_node_serves_it_over_dds_equal_to_sim() {
    let dir = scratch("dds");
    let domain = (100 + (std::process::id() * 13 + 7) % 120) as u16;
    let dds_csv = dir.join("dds.csv");
    let sim_csv = dir.join("sim.csv");
    let run_dir = dir.join("run");
    balancebot_pp(
        &[
            "run",
            "--controller",
            "pole-placement",
            "--controller-node",
            env!("CARGO_BIN_EXE_controller-pp"),
            "--time",
            "lockstep",
            "-p",
            "balancebot.duration_s:=2",
            "--run-dir",
            run_dir.to_str().unwrap(),
            "--no-record",
            "--output-csv",
            dds_csv.to_str().unwrap(),
            "--discovery-timeout-s",
            "60",
        ],
        Some(domain),
    );
    balancebot_pp(
        &[
            "sim",
            "--controller",
            "pole-placement",
            "-p",
            "balancebot.duration_s:=2",
            "--output-csv",
            sim_csv.to_str().unwrap(),
        ],
        None,
    );
    let dds = std::fs::read_to_string(&dds_csv).unwrap();
    let sim = std::fs::read_to_string(&sim_csv).unwrap();
    assert_eq!(dds.lines().count(), 2002);
    assert!(dds == sim, "lockstep over DDS differs from sim");
    let log = std::fs::read_to_string(run_dir.join("controller.log")).unwrap();
    assert!(log.contains("strategy pole-placement"), "{log}");
}

#[test]
fn the_node_lists_it_in_its_help() {
    let out = Command::new(env!("CARGO_BIN_EXE_controller-pp"))
        .arg("--help")
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(
        help.contains("pole-placement  state feedback placing"),
        "{help}"
    );
}

/// Every code block of docs/adding-a-controller.md stands verbatim in this crate's sources, so
/// the tutorial cannot drift from the code that CI builds and runs.
#[test]
fn the_tutorial_shows_this_crates_code() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tutorial = std::fs::read_to_string(root.join("../../docs/adding-a-controller.md")).unwrap();
    let sources: String = [
        "src/pole_placement.rs",
        "src/lib.rs",
        "src/bin/balancebot-pp.rs",
        "src/bin/controller-pp.rs",
        "Cargo.toml",
    ]
    .iter()
    .map(|f| std::fs::read_to_string(root.join(f)).unwrap())
    .collect();
    let mut blocks = 0;
    for block in tutorial
        .split("```rust\n")
        .skip(1)
        .chain(tutorial.split("```toml\n").skip(1))
    {
        let code = block.split("```").next().unwrap();
        for chunk in code.split("// …\n") {
            assert!(
                sources.contains(chunk.trim_end_matches('\n')),
                "not in the sources:\n{chunk}"
            );
        }
        blocks += 1;
    }
    assert!(blocks >= 4, "{blocks} code blocks");
}

//! Values that make no physical or numerical sense are refused by the `balancebot` binary in
//! one line naming the key, the value and the allowed range (issue 15's table, each row run
//! as a user ran it), and the run limits of `setup` (MAX_DURATION_S, MAX_CONTROL_PERIODS,
//! MAX_INTEGRATION_STEPS) hold for parameter files, overrides and `sim --input-csv` tables.

use std::path::PathBuf;
use std::process::{Command, Output};

fn balancebot(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_balancebot"))
        .args(args)
        .output()
        .expect("balancebot starts")
}

/// Runs a failing command and returns its single stderr line.
fn one_line_error(args: &[&str]) -> String {
    let out = balancebot(args);
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
    assert_eq!(
        stderr.lines().count(),
        1,
        "{args:?}: one line, got:\n{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr.trim_end().to_string()
}

fn sim_with(param: &str) -> String {
    one_line_error(&["sim", "--controller", "lqr", "-p", param])
}

#[test]
fn a_duration_of_1e9_s_is_refused() {
    // was: `memory allocation of 72000000000072 bytes failed`, exit 134
    assert_eq!(
        sim_with("balancebot.duration_s:=1e9"),
        "balancebot: command line: parameter 'balancebot.duration_s': must be within (0, 1000000] s (got 1000000000)"
    );
}

#[test]
fn a_control_period_of_1e_9_s_is_refused() {
    // was: `memory allocation of 720000000072 bytes failed`, exit 134
    assert_eq!(
        sim_with("controller.control_period_s:=1e-9"),
        "balancebot: command line: parameter 'controller.control_period_s': must be ≥ 1e-6 s, the plant's smallest integration step (got 1e-9)"
    );
}

#[test]
fn a_duration_of_1e5_s_is_the_most_control_periods_at_1_khz() {
    // 10⁵ s at 1 kHz is accepted (its memory is the streaming runner's concern; `model` loads
    // the configuration without running it), one period more is not
    let out = balancebot(&["model", "-p", "balancebot.duration_s:=1e5"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        one_line_error(&["model", "-p", "balancebot.duration_s:=100000.001"]),
        "balancebot: command line: parameter 'balancebot.duration_s': 100000.001 s at controller.control_period_s = 0.001 s is 100000001 control periods; at most 100000000 are run (duration_s within (0, 100000] s at this period)"
    );
    let e = one_line_error(&[
        "model",
        "-p",
        "balancebot.duration_s:=1e5",
        "-p",
        "plant_sim.integration_step_s:=1e-5",
    ]);
    assert!(
        e.contains("'balancebot.duration_s': 100000 s at plant_sim.integration_step_s = 0.00001 s is 10000000000 integration steps; at most 100000000 are run (duration_s within (0, 1000] s at this step)"),
        "{e}"
    );
}

#[test]
fn a_zero_voltage_limit_is_refused_when_the_motor_has_one() {
    // was: accepted, silently (0 means "no limit" to the controller, but this plant clips at 12 V)
    assert_eq!(
        sim_with("controller.voltage_limit_v:=0"),
        "balancebot: command line: parameter 'controller.voltage_limit_v': must be within (0, 12] V, the motor's limit (plant_sim.voltage_limit_v with voltage_saturation on; 0 would mean no limit) (got 0)"
    );
    let e = sim_with("controller.voltage_limit_v:=24");
    assert!(
        e.contains("must be within (0, 12] V") && e.contains("(got 24)"),
        "{e}"
    );
    // the paper's plant has no motor limit, and its preset no controller limit: still allowed
    let out = balancebot(&[
        "sim",
        "--controller",
        "lqr",
        "--plant",
        "paper-linear",
        "-p",
        "balancebot.duration_s:=0.5",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn an_initial_tilt_of_1e308_is_refused() {
    // was: accepted
    assert_eq!(
        sim_with("plant_sim.initial_state.tilt_rad:=1e308"),
        "balancebot: command line: parameter 'plant_sim.initial_state.tilt_rad': must be within (−π, π] = (-3.141592653589793, 3.141592653589793] (got 1e308)"
    );
}

#[test]
fn the_same_limits_hold_in_parameter_files() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("long.yaml");
    std::fs::write(
        &file,
        "balancebot:\n  ros__parameters:\n    duration_s: 5.0e6\nplant_sim:\n  ros__parameters:\n    robot: {pendulum_mass_kg: 1.0e9}\n",
    )
    .unwrap();
    let file_text = file.to_str().unwrap();
    let e = one_line_error(&["sim", "--params-file", file_text]);
    assert_eq!(
        e,
        format!(
            "balancebot: {file_text}: parameter 'plant_sim.robot.pendulum_mass_kg': must be within [0.001, 1000] (got 1000000000)"
        )
    );
    std::fs::write(
        &file,
        "balancebot:\n  ros__parameters:\n    duration_s: 5.0e6\n",
    )
    .unwrap();
    let e = one_line_error(&["sim", "--params-file", file_text]);
    assert!(
        e.starts_with(&format!("balancebot: {file_text}: parameter 'balancebot.duration_s': must be within (0, 1000000] s")),
        "{e}"
    );
}

#[test]
fn an_input_table_longer_than_a_run_may_be_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let table: PathBuf = dir.path().join("in.csv");
    // two rows, a billion seconds apart: was an RK4 loop of 10¹² steps (a hang)
    std::fs::write(&table, "t,voltage\n0,1\n1e9,0\n").unwrap();
    let e = one_line_error(&[
        "sim",
        "--controller",
        "open-loop",
        "--input-csv",
        table.to_str().unwrap(),
    ]);
    assert_eq!(
        e,
        "balancebot: the input table: `t` spans 1000000000 s; at most 1000000 s are run"
    );
    std::fs::write(&table, "t,voltage\n0,1\n5e5,0\n").unwrap();
    let e = one_line_error(&[
        "sim",
        "--controller",
        "open-loop",
        "--input-csv",
        table.to_str().unwrap(),
    ]);
    assert!(
        e.contains("is 500000000 integration steps") || e.contains("integration steps"),
        "{e}"
    );
}

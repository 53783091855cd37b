//! The robustness lab against `balancebot sim`'s runner (`scenario::execute`), and its commands.
//!
//! - every registered controller, in a batch (four runs across SIMD lanes, controllers
//!   restarted between runs) and through the lab's scalar path, on inputs where both build the
//!   same controller: the scalar path equals `sim` bit for bit, the batch within 1e-12 rad;
//! - a run's record ends at its fall, and its metrics are those of `sim`'s full trajectory cut
//!   there (the one early end), computed by balancebot::metrics;
//! - the commands: 4 shards merged = 1 run byte for byte, SIGINT then --resume = 1 run, a
//!   replayed run equals its record, bad input refused in one line with no results file.

use balancebot::scenario;
use balancebot::setup::{self, Choices};
use controller::Strategy;
use lab::batch::{Outcome, Pool, Prepared, Row, replay, run_batch, run_scalar};
use lab::config::{Configurator, Override};
use lab::engine::prepare;
use plant_sim::trajectory::Trajectory;
use std::path::Path;
use std::process::{Command, Output};

fn nominal() -> Configurator {
    let setup = setup::load(&Choices::default()).expect("built-in configuration");
    Configurator::new(setup.parameters).expect("configurator")
}

fn o(name: &str, value: f64) -> Override {
    let (node, key) = name.split_once('.').unwrap();
    Override {
        node: node.into(),
        key: key.into(),
        value,
    }
}

/// `sim`'s run of `strategy` with the overrides, and its motor limit.
fn sim(strategy: Strategy, overrides: &[Override]) -> (scenario::Run, Option<f64>) {
    let choices = Choices {
        overrides: overrides.iter().map(Override::to_param).collect(),
        ..Choices::default()
    };
    let setup = setup::load(&choices).expect("configuration");
    let run = scenario::execute(&setup, Some(strategy), None).expect("sim run");
    (run, setup.plant.voltage_limit())
}

fn truncated(t: &Trajectory, rows: usize) -> Trajectory {
    Trajectory {
        samples: t.samples[..rows].to_vec(),
    }
}

fn check_rows_exact(label: &str, rows: &[Row], reference: &Trajectory) {
    for (k, (r, s)) in rows.iter().zip(&reference.samples).enumerate() {
        assert_eq!(
            r.time_s.to_bits(),
            s.time_s.to_bits(),
            "{label} row {k} time"
        );
        assert_eq!(r.state, s.state, "{label} row {k} state");
        assert_eq!(
            r.applied_voltage_v.to_bits(),
            s.applied_voltage_v.to_bits(),
            "{label} row {k} voltage"
        );
        assert_eq!(
            r.commanded_voltage_v.to_bits(),
            s.commanded_voltage_v.to_bits(),
            "{label} row {k} command"
        );
    }
}

fn max_tilt_difference(rows: &[Row], reference: &Trajectory) -> f64 {
    rows.iter()
        .zip(&reference.samples)
        .map(|(r, s)| (r.state.tilt_rad - s.state.tilt_rad).abs())
        .fold(0.0, f64::max)
}

/// The lab's outcome against `sim`'s full run: the rows end at the fall, metrics are
/// balancebot::metrics' of the rows up to it.
fn check_outcome(
    label: &str,
    outcome: &Outcome,
    full: &scenario::Run,
    limit: f64,
    voltage_limit: Option<f64>,
) {
    let fall = full
        .trajectory
        .samples
        .iter()
        .position(|s| s.state.tilt_rad.abs() > limit);
    match fall {
        Some(k) => {
            assert_eq!(outcome.rows, k + 1, "{label}: ends at the fall");
            assert!(outcome.fell_at_s.is_some() && !outcome.survived, "{label}");
        }
        None => {
            assert_eq!(
                outcome.rows,
                full.trajectory.samples.len(),
                "{label}: runs to the end"
            );
            assert_eq!(outcome.fell_at_s, None, "{label}");
        }
    }
    let cut = truncated(&full.trajectory, outcome.rows);
    let reference = scenario::measure(&cut, full.disturbance_onset_s, voltage_limit);
    let Some(m) = outcome.metrics else {
        assert!(
            reference.is_err(),
            "{label}: the lab measured nothing, sim did"
        );
        return;
    };
    let r = reference.expect("sim's metrics");
    let pairs = [
        (m.tilt.peak_deviation, r.tilt.peak_deviation),
        (m.tilt.peak_time_s, r.tilt.peak_time_s),
        (m.tilt.settling_band, r.tilt.settling_band),
        (m.tilt.steady_state_error, r.tilt.steady_state_error),
        (m.tilt.upper_limit, r.tilt.upper_limit),
        (m.tilt.lower_limit, r.tilt.lower_limit),
        (m.tilt.overshoot_percent, r.tilt.overshoot_percent),
        (m.tilt.iae, r.tilt.iae),
        (m.tilt.ise, r.tilt.ise),
        (m.tilt.itae, r.tilt.itae),
        (m.position.peak_deviation, r.position.peak_deviation),
        (m.position.iae, r.position.iae),
        (m.position.steady_state_error, r.position.steady_state_error),
        (m.voltage.peak_abs_voltage_v, r.voltage.peak_abs_voltage_v),
        (m.voltage.saturated_time_s, r.voltage.saturated_time_s),
    ];
    for (i, (a, b)) in pairs.iter().enumerate() {
        assert_eq!(
            a.to_bits(),
            b.to_bits(),
            "{label}: metric {i}: {a} against {b}"
        );
    }
    assert_eq!(m.tilt.settling_time_s, r.tilt.settling_time_s, "{label}");
    assert_eq!(m.tilt.rise_time_s, r.tilt.rise_time_s, "{label}");
    assert_eq!(
        m.position.settling_time_s, r.position.settling_time_s,
        "{label}"
    );
    let settled = r.tilt.settling_time_s.is_some();
    assert_eq!(
        outcome.survived,
        fall.is_none() && settled,
        "{label}: survived"
    );
}

#[test]
fn every_controller_in_a_batch_equals_sim() {
    let configurator = nominal();
    let limit = configurator.nominal().controller.safety.fall_tilt_limit_rad;
    let cases: Vec<(&str, Vec<Override>)> = vec![
        ("paper impulse", vec![]),
        (
            "0.3 rad start, no push",
            vec![
                o("plant_sim.initial_state.tilt_rad", 0.3),
                o("disturbance.amplitude", 0.0),
            ],
        ),
        (
            "2 ms delay, a 9.5 V controller limit, 4 N push",
            vec![
                o("plant_sim.input_delay_s", 0.002),
                o("controller.voltage_limit_v", 9.5),
                o("disturbance.amplitude", 4.0),
            ],
        ),
        ("a 30 N push: falls", vec![o("disturbance.amplitude", 30.0)]),
        (
            "a 1 rad start: falls at once",
            vec![o("plant_sim.initial_state.tilt_rad", 0.9)],
        ),
    ];
    let mut worst = 0.0f64;
    for strategy in configurator.nominal().controller.strategies() {
        // the MPC solves a QP every period: its nominal case only
        let cases = if strategy == Strategy::MPC {
            &cases[..1]
        } else {
            &cases[..]
        };
        for (name, overrides) in cases {
            let label = format!("{} / {name}", strategy.name());
            let (full, voltage_limit) = sim(strategy, overrides);
            let run: Prepared = prepare(&configurator, strategy.name(), 0, overrides).unwrap();
            let mut pool = Pool::default();
            let (scalar, rows) = run_scalar(&run, &configurator, &mut pool, true).unwrap();
            check_rows_exact(&label, &rows, &full.trajectory);
            check_outcome(
                &format!("{label} (scalar)"),
                &scalar,
                &full,
                limit,
                voltage_limit,
            );
            let (batched, rows) = replay(&run, &configurator).unwrap();
            assert_eq!(batched.rows, scalar.rows, "{label}");
            let d = max_tilt_difference(&rows, &full.trajectory);
            assert!(d <= 1e-12, "{label}: the batch is {d} rad from sim");
            worst = worst.max(d);
            assert_eq!(batched.survived, scalar.survived, "{label}");
        }
    }
    eprintln!("largest |θ_batch − θ_sim| over every controller and case: {worst:e} rad");
}

#[test]
fn restarted_controllers_in_shared_lanes_equal_fresh_runs() {
    // seven runs, the same controllers reused across lanes and restarted between runs; each
    // equals its own fresh run
    let configurator = nominal();
    let inputs = [0.0, 0.15, 0.0, 0.3, 0.05, 0.0, 0.2];
    for strategy in [Strategy::PD, Strategy::LQR, Strategy::SMC, Strategy::FLC] {
        let runs: Vec<Prepared> = inputs
            .iter()
            .map(|&t| {
                prepare(
                    &configurator,
                    strategy.name(),
                    0,
                    &[o("plant_sim.initial_state.tilt_rad", t)],
                )
                .unwrap()
            })
            .collect();
        let mut pool = Pool::default();
        let first = run_batch(&runs, &configurator, &mut pool);
        let again = run_batch(&runs, &configurator, &mut pool);
        for (i, run) in runs.iter().enumerate() {
            let (alone, _) = replay(run, &configurator).unwrap();
            assert_eq!(first[i].as_ref().unwrap(), &alone, "{strategy} run {i}");
            assert_eq!(
                again[i].as_ref().unwrap(),
                &alone,
                "{strategy} run {i}, pool reused"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The commands

fn balancebot(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_balancebot"))
        .args(args)
        .output()
        .expect("balancebot runs")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

const SHORT: &[&str] = &["-p", "balancebot.duration_s:=3", "--quiet"];

fn mc(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "montecarlo",
        "--runs",
        "23",
        "--controller",
        "pd,lqr",
        "--seed",
        "7",
        "--out",
        s(out),
    ];
    args.extend_from_slice(SHORT);
    args.extend_from_slice(extra);
    balancebot(&args)
}

#[test]
fn four_shards_merged_are_the_single_run_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let out = mc(&whole, &["--threads", "2"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut shards = Vec::new();
    for i in 0..4 {
        let d = dir.path().join(format!("shard{i}"));
        let out = mc(&d, &["--threads", "1", "--shard", &format!("{i}/4")]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        shards.push(d.join("results.jsonl"));
    }
    shards.reverse(); // any order
    let merged = dir.path().join("merged");
    let mut args = vec!["merge".to_string(), "--out".into(), s(&merged).into()];
    args.extend(shards.iter().map(|p| s(p).to_string()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = balancebot(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["results.jsonl", "results.csv", "summary.csv"] {
        let a = std::fs::read(whole.join(f)).unwrap();
        let b = std::fs::read(merged.join(f)).unwrap();
        assert!(
            a == b,
            "{f} differs between the single run and the merged shards"
        );
    }
    let lines = std::fs::read_to_string(whole.join("results.jsonl"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(lines, 1 + 23 * 2);
    // a shard missing, or given twice
    let out = balancebot(&[
        "merge",
        "--out",
        s(&dir.path().join("m2")),
        s(&shards[0]),
        s(&shards[1]),
        s(&shards[2]),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("is missing"));
    assert!(!dir.path().join("m2/results.jsonl").exists());
    // every run replays exactly (the replay checks itself against the record)
    for index in [0, 1, 17, 45] {
        let run_of = format!("{}:{index}", s(&whole.join("results.jsonl")));
        let out = balancebot(&["sim", "--run-of", &run_of, "--format", "json"]);
        assert!(
            out.status.success(),
            "run {index}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn sigint_keeps_a_valid_file_and_resume_finishes_it() {
    let dir = tempfile::tempdir().unwrap();
    let stopped = dir.path().join("stopped");
    let args = [
        "montecarlo",
        "--runs",
        "4000",
        "--controller",
        "lqr",
        "--seed",
        "3",
        "-p",
        "balancebot.duration_s:=2",
        "--quiet",
        "--threads",
        "2",
    ];
    let child = Command::new(env!("CARGO_BIN_EXE_balancebot"))
        .args(args)
        .args(["--out", s(&stopped)])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let jsonl = stopped.join("results.jsonl");
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&jsonl).map_or(0, |t| t.lines().count()) < 50 {
        assert!(t0.elapsed().as_secs() < 60, "no results after a minute");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("--resume"), "{stderr}");
    let (header, extent) = lab::results::scan(&jsonl).expect("a valid results file");
    assert!(
        extent.records > 0 && extent.records < header.total,
        "{extent:?}"
    );
    assert!(!extent.torn_tail);
    let out = balancebot(&["montecarlo", "--resume", s(&jsonl), "--quiet"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let whole = dir.path().join("whole");
    let out = balancebot(&[&args[..], &["--out", s(&whole)]].concat());
    assert!(out.status.success());
    for f in ["results.jsonl", "results.csv"] {
        assert!(
            std::fs::read(stopped.join(f)).unwrap() == std::fs::read(whole.join(f)).unwrap(),
            "{f}: stopped and resumed differs from one run"
        );
    }
}

/// `args` fails with one line naming `needle`, and leaves no results file.
fn refused(args: &[&str], needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    let mut all = args.to_vec();
    all.extend(["--out", s(&out_dir)]);
    let out = balancebot(&all);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} was accepted");
    assert_eq!(
        stderr.trim_end().lines().count(),
        1,
        "{args:?}: not one line:\n{stderr}"
    );
    assert!(stderr.contains(needle), "{args:?}: {stderr}");
    assert!(
        !out_dir.join("results.jsonl").exists(),
        "{args:?} left a results file"
    );
}

#[test]
fn bad_input_is_refused_in_one_line_without_a_results_file() {
    let dir = tempfile::tempdir().unwrap();
    let unc = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    refused(
        &["sweep", "--vary", "plant_sim.robot.body_mass_kg=1:2:3"],
        "'plant_sim.robot.body_mass_kg': unknown key; allowed keys here: `motor_torque_constant_n_m_per_a`",
    );
    refused(
        &["sweep", "--vary", "robot.pendulum_mass_kg=1:2:3"],
        "unknown node 'robot'",
    );
    refused(
        &["sweep", "--vary", "disturbance.amplitude=3:1:5"],
        "inverted",
    );
    refused(&["sweep", "--vary", "disturbance.amplitude=1:1:5"], "empty");
    refused(
        &["sweep", "--vary", "disturbance.amplitude=1:2:0"],
        "COUNT must be ≥ 1",
    );
    refused(
        &["sweep", "--vary", "plant_sim.robot.pendulum_mass_kg=-1:2:3"],
        "must be within",
    );
    refused(
        &[
            "sweep",
            "--vary",
            "disturbance.amplitude=0:2:3",
            "--shard",
            "4/4",
        ],
        "I = 4 is not below N = 4",
    );
    refused(&["montecarlo", "--runs", "0"], "--runs must be ≥ 1");
    let bad_key = unc(
        "key.yaml",
        "plant_sim.robot.body_mass_kg: {distribution: uniform, min: 1, max: 2}\n",
    );
    refused(
        &["montecarlo", "--runs", "5", "--uncertainty", &bad_key],
        "unknown key; allowed keys here:",
    );
    let bad_std = unc(
        "std.yaml",
        "plant_sim.robot.pendulum_mass_kg: {distribution: normal, mean: 1.5, std: -0.1}\n",
    );
    refused(
        &["montecarlo", "--runs", "5", "--uncertainty", &bad_std],
        "`std` must be ≥ 0",
    );
    let bad_range = unc(
        "range.yaml",
        "disturbance.amplitude: {distribution: uniform, min: 2, max: 1}\n",
    );
    refused(
        &["montecarlo", "--runs", "5", "--uncertainty", &bad_range],
        "`min` (2) is greater than `max` (1)",
    );
    // resume and merge of files that are not results, or another job's
    let corrupt = unc("corrupt.jsonl", "{\"hello\": 1}\n");
    let out = balancebot(&["montecarlo", "--resume", &corrupt]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a balancebot results file"));
    let a = dir.path().join("a");
    let b = dir.path().join("b");
    assert!(mc(&a, &["--shard", "0/2"]).status.success());
    let mut args = vec![
        "montecarlo",
        "--runs",
        "23",
        "--controller",
        "pd,lqr",
        "--seed",
        "8",
        "--out",
        s(&b),
        "--shard",
        "1/2",
    ];
    args.extend_from_slice(SHORT);
    assert!(balancebot(&args).status.success());
    let merged = dir.path().join("m");
    let out = balancebot(&[
        "merge",
        "--out",
        s(&merged),
        s(&a.join("results.jsonl")),
        s(&b.join("results.jsonl")),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("results of another job"),
        "{stderr}"
    );
    assert!(!merged.join("results.jsonl").exists());
    // a record damaged in the middle
    let text = std::fs::read_to_string(a.join("results.jsonl")).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[3] = "{\"index\": 99";
    let damaged = unc("damaged.jsonl", &(lines.join("\n") + "\n"));
    let out = balancebot(&["montecarlo", "--resume", &damaged]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains(":4: not a results record"),
        "{stderr}"
    );
}

//! The `balancebot` binary as a user runs it: bad configuration gives one line naming the file,
//! the key and what is allowed, with a non-zero exit; good runs are reproducible byte for byte.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn balancebot(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_balancebot"))
        .args(args)
        .output()
        .expect("balancebot starts")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("balancebot-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs a failing command and returns its single stderr line.
fn one_line_error(args: &[&str]) -> String {
    let out = balancebot(args);
    assert!(!out.status.success(), "{args:?} should fail");
    assert_eq!(out.status.code(), Some(1), "{args:?}: exit code");
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(
        stderr.lines().count(),
        1,
        "{args:?}: expected one line, got:\n{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr.trim_end().to_string()
}

#[test]
fn unknown_key_names_file_key_and_allowed_keys() {
    let dir = scratch("unknown-key");
    let file = write(
        &dir,
        "gains.yaml",
        "controller:\n  ros__parameters:\n    pd:\n      kpp: 3.0\n",
    );
    let file_text = file.to_str().unwrap();
    let e = one_line_error(&["sim", "--controller", "pd", "--params-file", file_text]);
    assert!(
        e.starts_with(&format!(
            "balancebot: {file_text}: parameter 'controller.pd.kpp': unknown key"
        )),
        "{e}"
    );
    for allowed in ["`kp`", "`kd`", "`ki`", "`position_loop`"] {
        assert!(e.contains(allowed), "{e}");
    }
}

#[test]
fn missing_gain_is_named_with_the_preset_file() {
    let dir = scratch("missing-gain");
    let preset = include_str!("../../../config/presets/paper.yaml").replace("      kp: 2.80", "");
    assert!(!preset.contains("kp: 2.80"));
    let file = write(&dir, "preset.yaml", &preset);
    let file_text = file.to_str().unwrap();
    let e = one_line_error(&["sim", "--preset", file_text]);
    assert_eq!(
        e,
        format!(
            "balancebot: {file_text}: parameter 'controller.pd.kp': missing (this key is required)"
        )
    );
}

#[test]
fn negative_mass_is_rejected_with_its_range() {
    let dir = scratch("negative-mass");
    let file = write(
        &dir,
        "robot.yaml",
        "plant_sim:\n  ros__parameters:\n    robot:\n      pendulum_mass_kg: -1.5\n",
    );
    let file_text = file.to_str().unwrap();
    let e = one_line_error(&["model", "--params-file", file_text]);
    assert_eq!(
        e,
        format!(
            "balancebot: {file_text}: parameter 'plant_sim.robot.pendulum_mass_kg': must be within [0.001, 1000] (got -1.5)"
        )
    );
    let e = one_line_error(&["model", "--param", "plant_sim.robot.pendulum_mass_kg:=-2"]);
    assert_eq!(
        e,
        "balancebot: command line: parameter 'plant_sim.robot.pendulum_mass_kg': must be within [0.001, 1000] (got -2)"
    );
}

#[test]
fn non_finite_number_is_rejected() {
    let dir = scratch("non-finite");
    for bad in [".nan", ".inf", "-.inf"] {
        let file = write(
            &dir,
            "gains.yaml",
            &format!("controller:\n  ros__parameters:\n    smc:\n      k2: {bad}\n"),
        );
        let file_text = file.to_str().unwrap();
        let e = one_line_error(&["sim", "--params-file", file_text]);
        assert!(
            e.starts_with(&format!(
                "balancebot: {file_text}: parameter 'controller.smc.k2': must be a finite number"
            )),
            "{e}"
        );
    }
}

#[test]
fn unknown_controller_lists_the_allowed_ones() {
    let dir = scratch("unknown-controller");
    let file = write(
        &dir,
        "strategy.yaml",
        "controller:\n  ros__parameters:\n    strategy: pid\n",
    );
    let file_text = file.to_str().unwrap();
    let e = one_line_error(&["model", "--params-file", file_text]);
    assert_eq!(
        e,
        format!(
            "balancebot: {file_text}: parameter 'controller.strategy': unknown value 'pid'; allowed: `pd`, `lqr`, `smc`, `flc`, `mpc`"
        )
    );
    // on the command line, clap names the option and the allowed values
    let out = balancebot(&["sim", "--controller", "pid"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("invalid value 'pid' for '--controller"),
        "{stderr}"
    );
    assert!(
        stderr.contains("pd, lqr, smc, flc, mpc, all, open-loop"),
        "{stderr}"
    );
}

#[test]
fn unknown_preset_and_bad_override_syntax() {
    let e = one_line_error(&["sim", "--preset", "fastest"]);
    assert!(
        e.contains("unknown preset 'fastest'") && e.contains("paper, nonlinear-12v"),
        "{e}"
    );
    let e = one_line_error(&["sim", "--param", "kp=3"]);
    assert!(e.contains("expected NODE.KEY:=VALUE"), "{e}");
}

#[test]
fn bad_open_loop_input_is_named() {
    let dir = scratch("open-loop");
    let file = write(&dir, "in.csv", "t,voltage\n0,1\n0.001,nan\n");
    let file_text = file.to_str().unwrap();
    let e = one_line_error(&["sim", "--controller", "open-loop", "--input-csv", file_text]);
    assert_eq!(
        e,
        format!("balancebot: {file_text}:3: `voltage` must be finite (got nan)")
    );
    let file = write(&dir, "cols.csv", "time,volts\n0,1\n");
    let e = one_line_error(&[
        "sim",
        "--controller",
        "open-loop",
        "--input-csv",
        file.to_str().unwrap(),
    ]);
    assert!(e.contains("no column `t`"), "{e}");
}

/// `t,x,x_dot,theta,theta_dot,voltage` rows of a trajectory CSV.
fn trajectory_rows(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,x,x_dot,theta,theta_dot,voltage"));
    lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// An input table of `seconds` at 1 kHz holding `voltage`.
fn constant_input(dir: &Path, name: &str, seconds: f64, voltage: f64) -> PathBuf {
    let rows = (seconds * 1000.0).round() as usize;
    let mut text = String::from("t,voltage\n");
    for k in 0..=rows {
        text.push_str(&format!("{},{voltage}\n", k as f64 * 0.001));
    }
    write(dir, name, &text)
}

#[test]
fn open_loop_input_shorter_than_the_default_onset_runs_and_writes_its_csv() {
    let dir = scratch("open-loop-short");
    let input = constant_input(&dir, "in.csv", 0.5, 0.5);
    let output = dir.join("out.csv");
    let out = balancebot(&[
        "sim",
        "--controller",
        "open-loop",
        "--input-csv",
        input.to_str().unwrap(),
        "--output-csv",
        output.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let rows = trajectory_rows(&output);
    assert_eq!(rows.len(), 501);
    assert!(
        rows.iter().all(|r| r[5] == 0.5),
        "the input voltage is applied"
    );
    // the voltage moved the robot, and the metrics of that response are printed
    assert!(rows[500][1].abs() > 1e-6, "{:?}", rows[500]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("| peak deviation (rad) |"), "{stdout}");
    // A named scenario whose push starts after the input ends: the CSV, and a note instead of
    // metrics that have no window.
    let out = balancebot(&[
        "sim",
        "--controller",
        "open-loop",
        "--scenario",
        "paper-impulse",
        "--input-csv",
        input.to_str().unwrap(),
        "--output-csv",
        output.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(trajectory_rows(&output).len(), 501);
    assert!(
        stdout.contains("metrics left out: open-loop: no metrics:")
            && stdout.contains("onset t0 = 1 s"),
        "{stdout}"
    );
}

#[test]
fn open_loop_applies_the_input_and_nothing_else_unless_a_scenario_is_named() {
    let dir = scratch("open-loop-long");
    // Upright and unpowered is an equilibrium: only a push could move the robot.
    let input = constant_input(&dir, "zero.csv", 3.0, 0.0);
    let run = |extra: &[&str], name: &str| {
        let output = dir.join(name);
        let mut args = vec![
            "sim",
            "--controller",
            "open-loop",
            "--input-csv",
            input.to_str().unwrap(),
            "--output-csv",
            output.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let out = balancebot(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        trajectory_rows(&output)
    };
    let alone = run(&[], "alone.csv");
    assert_eq!(alone.len(), 3001);
    for row in &alone {
        assert!(
            row[1..5].iter().all(|v| *v == 0.0),
            "the robot moved with no input and no push: {row:?}"
        );
    }
    // Named, the paper's push (1.05 N from t = 1 s) is applied on top of the input.
    let pushed = run(&["--scenario", "paper-impulse"], "pushed.csv");
    assert!(
        pushed[999][1..5].iter().all(|v| *v == 0.0),
        "{:?}",
        pushed[999]
    );
    assert!(pushed[1300][1] > 1e-4, "pushed forward: {:?}", pushed[1300]);
}

#[test]
fn runs_are_reproducible_byte_for_byte() {
    let dir = scratch("repro");
    let mut outputs = Vec::new();
    for i in 0..2 {
        let csv = dir.join(format!("run{i}.csv"));
        let out = balancebot(&[
            "sim",
            "--controller",
            "smc",
            "--plant",
            "nonlinear",
            "--output-csv",
            csv.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        outputs.push((out.stdout, std::fs::read(&csv).unwrap()));
    }
    assert_eq!(outputs[0], outputs[1]);
    let csv = String::from_utf8(outputs[0].1.clone()).unwrap();
    assert!(csv.starts_with("t,x,x_dot,theta,theta_dot,voltage\n"));
    assert_eq!(
        csv.lines().count(),
        1 + 10_001,
        "10 s at 1 kHz, both ends included"
    );
}

/// `balancebot model --json` reproduces the eigenvalues that docs/model.md lists for both
/// plants, to 1e-4.
#[test]
fn model_json_reproduces_the_eigenvalues_of_the_model_notes() {
    let cases: [(&str, [f64; 4]); 2] = [
        ("nonlinear", [-11.03238, -5.89442, 0.0, 13.83544]),
        ("paper-linear", [-8.14503, -3.97478, 0.0, 9.48981]),
    ];
    for (plant, expected) in cases {
        let out = balancebot(&["model", "--plant", plant, "--json"]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let mut found: Vec<(f64, f64)> = json["eigenvalues"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| (c["re"].as_f64().unwrap(), c["im"].as_f64().unwrap()))
            .collect();
        found.sort_by(|a, b| a.0.total_cmp(&b.0));
        assert_eq!(found.len(), 4, "{plant}");
        for ((re, im), want) in found.iter().zip(expected) {
            assert!(
                (re - want).abs() < 1e-4 && im.abs() < 1e-9,
                "{plant}: eigenvalue {re}+{im}j, expected {want}"
            );
        }
        assert_eq!(json["controllability"]["rank"], 4, "{plant}");
        // the paper's eq. 5 is shown beside the derived model, with its own eigenvalues
        let paper: Vec<f64> = json["paper"]["eigenvalues"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["re"].as_f64().unwrap())
            .collect();
        assert!(
            paper.iter().any(|re| (re - 9.48981).abs() < 1e-4),
            "{paper:?}"
        );
    }
}

#[test]
fn flc_surface_exports_csv_and_svg() {
    let dir = scratch("surface");
    let (csv, svg) = (dir.join("s.csv"), dir.join("s.svg"));
    let out = balancebot(&[
        "flc-surface",
        "--plant",
        "paper-linear",
        "--grid",
        "11",
        "--csv",
        csv.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(csv).unwrap();
    assert!(csv.starts_with("error,d_error,output_v\n"), "{csv}");
    assert_eq!(csv.lines().count(), 1 + 11 * 11);
    let svg = std::fs::read_to_string(svg).unwrap();
    assert!(
        svg.starts_with("<svg") || svg.starts_with("<?xml"),
        "{}",
        &svg[..40]
    );
    assert!(svg.trim_end().ends_with("</svg>"));
}

/// The presets set the same keys, so stacking one file over another (the controller node loads
/// `nonlinear-12v` as its built-in defaults) replaces it whole instead of leaking, say, a tuned
/// position loop into the paper's controller.
#[test]
fn presets_set_the_same_keys() {
    let keys = |text: &str, node: &str| {
        let mut set = params::ParameterSet::new();
        set.load_str(text, "preset").unwrap();
        set.keys(node)
    };
    let paper = include_str!("../../../config/presets/paper.yaml");
    let tuned = include_str!("../../../config/presets/nonlinear-12v.yaml");
    for node in ["controller", "plant_sim"] {
        assert_eq!(
            keys(paper, node),
            keys(tuned, node),
            "{node} keys differ between the presets"
        );
    }
    assert!(keys(paper, "controller").contains(&"pd.position_loop.kp_rad_per_m".to_string()));
}

#[test]
fn a_run_over_dds_longer_than_its_kept_trajectory_allows_is_refused_before_any_node_starts() {
    let error = one_line_error(&[
        "run",
        "--controller",
        "lqr",
        "--no-record",
        "-p",
        "balancebot.duration_s:=1e5",
    ]);
    assert!(
        error.contains("balancebot.duration_s")
            && error.contains("2000000 control periods")
            && error.contains("balancebot sim"),
        "{error}"
    );
}

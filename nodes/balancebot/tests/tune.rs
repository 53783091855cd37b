//! `balancebot tune`: a preset that the other commands take as it is, reproducible from its
//! seed whatever the thread count, never one that violates a constraint, one-line errors, and
//! SIGINT keeping the best so far.

use std::path::Path;
use std::process::{Command, Output};

fn balancebot(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_balancebot"))
        .args(args)
        .output()
        .expect("runs")
}

fn ok(output: &Output) -> String {
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn tune(dir: &Path, extra: &[&str]) -> Output {
    let out = dir.join("report");
    let preset = dir.join("tuned.yaml");
    let mut args = vec![
        "tune",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--preset-out",
        preset.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    balancebot(&args)
}

/// The cost of `controller` in a `sim --format json` of `preset`.
fn itae(preset: &str, controller: &str) -> f64 {
    let text = ok(&balancebot(&[
        "sim",
        "--controller",
        controller,
        "--preset",
        preset,
        "--format",
        "json",
    ]));
    let rows: serde_json::Value = serde_json::from_str(&text).unwrap();
    let value = |signal: &str| {
        rows[0]["signals"][signal]["metrics"]["itae"]
            .as_f64()
            .unwrap()
    };
    value("theta") + value("x")
}

#[test]
fn a_tuned_preset_is_taken_by_sim_compare_and_margins_and_meets_its_constraints() {
    let tmp = tempfile::tempdir().unwrap();
    let output = tune(
        tmp.path(),
        &[
            "--controller",
            "pd",
            "--evaluations",
            "160",
            "--min-delay-margin-ms",
            "15",
        ],
    );
    let printed = ok(&output);
    assert!(printed.contains("PD: cost"), "{printed}");
    let preset = tmp.path().join("tuned.yaml");
    let text = std::fs::read_to_string(&preset).unwrap();
    assert!(
        text.contains("tuned by `balancebot tune` (CMA-ES, seed 1, 160 evaluations)"),
        "{text}"
    );
    assert!(text.contains("# Preset `tuned`: produced by"), "{text}");
    for file in ["report.md", "convergence.svg", "convergence.png"] {
        assert!(tmp.path().join("report").join(file).is_file(), "{file}");
    }
    // better than the start, as `sim` measures it from the file
    let start = itae("nonlinear-12v", "pd");
    let tuned = itae(preset.to_str().unwrap(), "pd");
    assert!(tuned < start, "tuned {tuned} vs start {start}");
    // the margin constraint holds on the written preset
    let margins: serde_json::Value = serde_json::from_str(&ok(&balancebot(&[
        "margins",
        "--json",
        "--controllers",
        "pd",
        "--preset",
        preset.to_str().unwrap(),
    ])))
    .unwrap();
    let delay = margins["controllers"][0]["margins"]["delay_margin_s"]
        .as_f64()
        .unwrap();
    assert!(delay >= 0.015, "{delay}");
    // compare takes it as it is, and prints how the PD was tuned
    let report = tmp.path().join("compare");
    ok(&balancebot(&[
        "compare",
        "--in-process",
        "--quiet",
        "--controllers",
        "pd,lqr",
        "--preset",
        preset.to_str().unwrap(),
        "--out",
        report.to_str().unwrap(),
    ]));
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains("- PD: tuned by `balancebot tune`"), "{md}");
}

#[test]
fn the_same_seed_gives_the_same_preset_whatever_the_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str, threads: &str, seed: &str| {
        let dir = tmp.path().join(name);
        ok(&tune(
            &dir,
            &[
                "--controller",
                "smc",
                "--evaluations",
                "60",
                "--threads",
                threads,
                "--seed",
                seed,
            ],
        ));
        std::fs::read_to_string(dir.join("tuned.yaml"))
            .unwrap()
            // the command line (with its folder) is in the header
            .lines()
            .filter(|l| !l.starts_with('#'))
            .collect::<Vec<_>>()
            .join("\n")
    };
    let one = run("one", "1", "7");
    assert_eq!(one, run("two", "2", "7"));
    assert_ne!(one, run("other-seed", "2", "8"));
}

#[test]
fn an_impossible_margin_writes_no_preset() {
    let tmp = tempfile::tempdir().unwrap();
    let output = tune(
        tmp.path(),
        &[
            "--controller",
            "lqr",
            "--evaluations",
            "40",
            "--min-delay-margin-ms",
            "1000",
        ],
    );
    assert!(!output.status.success());
    let e = stderr(&output);
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(
        e.contains("LQR: the start (preset `nonlinear-12v`) is infeasible: its delay margin"),
        "{e}"
    );
    assert!(!tmp.path().join("tuned.yaml").exists());
}

#[test]
fn bad_input_is_one_line_naming_the_problem() {
    let tmp = tempfile::tempdir().unwrap();
    let cost = tmp.path().join("cost.yaml");
    let cases: [(&str, &[&str], &str); 7] = [
        (
            "terms: {theta.itea: 1.0}",
            &[],
            "terms.theta.itea: unknown metric; allowed: theta.iae",
        ),
        (
            "terms: {theta.itae: -2.0}",
            &[],
            "terms.theta.itae: the weight must be a finite number ≥ 0",
        ),
        (
            "terms: {theta.itae: 1.0}",
            &["--scenario", "paper-impulse:-1"],
            "--scenario 'paper-impulse:-1': the weight must be",
        ),
        (
            "terms: {theta.itae: 1.0}",
            &["--saturation", "allow"],
            "--saturation 'allow'",
        ),
        (
            "terms: {theta.itae: 1.0}",
            &["--robust", "10"],
            "--robust N needs --uncertainty FILE",
        ),
        (
            "terms: {theta.itae: 1.0}",
            &["--min-delay-margin-ms=-1"],
            "--min-delay-margin-ms must be a number ≥ 0",
        ),
        (
            "terms: {theta.itae: 1.0}",
            &["--scenario", "no-such-scenario"],
            "unknown scenario 'no-such-scenario'",
        ),
    ];
    for (text, extra, expected) in cases {
        std::fs::write(&cost, text).unwrap();
        let mut args = vec![
            "--controller",
            "lqr",
            "--evaluations",
            "8",
            "--cost",
            cost.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let output = tune(tmp.path(), &args);
        assert!(!output.status.success(), "{text} {extra:?}");
        let e = stderr(&output);
        assert_eq!(e.lines().count(), 1, "{e}");
        assert!(e.contains(expected), "{e}");
        assert!(!tmp.path().join("tuned.yaml").exists());
    }
}

#[test]
fn sigint_keeps_the_best_so_far() {
    let tmp = tempfile::tempdir().unwrap();
    let preset = tmp.path().join("tuned.yaml");
    let child = Command::new(env!("CARGO_BIN_EXE_balancebot"))
        .args([
            "tune",
            "--quiet",
            "--controller",
            "lqr",
            "--evaluations",
            "1000000",
            "--out",
            tmp.path().join("report").to_str().unwrap(),
            "--preset-out",
            preset.to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    // SIGINT, as a terminal's ^C
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let output = child.wait_with_output().unwrap();
    assert_eq!(output.status.code(), Some(130), "{}", stderr(&output));
    assert!(stderr(&output).contains("stopped by a signal: the best so far is in"));
    let text = std::fs::read_to_string(&preset).unwrap();
    assert!(text.contains("stopped early: the best so far"), "{text}");
    // and it is a working preset
    assert!(itae(preset.to_str().unwrap(), "lqr").is_finite());
}

#[test]
fn a_budget_below_the_first_batch_is_refused_in_one_line_and_writes_nothing() {
    // LQR's space is 4 parameters: CMA-ES's first generation is 4 + ⌊3 ln 4⌋ = 8 points,
    // Nelder–Mead's first simplex 5, the swarm 12
    for (method, evaluations, first) in [
        ("cmaes", "7", "8"),
        ("nelder-mead", "4", "5"),
        ("particle-swarm", "11", "12"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let out = tune(
            dir.path(),
            &[
                "--controller",
                "lqr",
                "--optimiser",
                method,
                "--evaluations",
                evaluations,
            ],
        );
        let text = stderr(&out);
        assert!(!out.status.success(), "{method}: {text}");
        assert_eq!(text.trim_end().lines().count(), 1, "{text}");
        assert!(
            text.contains(&format!("--evaluations {evaluations}:"))
                && text.contains(&format!("at least {first} for `lqr`")),
            "{text}"
        );
        assert!(!dir.path().join("tuned.yaml").exists());
    }
}

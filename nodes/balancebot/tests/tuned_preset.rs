//! The shipped preset `tuned-itae` (config/presets/tuned-itae.yaml): it loads, every controller
//! survives the paper scenario with it, the command at its top writes the same file again, and
//! `compare --tuned` compares the controllers with it, each at its best, with the margins table
//! and how each was tuned.

use std::path::Path;
use std::process::{Command, Output};

const SHIPPED: &str = include_str!("../../../config/presets/tuned-itae.yaml");

fn balancebot(args: &[&str], cwd: Option<&Path>) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_balancebot"));
    command.args(args);
    if let Some(dir) = cwd {
        command.current_dir(dir);
    }
    command.output().expect("runs")
}

fn ok(output: &Output) -> String {
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// The command of the header: `# Preset `tuned-itae`: produced by` and the next line.
fn header_command() -> Vec<String> {
    let mut lines = SHIPPED.lines();
    assert_eq!(
        lines.next(),
        Some("# Preset `tuned-itae`: produced by"),
        "{SHIPPED}"
    );
    let line = lines.next().unwrap().trim_start_matches('#').trim();
    assert!(!line.contains(['\'', '"', '\\']), "no quoting: {line}");
    line.split_whitespace().map(String::from).collect()
}

#[test]
fn every_controller_survives_the_paper_scenario_with_the_shipped_preset() {
    let text = ok(&balancebot(
        &[
            "sim",
            "--controller",
            "all",
            "--preset",
            "tuned-itae",
            "--scenario",
            "paper-impulse",
            "--format",
            "json",
        ],
        None,
    ));
    let rows: serde_json::Value = serde_json::from_str(&text).unwrap();
    let rows = rows.as_array().unwrap();
    let names: Vec<&str> = rows
        .iter()
        .map(|r| r["controller"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["pd", "lqr", "smc", "flc", "mpc"]);
    for row in rows {
        let name = row["controller"].as_str().unwrap();
        assert_eq!(row["preset"], "tuned-itae");
        let theta = &row["signals"]["theta"]["metrics"];
        // the whole 10 s ran (a fall ends the run) and the tilt came back
        assert_eq!(theta["sample_count"], 10001, "{name}: {row}");
        assert!(theta["peak_deviation"].as_f64().unwrap() < 0.1, "{name}");
        assert!(theta["settling_time_s"].as_f64().is_some(), "{name}");
        let voltage = &row["signals"]["voltage"]["metrics"];
        assert_eq!(voltage["saturated_sample_count"], 0, "{name}: {voltage}");
    }
}

#[test]
fn the_command_at_the_top_of_the_shipped_preset_is_one_the_cli_runs() {
    let args = header_command();
    assert_eq!(args[0], "balancebot");
    assert_eq!(args[1], "tune");
    let at = args.iter().position(|a| a == "--preset-out").unwrap();
    assert_eq!(args[at + 1], "config/presets/tuned-itae.yaml");
    assert!(!args.iter().any(|a| a == "--evaluations"));
    // the command with a tiny budget (the whole one takes about 25 s: the next test), in an
    // empty folder: it parses, runs, and writes a preset where the header says
    let tmp = tempfile::tempdir().unwrap();
    let mut rest: Vec<&str> = args[1..].iter().map(String::as_str).collect();
    rest.extend(["--evaluations", "40"]);
    let printed = ok(&balancebot(&rest, Some(tmp.path())));
    assert!(printed.contains("FLC: cost"), "{printed}");
    let written =
        std::fs::read_to_string(tmp.path().join("config/presets/tuned-itae.yaml")).unwrap();
    assert!(written.contains("(CMA-ES, seed 1, "), "{written}");
    assert!(!written.contains(" 0 evaluations"), "{written}");
}

/// The whole command again (about 25 s on an idle 2-core machine, over a minute on a busy one;
/// `cargo test --release -p balancebot --test tuned_preset -- --ignored`).
#[test]
#[ignore = "re-runs the full tune (25-70 s); run with --ignored"]
fn the_command_at_the_top_of_the_shipped_preset_writes_it_again() {
    let args = header_command();
    // the same command, in an empty folder (the preset lands in its config/presets/, the report
    // under its bags/): the same bytes
    let tmp = tempfile::tempdir().unwrap();
    let rest: Vec<&str> = args[1..].iter().map(String::as_str).collect();
    let printed = ok(&balancebot(&rest, Some(tmp.path())));
    for title in ["PD", "LQR", "SMC", "FLC", "MPC"] {
        assert!(printed.contains(&format!("{title}: cost")), "{printed}");
    }
    let written =
        std::fs::read_to_string(tmp.path().join("config/presets/tuned-itae.yaml")).unwrap();
    if written != SHIPPED {
        let first = written
            .lines()
            .zip(SHIPPED.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(0);
        panic!(
            "the command at the top of config/presets/tuned-itae.yaml no longer writes it (first difference at line {}: {:?} now, {:?} shipped); run it again from the repository root and commit the result",
            first + 1,
            written.lines().nth(first),
            SHIPPED.lines().nth(first)
        );
    }
}

#[test]
fn compare_tuned_gives_each_controller_at_its_best_with_margins() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("report");
    let stdout = ok(&balancebot(
        &[
            "compare",
            "--tuned",
            "--in-process",
            "--format",
            "csv",
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    ));
    assert!(stdout.starts_with("controller,signal,metric,unit,value\n"));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("preset `tuned-itae`"), "{md}");
    // how each was tuned: the command, and each controller's cost, seed and evaluations
    let command = header_command().join(" ");
    assert!(md.contains(&format!("```sh\n{command}\n```")), "{md}");
    for title in ["PD", "LQR", "SMC", "FLC", "MPC"] {
        assert!(
            md.contains(&format!(
                "- {title}: tuned by `balancebot tune` (CMA-ES, seed 1, "
            )),
            "{title}: {md}"
        );
    }
    assert!(md.contains("cost `itae` = 1·theta.itae + 1·x.itae over `paper-impulse`"));
    // the margins table beside Tables 4-5: one row per controller, a finite delay margin each
    let margins = md
        .split("## Stability margins")
        .nth(1)
        .expect("a margins section")
        .split("\n## ")
        .next()
        .unwrap();
    assert!(md.find("## Tables 4 and 5") < md.find("## Stability margins"));
    for title in ["PD", "LQR", "SMC", "FLC", "MPC"] {
        let row = margins
            .lines()
            .find(|l| l.starts_with(&format!("| {title} |")))
            .unwrap_or_else(|| panic!("{title}: {margins}"));
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let delay: f64 = cells[5].trim_end_matches(" ms").parse().unwrap();
        // the tuner's constraint: at least 10 ms
        assert!(delay >= 10.0 - 1e-6, "{row}");
    }
    // four different columns: the paper's four controllers, each tuned
    let csv = std::fs::read_to_string(out.join("table4_x.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    let columns: Vec<Vec<&str>> = [2, 4, 6, 8]
        .iter()
        .map(|&c| rows[1..].iter().map(|r| r[c]).collect())
        .collect();
    for i in 0..4 {
        for j in i + 1..4 {
            assert_ne!(columns[i], columns[j], "columns {i} and {j}: {csv}");
        }
    }
    // --tuned is the preset: it takes no other
    let clash = balancebot(
        &["compare", "--tuned", "--preset", "paper", "--in-process"],
        None,
    );
    assert!(!clash.status.success());
}

#[test]
fn margins_of_the_tuned_preset_print_a_row_per_controller_and_draw_the_plots() {
    let tmp = tempfile::tempdir().unwrap();
    let plots = tmp.path().join("plots");
    let text = ok(&balancebot(
        &[
            "margins",
            "--preset",
            "tuned-itae",
            "--plots",
            plots.to_str().unwrap(),
        ],
        None,
    ));
    for title in ["PD", "LQR", "SMC", "FLC", "MPC"] {
        assert!(text.contains(&format!("| {title} |")), "{text}");
    }
    for file in ["bode.svg", "bode.png", "nyquist.svg", "nyquist.png"] {
        assert!(plots.join(file).is_file(), "{file}");
    }
}

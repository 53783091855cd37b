//! report.md, and the folder it lives in: the setup, Tables 4–5 beside the paper's, the figures
//! and the differences; every file of the comparison listed.

use super::figures::{self, FIGURES};
use super::narrative::{self, Analysis};
use super::tables::{TableSignal, table_csv};
use super::{CompareOptions, Transport};
use crate::format::{trim, utc_timestamp};
use crate::report::{self, Format};
use crate::scenario::Run;
use crate::setup::Setup;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

fn setup_section(
    setup: &Setup,
    runs: &[Run],
    wall_times: &[Duration],
    options: &CompareOptions,
) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "## Setup\n");
    let _ = writeln!(
        out,
        "- scenario `{}`: {}",
        setup.scenario, setup.run.description
    );
    let _ = writeln!(
        out,
        "- plant `{}`, preset `{}`; control period {} s, RK4 step {} s, {} s simulated",
        setup.plant.model.name(),
        setup.preset,
        trim(setup.controller.control_period_s),
        trim(setup.plant.integration_step_s),
        trim(setup.run.duration_s)
    );
    let _ = writeln!(out, "- runs: {}", options.transport.describe());
    let times: Vec<String> = runs
        .iter()
        .zip(wall_times)
        .map(|(r, t)| format!("{} {:.3} s", r.title(), t.as_secs_f64()))
        .collect();
    let _ = writeln!(out, "- wall time per run: {}", times.join(", "));
    let _ = writeln!(out, "- command: `{}`", options.command_line);
    let _ = writeln!(
        out,
        "- written {} by balancebot {}",
        utc_timestamp(std::time::SystemTime::now()),
        env!("CARGO_PKG_VERSION")
    );
    out.push_str(&tuning_section(setup, runs));
    out
}

/// How the preset says each controller's values were chosen (its `balancebot.tuning` keys).
fn tuning_section(setup: &Setup, runs: &[Run]) -> String {
    let mut out = format!(
        "\n### How the controllers were tuned (preset `{}`)\n\n",
        setup.preset
    );
    if let Some(command) = crate::tune::preset_command(&setup.preset) {
        let _ = writeln!(
            out,
            "Every controller was tuned by the same optimiser under the same cost, constraints and seed, by the command at the top of the preset (it writes the same file again):\n\n```sh\n{command}\n```\n"
        );
    }
    for run in runs {
        let how = setup
            .run
            .tuning
            .get(run.label())
            .map(String::as_str)
            .unwrap_or("not stated by the preset (its `balancebot.tuning` has no entry)");
        let _ = writeln!(out, "- {}: {how}.", run.title());
    }
    out
}

/// The stability margins of the compared controllers, from the code of `balancebot margins`.
fn margins_section(setup: &Setup, runs: &[Run]) -> String {
    let strategies: Vec<_> = runs.iter().filter_map(|r| r.strategy).collect();
    let mut out = String::from("## Stability margins\n\n");
    match crate::margins::analyse(setup, &strategies) {
        Ok(report) => {
            let _ = writeln!(
                out,
                "Beside Tables 4–5: each controller's loop broken at the plant input, plant `{}` linearised at upright (preset `{}`), as `balancebot margins` prints it (which also draws the Bode and Nyquist plots). The paper gives no margins.\n",
                report.plant, report.preset
            );
            out.push_str(&report.table_markdown());
            let _ = writeln!(
                out,
                "\nGain margin: the factors the loop gain may drop to / rise to (an unstable plant has a lower one); delay margin: the largest pure delay at the plant input (PM/ω over the gain crossovers); sampled: the most whole control periods of input delay the loop as run survives.\n"
            );
            out.push_str(&report.basis_markdown());
            out.push('\n');
        }
        Err(e) => {
            let _ = writeln!(out, "Not computed for this setup: {e}\n");
        }
    }
    out
}

/// `repo_path` (e.g. `docs/model.md`) of the balancebot checkout as a path relative to
/// `from_dir`, so that report.md's links work where the report is: the checkout is the first
/// folder above the report holding the file (a report under `bags/`), else the checkout the
/// binary was built from. `None` when neither has it.
pub fn repo_file(from_dir: &Path, repo_path: &str) -> Option<PathBuf> {
    let from = std::fs::canonicalize(from_dir).ok()?;
    let built_from = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let root = from
        .ancestors()
        .map(Path::to_path_buf)
        .chain(std::fs::canonicalize(built_from).ok())
        .find(|dir| dir.join(repo_path).is_file() && dir.join("Cargo.toml").is_file())?;
    let target = root.join(repo_path);
    let common = from
        .components()
        .zip(target.components())
        .take_while(|(a, b)| a == b)
        .count();
    let mut relative = PathBuf::new();
    for _ in from.components().skip(common) {
        relative.push("..");
    }
    relative.extend(target.components().skip(common));
    Some(relative)
}

/// Writes report.md, the two CSVs, the figures and the trajectories into `options.out_dir`.
pub fn write_report(
    setup: &Setup,
    runs: &[Run],
    wall_times: &[Duration],
    options: &CompareOptions,
) -> Result<Vec<PathBuf>, String> {
    let dir = &options.out_dir;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let write = |name: &str, text: &str| -> Result<PathBuf, String> {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(path)
    };
    let mut files = Vec::new();
    for signal in [TableSignal::Position, TableSignal::Tilt] {
        files.push(write(signal.file_name(), &table_csv(runs, signal))?);
    }
    for run in runs {
        files.push(write(
            &format!("trajectory-{}.csv", run.label()),
            &run.trajectory.to_csv(),
        )?);
    }
    let (plots, clip_notes) = figures::write(setup, runs, dir)?;
    files.extend(plots);
    let analysis = Analysis::new(setup, runs)?;
    let differences = narrative::differences(&analysis);

    let titles: Vec<String> = runs.iter().map(|r| r.title().to_string()).collect();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Controller comparison: {} under the impulse\n",
        crate::format::list_and(&titles)
    );
    let _ = writeln!(
        md,
        "Reproduces Tables 4–5 and Fig. 12 of *The Design of a Two-Wheeled Auto-Balancing Robot under Impulse Interruption*; this run's numbers stand beside the paper's (for the paper's four controllers), and every difference the model explains is listed below.\n"
    );
    md.push_str(&setup_section(setup, runs, wall_times, options));
    let _ = writeln!(md, "\n## Tables 4 and 5\n");
    md.push_str(&report::render(setup, runs, Format::Markdown)?);
    let _ = writeln!(
        md,
        "\nx in cm, θ in rad; — where the signal did not settle within the run. The same numbers as CSV: `table4_x.csv`, `table5_theta.csv` (ours beside the paper's).\n"
    );
    md.push_str(&margins_section(setup, runs));
    let _ = writeln!(md, "## Figures\n");
    let _ = writeln!(
        md,
        "Fig. 12 of the paper, θ(t) and x(t), and the control voltage V(t), which the paper does not plot; the shaded span is the impulse. Each as SVG and PNG.\n"
    );
    for (stem, alt) in FIGURES {
        let _ = writeln!(md, "![{alt}]({stem}.png)\n");
    }
    for note in &clip_notes {
        let _ = writeln!(md, "{note}\n");
    }
    let _ = writeln!(md, "## Differences from the paper, and why\n");
    for sentence in &differences {
        let _ = writeln!(md, "- {sentence}");
    }
    let link = |path: &str| match repo_file(dir, path) {
        Some(relative) => format!("[`{path}`]({})", relative.display()),
        None => format!("`{path}` in the balancebot repository"),
    };
    let _ = writeln!(
        md,
        "\nThe derivations behind these: {} (the paper's model checked against itself), the README section \"Reproducing the paper\" ({}) and {}.\n",
        link("docs/model.md"),
        link("README.md"),
        link("nodes/plant_sim/src/conventions.rs")
    );
    let _ = writeln!(md, "## Files\n");
    let mut names: Vec<String> = files
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    names.push("report.md".into());
    if matches!(options.transport, Transport::Dds { .. }) {
        names.push(
            "runs/<controller>/ (the launcher's parameter files, node logs, trajectory)".into(),
        );
        names.push("bags/<controller>/ (each run recorded as a rosbag2 bag)".into());
    }
    for name in names {
        let _ = writeln!(md, "- `{name}`");
    }
    files.push(write("report.md", &md)?);
    Ok(files)
}

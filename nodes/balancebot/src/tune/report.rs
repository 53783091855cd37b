//! What `balancebot tune` writes beside the preset: the convergence plot and report.md, and
//! the sentence each tuned controller's `balancebot.tuning.<name>` carries.

use super::{TuneOptions, Tuned, Tuning, describe_constraints};
use crate::plot::{self, Chart, Series};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// `1,234`.
fn thousands(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

fn scenarios_text(options: &TuneOptions) -> String {
    options
        .scenarios
        .iter()
        .map(|(s, w)| {
            if *w == 1.0 {
                format!("`{s}`")
            } else {
                format!("`{s}` × {}", crate::format::trim(*w))
            }
        })
        .collect::<Vec<_>>()
        .join(" + ")
}

fn cost_text(options: &TuneOptions) -> String {
    let base = format!(
        "cost `{}` = {} over {}",
        options.cost.name,
        options.cost.describe(),
        scenarios_text(options)
    );
    match &options.robust {
        Some(r) => format!(
            "{base}, the {} over {} Monte Carlo draws of `{}` (seed {})",
            r.statistic.describe(),
            r.runs,
            r.uncertainty.origin,
            options.seed
        ),
        None => base,
    }
}

/// The `balancebot.tuning.<name>` sentence of a tuned controller (no wall time in it: the
/// preset is the same file every time the command runs).
pub fn tuning_text(t: &Tuned, options: &TuneOptions, preset: &str) -> String {
    let margin_active = t.best.delay_margin_s < 1.05 * options.min_delay_margin_s;
    let names: Vec<&str> = t.space.parameters.iter().map(|p| p.name).collect();
    format!(
        "tuned by `balancebot tune` ({}, seed {}, {} evaluations{}): {}, from preset `{}` (cost {:.6} → {:.6}); constraints: {} (at the optimum the delay margin is {:.2} ms{}); tuned {}; fixed {}",
        options.method.name(),
        options.seed,
        thousands(t.evaluations),
        if t.ending == super::optimiser::Ending::Stopped {
            ", stopped early: the best so far"
        } else {
            ""
        },
        cost_text(options),
        preset,
        t.start.cost,
        t.best.cost,
        describe_constraints(options),
        t.best.delay_margin_s * 1e3,
        if margin_active {
            ", the constraint is active"
        } else {
            ""
        },
        names.join(", "),
        t.space.fixed
    )
}

/// The convergence plot: best feasible cost so far / start cost, against evaluations.
pub fn convergence_chart(tuning: &Tuning) -> Chart<'_> {
    Chart {
        title: "Tuning: best feasible cost so far, relative to the start",
        x_label: "cost evaluations",
        y_label: "best cost / start cost",
        shaded: None,
        series: tuning
            .tuned
            .iter()
            .map(|t| {
                let index = controller::registry::strategies()
                    .iter()
                    .position(|s| *s == t.strategy)
                    .unwrap_or(0);
                Series {
                    label: t.strategy.title(),
                    colour: plot::colour(index),
                    points: std::iter::once((0.0, 1.0))
                        .chain(
                            t.history
                                .iter()
                                .map(|s| (s.evaluation as f64, s.best / t.start.cost)),
                        )
                        .collect(),
                }
            })
            .collect(),
    }
}

/// Writes `convergence.svg`/`.png` and `report.md` into `dir`.
pub fn write(
    dir: &Path,
    tuning: &Tuning,
    options: &TuneOptions,
    preset: &str,
    preset_path: Option<&Path>,
    command: &str,
) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let (mut files, _) = plot::write_both(&convergence_chart(tuning), dir, "convergence")?;
    let mut md = String::new();
    let _ = writeln!(md, "# Tuning report\n");
    let _ = writeln!(md, "- command: `{command}`");
    let _ = writeln!(
        md,
        "- optimiser: {}, seed {}, at most {} cost evaluations per controller, {} thread(s) (the result does not depend on them)",
        options.method.name(),
        options.seed,
        thousands(options.budget),
        options.threads
    );
    let _ = writeln!(md, "- {}", cost_text(options));
    let _ = writeln!(md, "- constraints: {}", describe_constraints(options));
    if let Some(r) = &options.robust
        && !r.uncertainty.left_out.is_empty()
    {
        let _ = writeln!(
            md,
            "- left out of the draws (sensor bias and noise need the robustness lab's runner): {}",
            r.uncertainty.left_out.join(", ")
        );
    }
    let _ = writeln!(md, "- start: preset `{preset}`");
    if let Some(p) = preset_path {
        let _ = writeln!(md, "- tuned preset: `{}`", p.display());
    }
    if tuning.interrupted {
        let _ = writeln!(
            md,
            "- **stopped by a signal**: each controller has the best feasible values found so far; controllers not reached keep the preset's"
        );
    }
    let _ = writeln!(
        md,
        "\n| controller | start cost | tuned cost | ratio | evaluations | wall time | delay margin start → tuned | infeasible: unstable / margin / fell / saturated |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for t in &tuning.tuned {
        let a = &t.activity;
        let _ = writeln!(
            md,
            "| {} | {:.6} | {:.6} | {:.3} | {} | {:.1} s | {:.1} → {:.1} ms | {} / {} / {} / {} |",
            t.strategy.title(),
            t.start.cost,
            t.best.cost,
            t.best.cost / t.start.cost,
            thousands(t.evaluations),
            t.wall_time.as_secs_f64(),
            t.start.delay_margin_s * 1e3,
            t.best.delay_margin_s * 1e3,
            a.unstable + a.not_built,
            a.delay_margin,
            a.falls,
            a.saturation
        );
    }
    if options.robust.is_some() {
        let _ = writeln!(md, "\nSurvival over the draws (start → tuned):\n");
        for t in &tuning.tuned {
            let _ = writeln!(
                md,
                "- {}: {:.0} % → {:.0} %; nominal cost {:.6} → {:.6}",
                t.strategy.title(),
                t.start.survival.unwrap_or(0.0) * 100.0,
                t.best.survival.unwrap_or(0.0) * 100.0,
                t.start.nominal_cost,
                t.best.nominal_cost
            );
        }
    }
    let _ = writeln!(md, "\n## Values\n");
    for t in &tuning.tuned {
        let _ = writeln!(md, "### {}\n", t.strategy.title());
        let _ = writeln!(md, "| parameter | start | tuned | bounds |");
        let _ = writeln!(md, "|---|---|---|---|");
        for ((p, s), b) in t
            .space
            .parameters
            .iter()
            .zip(&t.start_values)
            .zip(&t.best_values)
        {
            let _ = writeln!(
                md,
                "| {} | {:.6} | {:.6} | {} … {} |",
                p.name,
                s,
                b,
                p.sign * p.lower,
                p.sign * p.upper
            );
        }
        let _ = writeln!(md, "\nFixed: {}.\n", t.space.fixed);
    }
    let _ = writeln!(md, "## Convergence\n\n![convergence](convergence.png)\n");
    let path = dir.join("report.md");
    std::fs::write(&path, md).map_err(|e| format!("{}: {e}", path.display()))?;
    files.push(path);
    Ok(files)
}

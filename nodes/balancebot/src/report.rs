//! Metric tables of runs (markdown, CSV, JSON), beside the paper's Tables 4 and 5.

use crate::format::cell;
use crate::metrics::{self, ResponseMetrics, ResponseOptions, StepInfoOptions};
use crate::paper;
use crate::scenario::{Run, RunMetrics};
use crate::setup::Setup;
use serde_json::json;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Output format of a metric table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    Markdown,
    Csv,
    Json,
}

/// A signal as a human reads it: x in centimetres, θ in radians.
#[derive(Clone, Copy)]
struct Signal {
    key: &'static str,
    title: &'static str,
    unit: &'static str,
    /// Factor from SI to the displayed unit.
    scale: f64,
}

const POSITION: Signal = Signal {
    key: "x",
    title: "linear distance position x",
    unit: "cm",
    scale: 100.0,
};
const TILT: Signal = Signal {
    key: "theta",
    title: "angular position θ",
    unit: "rad",
    scale: 1.0,
};

/// (metric name with unit, value in the display unit) for the rows of a table.
fn rows(m: &ResponseMetrics, signal: Signal) -> Vec<(String, Option<f64>)> {
    let u = signal.unit;
    let s = signal.scale;
    vec![
        ("rise time (s)".into(), m.rise_time_s),
        ("settling time (s)".into(), m.settling_time_s),
        (
            format!("steady-state error ({u})"),
            Some(m.steady_state_error * s),
        ),
        (format!("upper limit ({u})"), Some(m.upper_limit * s)),
        (format!("lower limit ({u})"), Some(m.lower_limit * s)),
        (format!("peak deviation ({u})"), Some(m.peak_deviation * s)),
        ("peak time (s)".into(), Some(m.peak_time_s)),
        ("overshoot (%)".into(), Some(m.overshoot_percent)),
        (format!("IAE ({u}·s)"), Some(m.iae * s)),
        (format!("ISE ({u}²·s)"), Some(m.ise * s * s)),
        (format!("ITAE ({u}·s²)"), Some(m.itae * s)),
    ]
}

/// A run with its metrics.
type Measured<'a> = (&'a Run, &'a RunMetrics);

fn signal_metrics(metrics: &RunMetrics, signal: Signal) -> &ResponseMetrics {
    if signal.key == "x" {
        &metrics.position
    } else {
        &metrics.tilt
    }
}

/// The paper's value for a table row named `name` (e.g. `settling time (s)`, `upper limit
/// (cm)`), when the paper's table has that metric and the strategy.
fn paper_value_for_row(
    table: &paper::PaperTable,
    name: &str,
    strategy: controller::Strategy,
) -> Option<f64> {
    let row = table.iter().find(|p| name.starts_with(p.metric))?;
    paper::value(table, row.metric, strategy)
}

fn header(setup: &Setup) -> String {
    format!(
        "scenario `{}` ({}), plant `{}`, preset `{}`; times from the disturbance onset; settling band 2 % of the peak deviation",
        setup.scenario,
        setup.run.description,
        setup.plant.model.name(),
        setup.preset
    )
}

fn markdown(setup: &Setup, runs: &[Measured<'_>]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "{}\n", header(setup));
    if runs.is_empty() {
        return out;
    }
    // several controllers side by side: the paper's values in brackets where it has them
    let comparison = runs.len() > 1
        && runs
            .iter()
            .any(|(r, _)| r.strategy.is_some_and(|s| s.is_paper()));
    for (signal, table, number) in [(POSITION, &paper::TABLE_4, 4), (TILT, &paper::TABLE_5, 5)] {
        if comparison {
            let _ = writeln!(
                out,
                "Table {number} — {} (this run, paper's value in brackets)\n",
                signal.title
            );
        } else {
            let _ = writeln!(out, "{} ({})\n", signal.title, signal.unit);
        }
        let names: Vec<String> = runs.iter().map(|(r, _)| r.title().to_string()).collect();
        let _ = writeln!(out, "| metric | {} |", names.join(" | "));
        let _ = writeln!(out, "|---|{}", "---|".repeat(runs.len()));
        let per_run: Vec<Vec<(String, Option<f64>)>> = runs
            .iter()
            .map(|(_, m)| rows(signal_metrics(m, signal), signal))
            .collect();
        for (i, (name, _)) in per_run[0].iter().enumerate() {
            let cells: Vec<String> = per_run
                .iter()
                .zip(runs)
                .map(|(r, (run, _))| {
                    let theirs = run
                        .strategy
                        .filter(|_| comparison)
                        .and_then(|s| paper_value_for_row(table, name, s));
                    match theirs {
                        Some(v) => format!("{} ({v})", cell(r[i].1)),
                        None => cell(r[i].1),
                    }
                })
                .collect();
            let _ = writeln!(out, "| {name} | {} |", cells.join(" | "));
        }
        out.push('\n');
    }
    let _ = writeln!(out, "control voltage\n");
    let _ = writeln!(
        out,
        "| metric | {} |",
        runs.iter()
            .map(|(r, _)| r.title().to_string())
            .collect::<Vec<_>>()
            .join(" | ")
    );
    let _ = writeln!(out, "|---|{}", "---|".repeat(runs.len()));
    let peak: Vec<String> = runs
        .iter()
        .map(|(_, m)| cell(Some(m.voltage.peak_abs_voltage_v)))
        .collect();
    let saturated: Vec<String> = runs
        .iter()
        .map(|(_, m)| cell(Some(m.voltage.saturated_time_s)))
        .collect();
    let _ = writeln!(out, "| peak abs voltage (V) | {} |", peak.join(" | "));
    let _ = writeln!(
        out,
        "| time in saturation (s) | {} |",
        saturated.join(" | ")
    );
    out
}

fn csv(runs: &[Measured<'_>]) -> String {
    let mut out = String::from("controller,signal,metric,unit,value\n");
    for &(run, metrics) in runs {
        for signal in [POSITION, TILT] {
            let m = signal_metrics(metrics, signal);
            let (u, u_s, u2_s, u_s2) = if signal.key == "x" {
                ("m", "m*s", "m^2*s", "m*s^2")
            } else {
                ("rad", "rad*s", "rad^2*s", "rad*s^2")
            };
            let entries: [(&str, &str, Option<f64>); 11] = [
                ("rise_time", "s", m.rise_time_s),
                ("settling_time", "s", m.settling_time_s),
                ("steady_state_error", u, Some(m.steady_state_error)),
                ("upper_limit", u, Some(m.upper_limit)),
                ("lower_limit", u, Some(m.lower_limit)),
                ("peak_deviation", u, Some(m.peak_deviation)),
                ("peak_time", "s", Some(m.peak_time_s)),
                ("overshoot", "%", Some(m.overshoot_percent)),
                ("iae", u_s, Some(m.iae)),
                ("ise", u2_s, Some(m.ise)),
                ("itae", u_s2, Some(m.itae)),
            ];
            for (name, unit, value) in entries {
                let value = value.map(|v| v.to_string()).unwrap_or_default();
                let _ = writeln!(out, "{},{},{name},{unit},{value}", run.label(), signal.key);
            }
        }
        let v = &metrics.voltage;
        let _ = writeln!(
            out,
            "{},voltage,peak_abs_voltage,V,{}",
            run.label(),
            v.peak_abs_voltage_v
        );
        let _ = writeln!(
            out,
            "{},voltage,time_in_saturation,s,{}",
            run.label(),
            v.saturated_time_s
        );
    }
    out
}

fn json_report(setup: &Setup, runs: &[Run]) -> Result<String, String> {
    let entries: Vec<serde_json::Value> = runs
        .iter()
        .map(|run| {
            json!({
                "controller": run.label(),
                "plant": setup.plant.model.name(),
                "preset": setup.preset,
                "scenario": setup.scenario,
                "disturbance_onset_s": run.disturbance_onset_s,
                "signals": match &run.metrics {
                    Ok(m) => json!({
                        "x": { "unit": "m", "metrics": m.position },
                        "theta": { "unit": "rad", "metrics": m.tilt },
                        "voltage": { "unit": "V", "metrics": m.voltage },
                    }),
                    Err(_) => json!({}),
                },
                "metrics_not_measured": run.metrics.as_ref().err(),
            })
        })
        .collect();
    serde_json::to_string_pretty(&entries).map_err(|e| e.to_string())
}

/// The metric table of `runs` in `format`.
pub fn render(setup: &Setup, runs: &[Run], format: Format) -> Result<String, String> {
    if runs.is_empty() {
        return Err("no runs to report".into());
    }
    let measured: Vec<Measured<'_>> = runs
        .iter()
        .filter_map(|r| r.metrics.as_ref().ok().map(|m| (r, m)))
        .collect();
    Ok(match format {
        Format::Markdown => {
            let mut out = markdown(setup, &measured);
            for note in not_measured(runs) {
                let _ = writeln!(out, "\n{note}");
            }
            out
        }
        Format::Csv => csv(&measured),
        Format::Json => json_report(setup, runs)? + "\n",
    })
}

/// One line per run that has no metrics, saying why (its trajectory is still written).
pub fn not_measured(runs: &[Run]) -> Vec<String> {
    runs.iter()
        .filter_map(|r| r.measured().err())
        .map(|why| format!("metrics left out: {why}"))
        .collect()
}

/// `dir/name.csv` → `dir/name-label.csv`.
pub fn suffixed(path: &Path, label: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!("{stem}-{label}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{label}"),
    };
    path.with_file_name(name)
}

/// `balancebot metrics`: the JSON of the step-response or disturbance-response metrics of one
/// CSV column.
pub fn csv_metrics(
    text: &str,
    origin: &str,
    signal: &str,
    step: bool,
    yfinal: Option<f64>,
    t0_s: f64,
    reference: f64,
) -> Result<String, String> {
    let mut columns = crate::runner::read_csv_columns(text, origin, &["t", signal])?;
    let y = columns.pop().unwrap_or_default();
    let t = columns.pop().unwrap_or_default();
    let fail = |e: metrics::MetricsError| format!("{origin}: column `{signal}`: {e}");
    let value = if step {
        let options = StepInfoOptions {
            final_value: yfinal,
            ..StepInfoOptions::default()
        };
        serde_json::to_string(&metrics::step_info(&t, &y, &options).map_err(fail)?)
    } else {
        let options = ResponseOptions {
            t0_s,
            reference,
            ..ResponseOptions::default()
        };
        serde_json::to_string(&metrics::response_metrics(&t, &y, &options).map_err(fail)?)
    };
    value.map_err(|e| e.to_string())
}

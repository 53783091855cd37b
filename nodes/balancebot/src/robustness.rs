//! The robustness lab's command-line side: a job from the command line's configuration, run
//! with a progress bar and SIGINT handling into a results folder, and the summaries, tables and
//! plots of `balancebot sweep|montecarlo|roa|robustness|merge`. The runs, jobs, shards and
//! results files themselves are the `lab` crate's (no DDS, no command line).

use crate::format::utc_timestamp;
use crate::setup::{self, Choices};
use lab::config::{Configurator, NODES, Override};
use lab::engine::{self, Completion, Control};
use lab::job::{Axis, Job, Plan, Shard};
use lab::results::{self, Header, Record, Writer};
use lab::roa;
use lab::stats::{quantile, sorted, wilson_95};
use params::ParameterSet;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// The configuration the command line chose, as the lab's configurator.
pub fn configurator(choices: &Choices) -> Result<Configurator, String> {
    let setup = setup::load(choices).map_err(|e| e.to_string())?;
    Configurator::new(setup.parameters)
}

/// The nominal configuration as one parameter file per node (the results header keeps it).
pub fn snapshot(configurator: &Configurator) -> BTreeMap<String, String> {
    let base = configurator.base();
    NODES
        .iter()
        .filter(|n| base.has(n, ""))
        .map(|n| (n.to_string(), base.to_params_file(n)))
        .collect()
}

/// The configurator of a results file's job.
pub fn configurator_of(header: &Header) -> Result<Configurator, String> {
    let mut set = ParameterSet::new();
    for (node, text) in &header.configuration {
        set.load_str(text, &format!("the results header's {node} section"))
            .map_err(|e| e.to_string())?;
    }
    Configurator::new(set)
}

/// `bags/<what>-<UTC time>`.
pub fn default_dir(what: &str) -> PathBuf {
    PathBuf::from("bags").join(format!(
        "{what}-{}",
        utc_timestamp(std::time::SystemTime::now())
    ))
}

fn progress_bar(enabled: bool, total: u64, label: &str) -> indicatif::ProgressBar {
    use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
    let bar = ProgressBar::with_draw_target(
        Some(total),
        if enabled && std::io::stderr().is_terminal() {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    let style = ProgressStyle::with_template(&format!(
        "{label} [{{elapsed}}] {{bar:30}} {{pos}}/{{len}} runs, {{per_sec}}, ETA {{eta}}"
    ))
    .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    if !bar.is_hidden() {
        bar.enable_steady_tick(Duration::from_millis(200));
    }
    bar
}

/// How a job runs.
pub struct RunOptions {
    pub threads: Option<usize>,
    pub progress: bool,
}

/// Runs the header's runs into `jsonl` (new, or continued with `resume`), with a progress bar;
/// SIGINT/SIGTERM stop it after the runs in flight, the files valid, and it returns the
/// `Interrupted` error.
pub fn run_into(
    header: &Header,
    configurator: &Configurator,
    jsonl: &Path,
    resume: bool,
    options: &RunOptions,
) -> Result<(), String> {
    crate::interrupt::install().map_err(|e| format!("signal handlers: {e}"))?;
    let (mut writer, start) = if resume {
        let (found, extent) = results::scan(jsonl)?;
        if found != *header {
            return Err(format!("{}: its header is not this job's", jsonl.display()));
        }
        (
            Writer::resume(jsonl, header, extent.valid_bytes)?,
            header.first + extent.records,
        )
    } else {
        if let Some(dir) = jsonl.parent() {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        (Writer::create(jsonl, header)?, header.first)
    };
    let bar = progress_bar(options.progress, header.end - header.first, &header.kind);
    bar.set_position(start - header.first);
    let done = AtomicU64::new(0);
    let progress = |n: u64| {
        done.fetch_add(n, Ordering::Relaxed);
        bar.inc(n);
    };
    let stop = || crate::interrupt::received().is_some();
    let control = Control {
        progress: &progress,
        stop: &stop,
    };
    let completion = engine::execute(
        &header.job,
        configurator,
        start..header.end,
        options.threads,
        &control,
        &mut |records| {
            for r in records {
                writer.append(r)?;
            }
            writer.flush()
        },
    )?;
    writer.flush()?;
    bar.finish_and_clear();
    match completion {
        Completion::Done => Ok(()),
        Completion::Stopped { next } => {
            let signal = crate::interrupt::received().unwrap_or(2);
            Err(format!(
                "{}: stopped by {} after run {} of {}; the results so far are in {} — continue with --resume {}",
                header.kind,
                crate::interrupt::name(signal),
                next,
                header.end,
                jsonl.display(),
                jsonl.display()
            ))
        }
    }
}

/// The command that replays run `index` of `jsonl` exactly.
pub fn replay_command(jsonl: &Path, index: u64) -> String {
    format!("balancebot sim --run-of {}:{index}", jsonl.display())
}

/// Reads `FILE:INDEX`.
pub fn parse_run_of(text: &str) -> Result<(PathBuf, u64), String> {
    let (file, index) = text
        .rsplit_once(':')
        .ok_or_else(|| format!("--run-of '{text}': expected RESULTS.jsonl:INDEX"))?;
    let index: u64 = index
        .parse()
        .map_err(|_| format!("--run-of '{text}': '{index}' is not a run index"))?;
    Ok((PathBuf::from(file), index))
}

/// Run `index` of a results file, replayed exactly as the batch ran it: its record (as stored)
/// and its rows.
pub fn replay(
    jsonl: &Path,
    index: u64,
) -> Result<(Header, Record, lab::batch::Outcome, Vec<lab::batch::Row>), String> {
    let (header, records) = results::read(jsonl)?;
    let record = records
        .filter_map(Result::ok)
        .find(|r| r.index == index)
        .ok_or_else(|| {
            format!(
                "{}: no run {index} (this file holds runs {}..{} as far as it got)",
                jsonl.display(),
                header.first,
                header.end
            )
        })?;
    let configurator = configurator_of(&header)?;
    let spec = header.job.run(index)?;
    let prepared = engine::prepare(
        &configurator,
        &spec.controller,
        spec.sample,
        &spec.overrides,
    )?;
    let (outcome, rows) = lab::batch::replay(&prepared, &configurator)?;
    Ok((header, record, outcome, rows))
}

// ---------------------------------------------------------------------------------------------
// Summaries

/// The metrics a summary reports, with their unit and how a record gives them.
type Pick = fn(&lab::batch::Metrics) -> Option<f64>;
const SUMMARY_METRICS: [(&str, &str, Pick); 6] = [
    ("peak |θ|", "rad", |m| Some(m.tilt.peak_deviation.abs())),
    ("θ settling time", "s", |m| m.tilt.settling_time_s),
    ("peak |x|", "m", |m| Some(m.position.peak_deviation.abs())),
    ("θ IAE", "rad·s", |m| Some(m.tilt.iae)),
    ("peak |V|", "V", |m| Some(m.voltage.peak_abs_voltage_v)),
    ("time at the limit", "s", |m| {
        Some(m.voltage.saturated_time_s)
    }),
];

/// One controller's records, reduced.
#[derive(Default)]
struct Tally {
    runs: u64,
    survived: u64,
    errors: u64,
    values: Vec<Vec<f64>>,
    /// (index, failed, peak |θ|) of the worst runs
    worst: Vec<(u64, bool, f64)>,
}

const WORST: usize = 5;

impl Tally {
    fn add(&mut self, r: &Record) {
        if self.values.is_empty() {
            self.values = vec![Vec::new(); SUMMARY_METRICS.len()];
        }
        self.runs += 1;
        self.survived += u64::from(r.survived);
        self.errors += u64::from(r.error.is_some());
        if let Some(m) = &r.metrics {
            for (slot, (_, _, pick)) in self.values.iter_mut().zip(SUMMARY_METRICS) {
                if let Some(v) = pick(m) {
                    slot.push(v);
                }
            }
        }
        if r.error.is_none() {
            let peak = r
                .metrics
                .map_or(f64::INFINITY, |m| m.tilt.peak_deviation.abs());
            self.worst.push((r.index, !r.survived, peak));
            self.worst
                .sort_by(|a, b| b.1.cmp(&a.1).then(b.2.total_cmp(&a.2)).then(a.0.cmp(&b.0)));
            self.worst.truncate(WORST);
        }
    }
}

fn tallies(jsonl: &Path, header: &Header) -> Result<BTreeMap<String, Tally>, String> {
    let (_, records) = results::read(jsonl)?;
    let mut by: BTreeMap<String, Tally> = header
        .job
        .controllers
        .iter()
        .map(|c| (c.clone(), Tally::default()))
        .collect();
    for r in records {
        let r = r?;
        by.entry(r.controller.clone()).or_default().add(&r);
    }
    Ok(by)
}

fn fmt(v: Option<f64>) -> String {
    match v {
        None => "—".into(),
        Some(0.0) => "0".into(),
        Some(v) if v.abs() >= 100.0 => format!("{v:.1}"),
        Some(v) if v.abs() >= 0.01 => format!("{v:.4}"),
        Some(v) => format!("{v:.3e}"),
    }
}

fn title(name: &str) -> String {
    controller::Strategy::parse(name).map_or(name.to_uppercase(), |s| s.title().to_string())
}

/// The Monte Carlo summary: survival with its 95 % Wilson interval, median / p5 / p95 of each
/// metric, the worst runs with their replay command; markdown and a CSV.
pub fn montecarlo_summary(
    jsonl: &Path,
    header: &Header,
    command: &str,
) -> Result<(String, String), String> {
    let by = tallies(jsonl, header)?;
    let mut md = String::new();
    let mut csv = String::from("controller,runs,survived,survival_rate,wilson95_low,wilson95_high");
    for (name, unit, _) in SUMMARY_METRICS {
        for q in ["p5", "median", "p95"] {
            let _ = write!(csv, ",{} {q} ({unit})", name.replace(['|', ' '], "_"));
        }
    }
    csv.push('\n');
    let _ = writeln!(md, "Command: `{command}`\n");
    let _ = writeln!(
        md,
        "| controller | runs | survived | rate | 95 % Wilson |{}",
        SUMMARY_METRICS
            .iter()
            .map(|(n, u, _)| format!(" {n} ({u}) p5 / median / p95 |"))
            .collect::<String>()
    );
    let _ = writeln!(
        md,
        "|---|---|---|---|---|{}",
        "---|".repeat(SUMMARY_METRICS.len())
    );
    for (name, t) in &by {
        let rate = if t.runs > 0 {
            t.survived as f64 / t.runs as f64
        } else {
            0.0
        };
        let (lo, hi) = wilson_95(t.survived, t.runs);
        let _ = write!(
            md,
            "| {} | {} | {} | {:.1} % | {:.1}–{:.1} % |",
            title(name),
            t.runs,
            t.survived,
            100.0 * rate,
            100.0 * lo,
            100.0 * hi
        );
        let _ = write!(csv, "{name},{},{},{rate},{lo},{hi}", t.runs, t.survived);
        for values in &t.values {
            let s = sorted(values.clone());
            let q: Vec<Option<f64>> = [0.05, 0.5, 0.95].iter().map(|&p| quantile(&s, p)).collect();
            let _ = write!(md, " {} / {} / {} |", fmt(q[0]), fmt(q[1]), fmt(q[2]));
            for v in q {
                let _ = write!(csv, ",{}", v.map(|v| v.to_string()).unwrap_or_default());
            }
        }
        md.push('\n');
        csv.push('\n');
    }
    let _ = writeln!(
        md,
        "\nSurvived: never past the fall limit (`controller.safety.fall_tilt_limit_rad`) and θ back within its settling band (2 % of its peak) by the end. Quantiles over the runs that have the metric (a run that fell before the push has none; θ settling time is missing for a run that has not settled).\n"
    );
    let _ = writeln!(
        md,
        "Worst runs (failed first, then by peak |θ|), each with the command that replays it exactly:\n"
    );
    for (name, t) in &by {
        for (index, failed, peak) in &t.worst {
            // a run without metrics fell before the push (its peak ranks it first, as infinite)
            let peak = if peak.is_finite() {
                format!("peak |θ| {} rad", fmt(Some(*peak)))
            } else {
                "fell before the push".to_string()
            };
            let _ = writeln!(
                md,
                "- {} run {index}: {}, {peak} — `{}`",
                title(name),
                if *failed { "failed" } else { "survived" },
                replay_command(jsonl, *index)
            );
        }
    }
    if by.values().any(|t| t.errors > 0) {
        let _ = writeln!(
            md,
            "\nRuns that could not run (see their `error`): {}",
            by.iter()
                .map(|(n, t)| format!("{} {}", title(n), t.errors))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok((md, csv))
}

// ---------------------------------------------------------------------------------------------
// Plots

const FONT: &str = "sans-serif";

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

/// A line chart of `series` (label, points) as `stem.svg` and `stem.png` in `dir`.
pub fn line_chart(
    dir: &Path,
    stem: &str,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: Vec<(String, Vec<(f64, f64)>)>,
) -> Result<Vec<PathBuf>, String> {
    let chart = crate::plot::Chart {
        title,
        x_label,
        y_label,
        shaded: None,
        series: series
            .iter()
            .enumerate()
            .map(|(i, (label, points))| crate::plot::Series {
                label,
                colour: crate::plot::colour(i),
                points: points.clone(),
            })
            .collect(),
    };
    crate::plot::write_both(&chart, dir, stem).map(|(paths, _)| paths)
}

/// A heat map: cell (i, j) at `xs[i]`, `ys[j]` coloured by `value` (white → dark red), black
/// where the run failed, and the survival boundary drawn between surviving and failed cells.
pub struct HeatMap<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub xs: &'a [f64],
    pub ys: &'a [f64],
    /// `[i][j]`: the metric (None: no value) and survival.
    pub cells: &'a [Vec<(Option<f64>, bool)>],
    pub value_label: &'a str,
}

fn edges(v: &[f64]) -> Vec<f64> {
    if v.len() == 1 {
        return vec![v[0] - 0.5, v[0] + 0.5];
    }
    let mut e = vec![v[0] - 0.5 * (v[1] - v[0])];
    for w in v.windows(2) {
        e.push(0.5 * (w[0] + w[1]));
    }
    e.push(v[v.len() - 1] + 0.5 * (v[v.len() - 1] - v[v.len() - 2]));
    e
}

fn draw_heat<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    h: &HeatMap,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let fail = |e: DrawingAreaErrorKind<DB::ErrorType>| format!("plot {}: {e}", h.title);
    root.fill(&WHITE).map_err(fail)?;
    let (xe, ye) = (edges(h.xs), edges(h.ys));
    let (lo, hi) = h
        .cells
        .iter()
        .flatten()
        .filter(|c| c.1)
        .filter_map(|c| c.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{} — colour: {} (black: failed)", h.title, h.value_label),
            (FONT, 20),
        )
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(xe[0]..xe[xe.len() - 1], ye[0]..ye[ye.len() - 1])
        .map_err(fail)?;
    chart
        .configure_mesh()
        .x_desc(h.x_label)
        .y_desc(h.y_label)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .disable_mesh()
        .draw()
        .map_err(fail)?;
    for (i, column) in h.cells.iter().enumerate() {
        for (j, (value, survived)) in column.iter().enumerate() {
            let colour = if !survived {
                RGBColor(20, 20, 20)
            } else {
                let f = match value {
                    Some(v) if hi > lo => ((v - lo) / (hi - lo)).clamp(0.0, 1.0),
                    _ => 0.0,
                };
                RGBColor(255, (235.0 - 200.0 * f) as u8, (220.0 - 200.0 * f) as u8)
            };
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(xe[i], ye[j]), (xe[i + 1], ye[j + 1])],
                    colour.filled(),
                )))
                .map_err(fail)?;
        }
    }
    // the survival boundary: cell edges between a surviving and a failed cell
    let line = RGBColor(31, 119, 180).stroke_width(3);
    for i in 0..h.cells.len() {
        for j in 0..h.cells[i].len() {
            let s = h.cells[i][j].1;
            if i + 1 < h.cells.len() && h.cells[i + 1][j].1 != s {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(xe[i + 1], ye[j]), (xe[i + 1], ye[j + 1])],
                        line,
                    )))
                    .map_err(fail)?;
            }
            if j + 1 < h.cells[i].len() && h.cells[i][j + 1].1 != s {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(xe[i], ye[j + 1]), (xe[i + 1], ye[j + 1])],
                        line,
                    )))
                    .map_err(fail)?;
            }
        }
    }
    root.present().map_err(fail)?;
    Ok(())
}

/// The heat map as `stem.svg` and `stem.png` in `dir`.
pub fn heat_map(dir: &Path, stem: &str, h: &HeatMap) -> Result<Vec<PathBuf>, String> {
    register_font();
    let size = (900, 700);
    let svg_path = dir.join(format!("{stem}.svg"));
    let png_path = dir.join(format!("{stem}.png"));
    draw_heat(SVGBackend::new(&svg_path, size).into_drawing_area(), h)?;
    draw_heat(BitMapBackend::new(&png_path, size).into_drawing_area(), h)?;
    Ok(vec![svg_path, png_path])
}

// ---------------------------------------------------------------------------------------------
// Reports of a finished job

/// The summary and plots of a finished sweep or Monte Carlo in `dir`; returns the summary's
/// markdown.
pub fn finish(dir: &Path, jsonl: &Path, header: &Header, command: &str) -> Result<String, String> {
    match &header.job.plan {
        Plan::MonteCarlo { .. } => {
            let (md, csv) = montecarlo_summary(jsonl, header, command)?;
            write(&dir.join("summary.csv"), &csv)?;
            montecarlo_plots(dir, jsonl, header)?;
            let md = format!(
                "# Monte Carlo\n\n{md}\n![CDF of peak |θ|](cdf_peak_tilt.png)\n\n![CDF of the θ settling time](cdf_settling_time.png)\n"
            );
            write(&dir.join("summary.md"), &md)?;
            Ok(md)
        }
        Plan::Sweep { axes } => {
            let md = sweep_report(dir, jsonl, header, axes, command)?;
            write(&dir.join("summary.md"), &md)?;
            Ok(md)
        }
    }
}

fn write(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

fn montecarlo_plots(dir: &Path, jsonl: &Path, header: &Header) -> Result<(), String> {
    let by = tallies(jsonl, header)?;
    for (stem, what, unit, k) in [
        ("cdf_peak_tilt", "peak |θ|", "rad", 0usize),
        ("cdf_settling_time", "θ settling time", "s", 1),
    ] {
        let series = by
            .iter()
            .map(|(name, t)| {
                let s = sorted(t.values.get(k).cloned().unwrap_or_default());
                let n = t.runs.max(1) as f64;
                // the fraction of all runs at or below each value (runs without the value never are)
                let points = lab_cdf(&s, n);
                (title(name), points)
            })
            .collect();
        line_chart(
            dir,
            stem,
            &format!(
                "Monte Carlo: CDF of {what} ({} samples)",
                header.job.samples()
            ),
            &format!("{what} ({unit})"),
            "fraction of runs",
            series,
        )?;
    }
    Ok(())
}

/// Points of an empirical CDF of sorted `s` out of `n` runs (at most 400 points).
fn lab_cdf(s: &[f64], n: f64) -> Vec<(f64, f64)> {
    let step = (s.len() / 400).max(1);
    let mut points: Vec<(f64, f64)> = s
        .iter()
        .enumerate()
        .step_by(step)
        .map(|(i, &v)| (v, (i + 1) as f64 / n))
        .collect();
    if let Some(&last) = s.last() {
        points.push((last, s.len() as f64 / n));
    }
    points
}

fn sweep_report(
    dir: &Path,
    jsonl: &Path,
    header: &Header,
    axes: &[Axis],
    command: &str,
) -> Result<String, String> {
    let (_, records) = results::read(jsonl)?;
    let controllers = &header.job.controllers;
    // [controller][sample] → (peak |θ|, survived)
    let mut grid: Vec<Vec<(Option<f64>, bool)>> = vec![Vec::new(); controllers.len()];
    for r in records {
        let r = r?;
        let c = (r.index % controllers.len() as u64) as usize;
        grid[c].push((r.metrics.map(|m| m.tilt.peak_deviation.abs()), r.survived));
    }
    let mut md = format!("# Sweep\n\nCommand: `{command}`\n\n");
    let values: Vec<Vec<f64>> = axes.iter().map(Axis::values).collect();
    match axes.len() {
        1 => {
            let series = controllers
                .iter()
                .zip(&grid)
                .map(|(c, g)| {
                    let points = values[0]
                        .iter()
                        .zip(g)
                        .filter_map(|(&x, (v, _))| v.map(|v| (x, v)))
                        .collect();
                    (title(c), points)
                })
                .collect();
            line_chart(
                dir,
                "sweep_peak_tilt",
                &format!("Peak |θ| against {}", axes[0].name),
                &axes[0].name,
                "peak |θ| (rad)",
                series,
            )?;
            let series = controllers
                .iter()
                .zip(&grid)
                .enumerate()
                .map(|(i, (c, g))| {
                    // survival as 0/1, offset a little per controller so the lines do not hide each other
                    let points = values[0]
                        .iter()
                        .zip(g)
                        .map(|(&x, (_, s))| (x, if *s { 1.0 } else { 0.0 } + 0.02 * i as f64))
                        .collect();
                    (title(c), points)
                })
                .collect();
            line_chart(
                dir,
                "sweep_survival",
                &format!("Survival against {}", axes[0].name),
                &axes[0].name,
                "survived (1) / failed (0)",
                series,
            )?;
            let _ = writeln!(
                md,
                "![peak tilt](sweep_peak_tilt.png)\n\n![survival](sweep_survival.png)\n"
            );
            let _ = writeln!(
                md,
                "| controller | survives from | to | (of the swept {}..{}) |\n|---|---|---|---|",
                axes[0].start, axes[0].stop
            );
            for (c, g) in controllers.iter().zip(&grid) {
                let ok: Vec<f64> = values[0]
                    .iter()
                    .zip(g)
                    .filter(|(_, (_, s))| *s)
                    .map(|(&x, _)| x)
                    .collect();
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | |",
                    title(c),
                    fmt(ok.first().copied()),
                    fmt(ok.last().copied())
                );
            }
        }
        2 => {
            for (c, g) in controllers.iter().zip(&grid) {
                let (nx, ny) = (values[0].len(), values[1].len());
                let cells: Vec<Vec<(Option<f64>, bool)>> = (0..nx)
                    .map(|i| {
                        (0..ny)
                            .map(|j| g.get(i * ny + j).copied().unwrap_or((None, false)))
                            .collect()
                    })
                    .collect();
                let stem = format!("heatmap-{c}");
                heat_map(
                    dir,
                    &stem,
                    &HeatMap {
                        title: &format!("{}: peak |θ|", title(c)),
                        x_label: &axes[0].name,
                        y_label: &axes[1].name,
                        xs: &values[0],
                        ys: &values[1],
                        cells: &cells,
                        value_label: "peak |θ| (rad)",
                    },
                )?;
                let survived = g.iter().filter(|c| c.1).count();
                let _ = writeln!(
                    md,
                    "## {}\n\n{survived} of {} points survive.\n\n![{c}]({stem}.png)\n",
                    title(c),
                    g.len()
                );
            }
        }
        _ => {
            let _ = writeln!(
                md,
                "A sweep over {} keys: the records are in results.csv (plots are drawn for one or two keys).",
                axes.len()
            );
        }
    }
    Ok(md)
}

// ---------------------------------------------------------------------------------------------
// Regions of attraction

/// The region-of-attraction study's settings.
pub struct RoaOptions {
    pub controllers: Vec<String>,
    /// Largest initial tilt tried, rad.
    pub max_tilt_rad: f64,
    /// Tilt rates of the grid: ±this, rad/s.
    pub max_rate_rad_s: f64,
    pub grid: u64,
    /// Largest push tried, N, and the push durations of its grid, s.
    pub max_push_n: f64,
    pub push_durations: (f64, f64),
    pub tolerance: f64,
    pub threads: Option<usize>,
    pub progress: bool,
}

/// Runs a sweep job into memory and returns its records.
fn sweep_records(
    job: &Job,
    configurator: &Configurator,
    options: &RoaOptions,
    label: &str,
) -> Result<Vec<Record>, String> {
    let bar = progress_bar(options.progress, job.total(), label);
    let progress = |n: u64| bar.inc(n);
    let stop = || crate::interrupt::received().is_some();
    let mut out = Vec::new();
    let done = engine::execute(
        job,
        configurator,
        0..job.total(),
        options.threads,
        &Control {
            progress: &progress,
            stop: &stop,
        },
        &mut |r| {
            out.extend_from_slice(r);
            Ok(())
        },
    )?;
    bar.finish_and_clear();
    if done != Completion::Done {
        return Err(format!("{label}: stopped by a signal"));
    }
    Ok(out)
}

/// The region of attraction of each controller into `dir`: the numbers as markdown (returned)
/// and `roa.csv`, the maps and the overlay.
pub fn roa(
    dir: &Path,
    configurator: &Configurator,
    options: &RoaOptions,
    command: &str,
) -> Result<String, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let tilt_key = "plant_sim.initial_state.tilt_rad";
    let rate_key = "plant_sim.initial_state.tilt_rate_rad_s";
    let push_key = "disturbance.amplitude";
    let width_key = "disturbance.duration_s";
    let no_push = Override {
        node: "disturbance".into(),
        key: "amplitude".into(),
        value: 0.0,
    };
    let has_push = configurator
        .nominal()
        .disturbance
        .as_ref()
        .is_some_and(|d| d.amplitude.is_some() && d.duration_s.is_some());
    let o = |name: &str, value: f64| {
        let (node, key) = name.split_once('.').expect("a dotted key");
        Override {
            node: node.into(),
            key: key.into(),
            value,
        }
    };
    // bisection, one controller per thread
    use rayon::prelude::*;
    let bisections: Vec<Result<(roa::Bisection, Option<roa::Bisection>), String>> = options
        .controllers
        .par_iter()
        .map(|c| {
            let mut pool = lab::batch::Pool::default();
            let tilt = roa::bisect(0.0, options.max_tilt_rad, options.tolerance, |v| {
                let mut ov = vec![o(tilt_key, v)];
                if has_push {
                    ov.push(no_push.clone());
                }
                roa::survives(configurator, c, &ov, &mut pool)
            })?;
            let push = if has_push {
                Some(roa::bisect(
                    0.0,
                    options.max_push_n,
                    options.tolerance * options.max_push_n / options.max_tilt_rad.max(1e-9),
                    |v| roa::survives(configurator, c, &[o(push_key, v)], &mut pool),
                )?)
            } else {
                None
            };
            Ok((tilt, push))
        })
        .collect();
    let n = options.grid;
    let tilt_axis = Axis {
        name: tilt_key.into(),
        start: 0.0,
        stop: options.max_tilt_rad,
        count: n,
        log: false,
    };
    let rate_axis = Axis {
        name: rate_key.into(),
        start: -options.max_rate_rad_s,
        stop: options.max_rate_rad_s,
        count: n,
        log: false,
    };
    let mut state_job = Job::sweep(
        options.controllers.clone(),
        vec![tilt_axis.clone(), rate_axis.clone()],
        configurator,
    )?;
    if has_push {
        // the initial-state grid without the push: a sweep axis of one value
        if let Plan::Sweep { axes } = &mut state_job.plan {
            axes.push(Axis {
                name: push_key.into(),
                start: 0.0,
                stop: 0.0,
                count: 1,
                log: false,
            });
        }
    }
    let state_records = sweep_records(&state_job, configurator, options, "roa tilt×rate")?;
    let push_grid = if has_push {
        let amp = Axis {
            name: push_key.into(),
            start: 0.0,
            stop: options.max_push_n,
            count: n,
            log: false,
        };
        let width = Axis {
            name: width_key.into(),
            start: options.push_durations.0,
            stop: options.push_durations.1,
            count: n.min(10),
            log: false,
        };
        let job = Job::sweep(
            options.controllers.clone(),
            vec![amp.clone(), width.clone()],
            configurator,
        )?;
        Some((
            amp,
            width,
            sweep_records(&job, configurator, options, "roa push")?,
        ))
    } else {
        None
    };
    let cs = options.controllers.len();
    let mut md = format!("Command: `{command}`\n\n");
    let mut csv = String::from(
        "controller,largest_initial_tilt_rad_bisection,grid_edge_tilt_rad,largest_push_n_bisection,grid_edge_push_n,grid_step_tilt_rad,grid_step_push_n\n",
    );
    let _ = writeln!(
        md,
        "| controller | largest initial tilt (θ̇ = 0), bisection | grid | largest push ({} s), bisection | grid |\n|---|---|---|---|---|",
        configurator
            .nominal()
            .disturbance
            .as_ref()
            .and_then(|d| d.duration_s)
            .unwrap_or(0.0)
    );
    let tilt_values = tilt_axis.values();
    let rate_values = rate_axis.values();
    let mut overlay = Vec::new();
    let mut push_overlay = Vec::new();
    for (ci, c) in options.controllers.iter().enumerate() {
        let (tilt, push) = bisections[ci].clone()?;
        // the grid's zero-rate column (the middle rate when the count is odd)
        let zero = rate_values.iter().position(|&r| r.abs() < 1e-12);
        let cells: Vec<Vec<(Option<f64>, bool)>> = (0..n as usize)
            .map(|i| {
                (0..n as usize)
                    .map(|j| {
                        let r = &state_records[(i * n as usize + j) * cs + ci];
                        (r.metrics.map(|m| m.tilt.peak_deviation.abs()), r.survived)
                    })
                    .collect()
            })
            .collect();
        let grid_tilt = zero.and_then(|j| {
            let col: Vec<bool> = (0..n as usize).map(|i| cells[i][j].1).collect();
            roa::grid_edge(&tilt_values, &col)
        });
        // boundary per rate: the largest tilt up to which all survive
        let boundary: Vec<(f64, f64)> = (0..n as usize)
            .filter_map(|j| {
                let col: Vec<bool> = (0..n as usize).map(|i| cells[i][j].1).collect();
                roa::grid_edge(&tilt_values, &col).map(|t| (rate_values[j], t))
            })
            .collect();
        overlay.push((title(c), boundary));
        heat_map(
            dir,
            &format!("roa-{c}"),
            &HeatMap {
                title: &format!("{}: region of attraction (no push)", title(c)),
                x_label: "initial tilt (rad)",
                y_label: "initial tilt rate (rad/s)",
                xs: &tilt_values,
                ys: &rate_values,
                cells: &cells,
                value_label: "peak |θ| after the onset (rad)",
            },
        )?;
        let (mut grid_push, mut step_push) = (None, None);
        if let Some((amp, width, records)) = &push_grid {
            let (na, nw) = (amp.count as usize, width.count as usize);
            let amps = amp.values();
            let widths = width.values();
            step_push = Some(amps[1] - amps[0]);
            let pcells: Vec<Vec<(Option<f64>, bool)>> = (0..na)
                .map(|i| {
                    (0..nw)
                        .map(|j| {
                            let r = &records[(i * nw + j) * cs + ci];
                            (r.metrics.map(|m| m.tilt.peak_deviation.abs()), r.survived)
                        })
                        .collect()
                })
                .collect();
            let nominal_width = configurator
                .nominal()
                .disturbance
                .as_ref()
                .and_then(|d| d.duration_s);
            // the column of the scenario's own push duration (the nearest one)
            let nearest = nominal_width.and_then(|w| {
                (0..widths.len())
                    .min_by(|&a, &b| (widths[a] - w).abs().total_cmp(&(widths[b] - w).abs()))
            });
            if let Some(j) = nearest {
                let col: Vec<bool> = (0..na).map(|i| pcells[i][j].1).collect();
                grid_push = roa::grid_edge(&amps, &col);
            }
            let boundary: Vec<(f64, f64)> = (0..nw)
                .filter_map(|j| {
                    let col: Vec<bool> = (0..na).map(|i| pcells[i][j].1).collect();
                    roa::grid_edge(&amps, &col).map(|a| (widths[j], a))
                })
                .collect();
            push_overlay.push((title(c), boundary));
            heat_map(
                dir,
                &format!("roa-push-{c}"),
                &HeatMap {
                    title: &format!("{}: pushes survived", title(c)),
                    x_label: "push (N)",
                    y_label: "push duration (s)",
                    xs: &amps,
                    ys: &widths,
                    cells: &pcells,
                    value_label: "peak |θ| (rad)",
                },
            )?;
        }
        let _ = writeln!(
            md,
            "| {} | {} rad | {} rad | {} | {} |",
            title(c),
            fmt(tilt.estimate()),
            fmt(grid_tilt),
            push.and_then(|p| p.estimate())
                .map_or("—".into(), |v| format!("{} N", fmt(Some(v)))),
            grid_push.map_or("—".into(), |v| format!("{} N", fmt(Some(v)))),
        );
        let opt = |v: Option<f64>| v.map(|v| v.to_string()).unwrap_or_default();
        let _ = writeln!(
            csv,
            "{c},{},{},{},{},{},{}",
            opt(tilt.estimate()),
            opt(grid_tilt),
            opt(push.and_then(|p| p.estimate())),
            opt(grid_push),
            tilt_values[1] - tilt_values[0],
            opt(step_push)
        );
    }
    line_chart(
        dir,
        "roa_overlay",
        "Regions of attraction: the largest initial tilt survived, per initial tilt rate",
        "initial tilt rate (rad/s)",
        "largest initial tilt survived (rad)",
        overlay,
    )?;
    let _ = writeln!(
        md,
        "\nBisection to {} rad at zero rate; the grid is {n} × {n} over tilt 0..{} rad and rate ±{} rad/s (grid step {} rad), with no push. A run survives when it never passes the fall limit and θ is back within its settling band by the end.\n",
        options.tolerance,
        options.max_tilt_rad,
        options.max_rate_rad_s,
        fmt(Some(tilt_values[1] - tilt_values[0]))
    );
    let _ = writeln!(md, "![overlay](roa_overlay.png)\n");
    if !push_overlay.is_empty() {
        line_chart(
            dir,
            "roa_push_overlay",
            "The largest push survived, per push duration",
            "push duration (s)",
            "largest push survived (N)",
            push_overlay,
        )?;
        let _ = writeln!(md, "![push overlay](roa_push_overlay.png)\n");
    }
    for c in &options.controllers {
        let _ = writeln!(md, "![{c}](roa-{c}.png)");
    }
    write(&dir.join("roa.csv"), &csv)?;
    Ok(md)
}

/// Which shard of a job, from `--shard`.
pub fn shard(text: Option<&str>) -> Result<Option<Shard>, String> {
    text.map(Shard::parse).transpose()
}

/// Run `index` of a results file, replayed as `balancebot sim` shows a run: the setup it ran
/// with (the nominal configuration plus the run's values), the run (trajectory and the metrics
/// `sim` computes), and its stored record, which the replay is checked against.
pub fn replay_as_sim(
    jsonl: &Path,
    index: u64,
) -> Result<(crate::setup::Setup, crate::scenario::Run, Record), String> {
    let (header, record, outcome, rows) = replay(jsonl, index)?;
    let stored = (
        record.survived,
        record.fell_at_s,
        record.rows,
        record.metrics,
    );
    let again = (
        outcome.survived,
        outcome.fell_at_s,
        outcome.rows,
        outcome.metrics,
    );
    if stored != again {
        return Err(format!(
            "{}: run {index} replays differently from its record (another build of balancebot?)",
            jsonl.display()
        ));
    }
    let configurator = configurator_of(&header)?;
    let spec = header.job.run(index)?;
    let mut parameters = configurator.base().clone();
    for o in &spec.overrides {
        parameters
            .set_override(&o.node, &o.key, &o.value_text())
            .map_err(|e| e.to_string())?;
    }
    let config = configurator.configure(&spec.overrides)?;
    let run_section: crate::setup::RunConfig = parameters
        .read(crate::setup::RUN_NODE, "")
        .map_err(|e| e.to_string())?;
    let strategy = controller::Strategy::parse(&spec.controller)
        .ok_or_else(|| format!("unknown controller '{}'", spec.controller))?;
    let mut controller_config = config.controller.clone();
    controller_config.strategy = strategy;
    let setup = crate::setup::Setup {
        preset: format!("run {index} of {}", jsonl.display()),
        scenario: format!("run {index} of {}", jsonl.display()),
        parameters,
        plant: config.plant,
        controller: controller_config,
        disturbance: config.disturbance.clone(),
        run: run_section,
    };
    let (_, onset_s) = lab::batch::disturbance(&config)?;
    let trajectory = plant_sim::trajectory::Trajectory {
        samples: rows
            .iter()
            .map(|r| plant_sim::trajectory::Sample {
                time_s: r.time_s,
                state: r.state,
                commanded_voltage_v: r.commanded_voltage_v,
                applied_voltage_v: r.applied_voltage_v,
                disturbance: r.disturbance,
                controller_saturated: r.controller_saturated,
                plant_saturated: r.plant_saturated,
                rejected_non_finite_input: r.rejected_non_finite_input,
            })
            .collect(),
    };
    let metrics = crate::scenario::measure(&trajectory, onset_s, config.plant.voltage_limit());
    let run = crate::scenario::Run {
        strategy: Some(strategy),
        trajectory,
        disturbance_onset_s: onset_s,
        metrics,
    };
    Ok((setup, run, record))
}

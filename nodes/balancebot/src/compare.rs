//! `balancebot compare`: the paper's four-controller comparison as a report folder.
//!
//! Runs PD, LQR, SMC and FLC on one setup, over DDS with the node processes (lockstep, through
//! [`crate::launch::launch`]) or in-process ([`crate::scenario::execute`]) — the numbers are
//! the same either way — and writes, in one folder:
//!
//! - `report.md`: the setup, Tables 4 and 5 of this run beside the paper's values, the plots, and
//!   one sentence for each difference from the paper that the model explains, written from what
//!   this run measured;
//! - `table4_x.csv`, `table5_theta.csv`: this run's metrics beside the paper's (x in cm, θ in rad);
//! - `fig12_theta`, `fig12_x` (the paper's Fig. 12) and `voltage` (the control voltage, which the
//!   paper does not plot), each as `.svg` and `.png`;
//! - `trajectory-<controller>.csv` per controller, and with DDS `runs/<controller>/` (the
//!   launcher's parameter files, node logs and trajectory).

use crate::launch::{self, LaunchOptions, TimeMode};
use crate::metrics::{ResponseMetrics, SettlingBand};
use crate::model;
use crate::plot::{self, Chart, Series};
use crate::report::{self, Format, PaperRow};
use crate::scenario::{self, Run, RunMetrics};
use crate::setup::{self, Choices, Setup};
use controller::config::Strategy;
use controller::lqr::{self, LqrMode};
use disturbance::{Injection, ProfileKind};
use nalgebra::Matrix3;
use plant_sim::linearize::{self, Complex};
use plant_sim::params::PlantModel;
use std::fmt::Write as _;
use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How the four runs are made.
#[derive(Clone, Debug)]
pub enum Transport {
    /// The node processes over DDS, lockstep (as `balancebot run --time lockstep`).
    Dds {
        /// Directory holding the node binaries.
        bin_dir: PathBuf,
        /// How long the nodes of one run may take to find each other.
        discovery_timeout: Duration,
    },
    /// [`scenario::execute`] in this process.
    InProcess,
}

impl Transport {
    fn describe(&self) -> &'static str {
        match self {
            Transport::Dds { .. } => {
                "over DDS with the node processes (plant_sim, controller, disturbance), lockstep sim time"
            }
            Transport::InProcess => "in-process (the deterministic lockstep runner)",
        }
    }
}

/// What `balancebot compare` was asked to do.
#[derive(Clone, Debug)]
pub struct CompareOptions {
    pub transport: Transport,
    /// The report folder; created (with its parents) if missing.
    pub out_dir: PathBuf,
    /// Show a progress bar on stderr (it is hidden anyway when stderr is not a terminal).
    pub progress: bool,
    /// The command line, for the report.
    pub command_line: String,
}

/// A finished comparison.
#[derive(Debug)]
pub struct Comparison {
    /// PD, LQR, SMC, FLC, in the paper's column order.
    pub runs: Vec<Run>,
    /// Wall time of each run.
    pub wall_times: Vec<Duration>,
    pub out_dir: PathBuf,
    /// Every file written, in the report folder.
    pub files: Vec<PathBuf>,
}

/// `bags/compare-<scenario>-<plant>-<UTC timestamp>`.
pub fn default_out_dir(setup: &Setup) -> PathBuf {
    PathBuf::from("bags").join(format!(
        "compare-{}-{}-{}",
        scenario_stem(setup),
        setup.plant.model.name(),
        utc_timestamp(std::time::SystemTime::now())
    ))
}

fn scenario_stem(setup: &Setup) -> String {
    Path::new(&setup.scenario)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scenario".into())
}

/// `YYYYMMDDTHHMMSSZ` (UTC).
pub fn utc_timestamp(time: std::time::SystemTime) -> String {
    let seconds = time
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rest) = (seconds.div_euclid(86_400), seconds.rem_euclid(86_400));
    // civil-from-days (H. Hinnant's algorithm)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}T{:02}{:02}{:02}Z",
        rest / 3600,
        rest / 60 % 60,
        rest % 60
    )
}

fn progress_bar(enabled: bool, transport: &Transport) -> indicatif::ProgressBar {
    use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
    let bar = ProgressBar::with_draw_target(
        Some(Strategy::ALL.len() as u64),
        if enabled && std::io::stderr().is_terminal() {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    let style =
        ProgressStyle::with_template("{spinner} compare [{elapsed}] {bar:24} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar.set_prefix(match transport {
        Transport::Dds { .. } => "DDS",
        Transport::InProcess => "in-process",
    });
    if !bar.is_hidden() {
        bar.enable_steady_tick(Duration::from_millis(120));
    }
    bar
}

/// Runs the four controllers; returns the runs (PD, LQR, SMC, FLC) and their wall times.
pub fn run_controllers(
    setup: &Setup,
    transport: &Transport,
    out_dir: &Path,
    progress: bool,
) -> Result<(Vec<Run>, Vec<Duration>), String> {
    let bar = progress_bar(progress, transport);
    let mut runs = Vec::new();
    let mut wall_times = Vec::new();
    for strategy in Strategy::ALL {
        let name = strategy.name().to_uppercase();
        bar.set_message(match transport {
            Transport::Dds { .. } => format!("{name} over DDS"),
            Transport::InProcess => format!("{name} in-process"),
        });
        let started = Instant::now();
        let run = match transport {
            Transport::InProcess => scenario::execute(setup, Some(strategy), None),
            Transport::Dds {
                bin_dir,
                discovery_timeout,
            } => {
                let options = LaunchOptions {
                    strategy,
                    time: TimeMode::Lockstep,
                    plant: launch::PlantSide::Sim,
                    run_dir: out_dir.join("runs").join(strategy.name()),
                    discovery_timeout: *discovery_timeout,
                    bin_dir: bin_dir.clone(),
                    // the launcher records each run as a rosbag2 bag in the report folder
                    bag_dir: Some(out_dir.join("bags").join(strategy.name())),
                };
                launch::launch(setup, &options)
            }
        };
        // a comparison is of metrics: a run without them (a duration that ends before the
        // disturbance's onset) stops it here, before any report is written
        let checked = run.and_then(|run| {
            let measured = run.measured().map(|_| ());
            measured.map(|()| run)
        });
        let run = match checked {
            Ok(run) => run,
            Err(e) => {
                bar.abandon();
                return Err(format!("{name}: {e}"));
            }
        };
        wall_times.push(started.elapsed());
        runs.push(run);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok((runs, wall_times))
}

/// The metrics of a run of a comparison: [`run_controllers`] has checked that every run has them.
fn metrics_of(run: &Run) -> &RunMetrics {
    run.metrics
        .as_ref()
        .expect("run_controllers returns measured runs only")
}

/// Runs the comparison and writes the report folder.
pub fn compare(setup: &Setup, options: &CompareOptions) -> Result<Comparison, String> {
    std::fs::create_dir_all(&options.out_dir)
        .map_err(|e| format!("{}: {e}", options.out_dir.display()))?;
    let (runs, wall_times) = run_controllers(
        setup,
        &options.transport,
        &options.out_dir,
        options.progress,
    )?;
    let files = write_report(setup, &runs, &wall_times, options)?;
    Ok(Comparison {
        runs,
        wall_times,
        out_dir: options.out_dir.clone(),
        files,
    })
}

/// A paper table: [`report::PAPER_TABLE_4`] or [`report::PAPER_TABLE_5`].
pub type PaperTable = [PaperRow];

/// The paper's Tables 4 (x) and 5 (θ). Their columns are PD, LQR, SMC, FLC, so they only line up
/// with `runs` when those are the four controllers in that order.
pub fn paper_tables(runs: &[Run]) -> Result<(&'static PaperTable, &'static PaperTable), String> {
    let strategies: Vec<Option<Strategy>> = runs.iter().map(|r| r.strategy).collect();
    if strategies != Strategy::ALL.map(Some) {
        return Err(
            "the paper's tables need the four controllers, in the order PD, LQR, SMC, FLC".into(),
        );
    }
    Ok((&report::PAPER_TABLE_4, &report::PAPER_TABLE_5))
}

fn paper_value(table: &PaperTable, metric: &str, column: usize) -> Option<f64> {
    table
        .iter()
        .find(|row| row.metric.starts_with(metric))
        .map(|row| row.values[column])
}

/// Which signal a table is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TableSignal {
    /// Table 4, x in cm.
    Position,
    /// Table 5, θ in rad.
    Tilt,
}

impl TableSignal {
    fn metrics(self, run: &Run) -> &ResponseMetrics {
        match self {
            TableSignal::Position => &metrics_of(run).position,
            TableSignal::Tilt => &metrics_of(run).tilt,
        }
    }

    fn unit(self) -> &'static str {
        match self {
            TableSignal::Position => "cm",
            TableSignal::Tilt => "rad",
        }
    }

    fn scale(self) -> f64 {
        match self {
            TableSignal::Position => 100.0,
            TableSignal::Tilt => 1.0,
        }
    }
}

fn number(value: Option<f64>) -> String {
    match value {
        Some(v) if v.is_finite() => {
            let text = format!("{:.6}", v + 0.0);
            let text = text.trim_end_matches('0').trim_end_matches('.').to_string();
            if text == "-0" { "0".into() } else { text }
        }
        _ => String::new(),
    }
}

/// `table4_x.csv` / `table5_theta.csv`: one row per metric; per controller this run's value
/// and the paper's (empty where the paper has none, or where the signal did not settle).
pub fn table_csv(runs: &[Run], paper: &PaperTable, signal: TableSignal) -> String {
    let u = signal.unit();
    let s = signal.scale();
    let mut out = String::from("metric,unit");
    for run in runs {
        let _ = write!(out, ",{0},{0}_paper", run.label());
    }
    out.push('\n');
    type Row = (
        &'static str,
        &'static str,
        String,
        fn(&ResponseMetrics, f64) -> Option<f64>,
    );
    let rows: [Row; 11] = [
        ("rise_time", "rise time", "s".into(), |m, _| m.rise_time_s),
        ("settling_time", "settling time", "s".into(), |m, _| {
            m.settling_time_s
        }),
        (
            "steady_state_error",
            "steady-state error",
            u.into(),
            |m, s| Some(m.steady_state_error * s),
        ),
        ("upper_limit", "upper limit", u.into(), |m, s| {
            Some(m.upper_limit * s)
        }),
        ("lower_limit", "lower limit", u.into(), |m, s| {
            Some(m.lower_limit * s)
        }),
        ("peak_deviation", "", u.into(), |m, s| {
            Some(m.peak_deviation * s)
        }),
        ("peak_time", "", "s".into(), |m, _| Some(m.peak_time_s)),
        ("overshoot", "", "%".into(), |m, _| {
            Some(m.overshoot_percent)
        }),
        ("iae", "", format!("{u}*s"), |m, s| Some(m.iae * s)),
        ("ise", "", format!("{u}^2*s"), |m, s| Some(m.ise * s * s)),
        ("itae", "", format!("{u}*s^2"), |m, s| Some(m.itae * s)),
    ];
    for (key, paper_name, unit, get) in rows {
        let _ = write!(out, "{key},{unit}");
        for (j, run) in runs.iter().enumerate() {
            let ours = get(signal.metrics(run), s);
            let theirs = if paper_name.is_empty() {
                None
            } else {
                paper_value(paper, paper_name, j)
            };
            let _ = write!(out, ",{},{}", number(ours), number(theirs));
        }
        out.push('\n');
    }
    out
}

fn series_of<'a>(
    runs: &'a [Run],
    names: &'a [String],
    get: fn(&Run) -> Vec<f64>,
) -> Vec<Series<'a>> {
    runs.iter()
        .zip(names)
        .enumerate()
        .map(|(i, (run, name))| Series {
            label: name.as_str(),
            colour: plot::COLOURS[i % plot::COLOURS.len()],
            points: run.trajectory.times_s().into_iter().zip(get(run)).collect(),
        })
        .collect()
}

fn disturbance_span(setup: &Setup) -> Option<(f64, f64, String)> {
    let d = setup.disturbance.as_ref()?;
    if d.profile != ProfileKind::Pulse {
        return None;
    }
    let start = d.start_s?;
    let duration = d.duration_s?;
    let amplitude = d.amplitude.unwrap_or(0.0);
    Some((
        start,
        start + duration,
        format!(
            "impulse: {} {} for {} s",
            trim(amplitude),
            d.injection.unit(),
            trim(duration)
        ),
    ))
}

fn trim(v: f64) -> String {
    number(Some(v))
}

/// A paper value as printed, with a real minus sign.
fn paper_number(v: f64) -> String {
    trim(v).replace('-', "−")
}

/// Writes the plots; returns their files and one note per clipped series.
fn write_plots(
    setup: &Setup,
    runs: &[Run],
    dir: &Path,
) -> Result<(Vec<PathBuf>, Vec<String>), String> {
    let names: Vec<String> = runs.iter().map(|r| r.label().to_uppercase()).collect();
    let span = disturbance_span(setup);
    let shaded = span.as_ref().map(|(a, b, l)| (*a, *b, l.as_str()));
    let title_tail = format!(
        "{} plant, preset {}",
        setup.plant.model.name(),
        setup.preset
    );
    let charts = [
        (
            "fig12_theta",
            format!("Tilt θ(t) after the impulse ({title_tail})"),
            "tilt θ (rad)",
            series_of(runs, &names, |r| r.trajectory.tilts_rad()),
        ),
        (
            "fig12_x",
            format!("Position x(t) after the impulse ({title_tail})"),
            "position x (cm)",
            series_of(runs, &names, |r| {
                r.trajectory
                    .positions_m()
                    .iter()
                    .map(|x| x * 100.0)
                    .collect()
            }),
        ),
        (
            "voltage",
            format!("Control voltage V(t) ({title_tail})"),
            "motor voltage V (V)",
            series_of(runs, &names, |r| r.trajectory.applied_voltages_v()),
        ),
    ];
    let mut files = Vec::new();
    let mut notes = Vec::new();
    for (stem, title, y_label, series) in charts {
        let chart = Chart {
            title: &title,
            x_label: "time t (s)",
            y_label,
            shaded,
            series,
        };
        let (written, drawn) = plot::write_both(&chart, dir, stem)?;
        files.extend(written);
        for (label, lo, hi) in drawn.clipped {
            notes.push(format!(
                "In `{stem}`, {label} is clipped at the plot's edge so that the other three stay readable: it spans {} to {} {} (the axis shows {} to {}).",
                trim_3(lo),
                trim_3(hi),
                y_label.rsplit_once('(').map(|(_, u)| u.trim_end_matches(')')).unwrap_or(""),
                trim_3(drawn.y_range.0),
                trim_3(drawn.y_range.1)
            ));
        }
    }
    Ok((files, notes))
}

fn trim_3(v: f64) -> String {
    let text = format!("{:.3}", v + 0.0);
    if text == "-0.000" {
        "0.000".into()
    } else {
        text
    }
}

fn eigen_list(values: &[Complex]) -> String {
    let mut sorted = values.to_vec();
    sorted.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
    let mut parts = Vec::new();
    let mut i = 0;
    while i < sorted.len() {
        let c = sorted[i];
        if c.im.abs() < 1e-9 {
            parts.push(signed(c.re, 4));
            i += 1;
        } else {
            parts.push(format!("{} ± {}j", signed(c.re, 4), sig(c.im.abs(), 4)));
            // skip the conjugate
            i += 2;
        }
    }
    format!("{{{}}}", parts.join(", "))
}

/// `v` with `digits` significant digits, minus sign as −.
fn sig(v: f64, digits: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return "0".into();
    }
    let magnitude = v.abs().log10().floor() as i32;
    let decimals = (digits as i32 - 1 - magnitude).max(0) as usize;
    format!("{:.*}", decimals, v).replace('-', "−")
}

fn signed(v: f64, digits: usize) -> String {
    if v > 0.0 {
        format!("+{}", sig(v, digits))
    } else {
        sig(v, digits)
    }
}

fn cm(v_m: f64) -> String {
    format!("{} cm", sig_fixed(v_m * 100.0, 2))
}

fn sig_fixed(v: f64, decimals: usize) -> String {
    let text = format!("{:.*}", decimals, v + 0.0);
    let zero = format!("-{:.*}", decimals, 0.0);
    if text == zero {
        text[1..].to_string()
    } else {
        text.replace('-', "−")
    }
}

fn opt_s(v: Option<f64>) -> String {
    match v {
        Some(v) => format!("{} s", sig_fixed(v, 2)),
        None => "none within the run".into(),
    }
}

fn list_and(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} and {last}", init.join(", ")),
    }
}

fn position_loop_enabled(setup: &Setup, strategy: Strategy) -> bool {
    let c = &setup.controller;
    match strategy {
        Strategy::Pd => c.pd.position_loop.is_enabled(),
        Strategy::Smc => c.smc.position_loop.is_enabled(),
        Strategy::Flc => c.flc.position_loop.is_enabled(),
        Strategy::Lqr => true,
    }
}

/// Roots of `k1 s³ + k2 s² + k3 s + k4`.
fn cubic_roots(k: [f64; 4]) -> Vec<Complex> {
    if k[0] == 0.0 {
        return Vec::new();
    }
    let companion = Matrix3::new(
        -k[1] / k[0],
        -k[2] / k[0],
        -k[3] / k[0],
        1.0,
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
    );
    companion
        .complex_eigenvalues()
        .iter()
        .map(|c| Complex { re: c.re, im: c.im })
        .collect()
}

fn slowest(values: &[Complex]) -> Option<Complex> {
    values
        .iter()
        .copied()
        .filter(|c| c.re < 0.0)
        .min_by(|a, b| a.re.abs().total_cmp(&b.re.abs()))
}

/// One sentence per difference from the paper that the model explains, from this run's numbers.
pub fn differences(setup: &Setup, runs: &[Run]) -> Result<Vec<String>, String> {
    let (table4, table5) = paper_tables(runs)?;
    let column = |s: Strategy| Strategy::ALL.iter().position(|x| *x == s).unwrap_or(0);
    let run_of = |s: Strategy| runs.iter().find(|r| r.strategy == Some(s));
    let onset = runs.first().map(|r| r.disturbance_onset_s).unwrap_or(0.0);
    let window = setup.run.duration_s - onset;
    let mut out = Vec::new();

    // 1. the plant
    let linear = model::linear_model(setup)?;
    let own = eigen_list(&linearize::eigenvalues(&linear.a));
    let a5 = nalgebra::Matrix4::from_fn(|i, j| plant_sim::paper_linear::A5[i][j]);
    let paper_eigen = eigen_list(&linearize::eigenvalues(&a5));
    let table1 = setup::load(&Choices {
        plant: Some(PlantModel::Nonlinear),
        ..Choices::default()
    })
    .map_err(|e| e.to_string())
    .and_then(|s| model::linear_model(&s))
    .map(|m| eigen_list(&linearize::eigenvalues(&m.a)))?;
    out.push(match setup.plant.model {
        PlantModel::PaperLinear => format!(
            "The plant is the paper's eq. 5 as printed (open-loop eigenvalues {own} rad/s), which is not derivable from Table 1: eq. 1–2 made dimensionally consistent with Table 1's parameters linearise to {table1} rad/s, so this comparison runs on the paper's own model, with Table 3's gains mapped into balancebot's sign convention."
        ),
        PlantModel::Nonlinear => format!(
            "The plant is eq. 1–2 (dimensionally consistent form) with Table 1's parameters (linearised eigenvalues {own} rad/s), not the paper's eq. 5 ({paper_eigen} rad/s), which Table 1 does not produce; Table 3's gains do not fit this plant, so preset `{}` retunes every controller and the rows below are not Table 3's controllers.",
            setup.preset
        ),
    });

    // 2. the tilt-only controllers and x
    let tilt_only: Vec<Strategy> = [Strategy::Pd, Strategy::Smc, Strategy::Flc]
        .into_iter()
        .filter(|s| !position_loop_enabled(setup, *s))
        .collect();
    let drifting: Vec<Strategy> = tilt_only
        .iter()
        .copied()
        .filter(|s| run_of(*s).is_some_and(|r| metrics_of(r).position.settling_time_s.is_none()))
        .collect();
    if !drifting.is_empty() {
        let names: Vec<String> = drifting.iter().map(|s| s.name().to_uppercase()).collect();
        let ends: Vec<String> = drifting
            .iter()
            .filter_map(|s| run_of(*s))
            .map(|r| cm(metrics_of(r).position.steady_state_error))
            .collect();
        let papers: Vec<String> = drifting
            .iter()
            .filter_map(|s| paper_value(table4, "settling time", column(*s)))
            .map(|v| format!("{} s", trim(v)))
            .collect();
        out.push(format!(
            "{} regulate θ alone, as in the paper (no outer position loop), so nothing brings x back after the push: x ends the run at {} (mean of the last {} s) and never settles, where Table 4 gives settling times of {} and no steady-state error.",
            list_and(&names),
            list_and(&ends),
            trim(metrics_of(&runs[0]).position.options.steady_state_window_s),
            list_and(&papers)
        ));
    } else if tilt_only.is_empty() {
        out.push(format!(
            "Every controller of preset `{}` closes an outer position loop, which the paper's tilt-only PD, SMC and FLC do not have, so x returns to zero here because of that loop, not as the paper's controllers would.",
            setup.preset
        ));
    }

    // 3. the LQR gain
    let lqr_config = &setup.controller.lqr;
    let (k, reading) = match lqr_config.mode {
        LqrMode::Gain => (
            lqr_config.gain,
            "Table 3's LQR row used directly as the gain".to_string(),
        ),
        LqrMode::Weights => {
            let solution = lqr::solve_gain(&linear, &lqr_config.q_matrix(), lqr_config.r)
                .map_err(|e| format!("LQR design: {e}"))?;
            (
                solution.k,
                format!(
                    "The LQR gain solved for Q = diag({}), R = {}",
                    lqr_config
                        .q_diagonal
                        .iter()
                        .map(|v| trim(*v))
                        .collect::<Vec<_>>()
                        .join(", "),
                    trim(lqr_config.r)
                ),
            )
        }
    };
    let poles: Vec<Complex> = lqr::closed_loop_eigenvalues(&linear, &k)
        .into_iter()
        .map(|c| Complex { re: c.re, im: c.im })
        .collect();
    let k_text = k.iter().map(|v| sig(*v, 4)).collect::<Vec<_>>().join(", ");
    if let (Some(p), Some(run)) = (slowest(&poles), run_of(Strategy::Lqr)) {
        let tau = 1.0 / p.re.abs();
        let x = &metrics_of(run).position;
        let paper = paper_value(table4, "settling time", column(Strategy::Lqr))
            .map(|v| format!("{} s", trim(v)))
            .unwrap_or_default();
        out.push(if x.settling_time_s.is_none() {
            format!(
                "{reading}, K = [{k_text}], gives closed-loop poles {} rad/s; the slowest, {} rad/s, has a {} s time constant, so x does not settle in the {} s after the push (it is still at {} at the end; peak {} at {} s), where Table 4 gives {paper}.",
                eigen_list(&poles),
                sig(p.re, 3),
                sig(tau, 3),
                trim(window),
                cm(x.steady_state_error),
                cm(x.peak_deviation),
                sig_fixed(x.peak_time_s, 2),
            )
        } else {
            format!(
                "{reading}, K = [{k_text}], gives closed-loop poles {} rad/s (slowest time constant {} s); x's settling time after the push is {}, where Table 4 gives {paper}.",
                eigen_list(&poles),
                sig(tau, 3),
                opt_s(x.settling_time_s),
            )
        });
    }

    // 4. the SMC surface
    let smc = &setup.controller.smc;
    let roots = cubic_roots([smc.k1, smc.k2, smc.k3, smc.k4]);
    if let (Some(p), Some(run)) = (slowest(&roots), run_of(Strategy::Smc)) {
        let tau = 1.0 / p.re.abs();
        let theta = &metrics_of(run).tilt;
        let paper = paper_value(table5, "settling time", column(Strategy::Smc))
            .map(|v| format!("{} s", trim(v)))
            .unwrap_or_default();
        let surface = format!(
            "{} s³ + {} s² + {} s + {}",
            trim(smc.k1),
            trim(smc.k2),
            trim(smc.k3),
            trim(smc.k4)
        );
        out.push(if tau > window / 4.0 {
            format!(
                "The SMC surface {surface} (preset `{}`) has roots {}: once the sliding mode holds, the tilt returns with a ≈ {} s time constant, so θ is still {} rad at the end of the run (settling time: {}), where Table 5 gives {paper}.",
                setup.preset,
                eigen_list(&roots),
                sig(tau, 2),
                sig(theta.steady_state_error, 2),
                opt_s(theta.settling_time_s),
            )
        } else {
            format!(
                "The SMC surface {surface} (preset `{}`) has roots {} (slowest time constant {} s); θ's settling time after the push is {}, where Table 5 gives {paper}.",
                setup.preset,
                eigen_list(&roots),
                sig(tau, 2),
                opt_s(theta.settling_time_s),
            )
        });
    }

    // 5. the impulse
    if let Some(d) = setup
        .disturbance
        .as_ref()
        .filter(|d| d.profile != ProfileKind::None)
    {
        let injection = match d.injection {
            Injection::BodyForce => "a horizontal push on the body",
            Injection::PitchTorque => "a pitch torque on the body",
            Injection::Voltage => "a voltage added to the motor command",
            Injection::PositionOffset => "an offset of the position reference",
        };
        let amplitude = d.amplitude.unwrap_or(0.0);
        let mut sentence = format!(
            "The paper's \"impulse of 1 cm for 0.2 s\" (Fig. 10) does not say where it enters; this run reads it as {injection}: a {} of {} {}",
            d.profile.name(),
            trim(amplitude),
            d.injection.unit()
        );
        if let (Some(start), Some(duration)) = (d.start_s, d.duration_s) {
            let _ = write!(
                sentence,
                " for {} s from t = {} s",
                trim(duration),
                trim(start)
            );
            if d.injection == Injection::BodyForce && duration > 0.0 {
                let alpha = setup.plant.robot.alpha();
                let distance = amplitude * duration * duration / (2.0 * alpha);
                let _ = write!(
                    sentence,
                    ", the force that would move the translational mass α = {} kg by {} in {} s if nothing resisted (a position-reference pulse would leave the tilt-only PD unmoved)",
                    sig(alpha, 3),
                    cm(distance),
                    trim(duration)
                );
            }
        }
        sentence.push('.');
        out.push(sentence);
    }

    // 6. the settling band and rise time
    if let Some(first) = runs.first() {
        let options = &metrics_of(first).tilt.options;
        let band = match options.settling_band {
            SettlingBand::FractionOfPeak(f) => format!(
                "within {} % of its own peak deviation (e.g. ±{} rad for {}'s θ, ±{} for its x)",
                trim(f * 100.0),
                sig(metrics_of(first).tilt.settling_band, 2),
                first.label().to_uppercase(),
                cm(metrics_of(first).position.settling_band)
            ),
            SettlingBand::Absolute(a) => format!("within ±{} of zero (signal units)", trim(a)),
        };
        out.push(format!(
            "Times are measured from the disturbance onset (t = {} s): a signal has settled once it stays {band}, and its rise time runs from {} % to {} % of the peak deviation; the paper defines neither, and a band relative to the final value is undefined for a deviation that starts and ends at zero.",
            trim(first.disturbance_onset_s),
            trim(options.rise_time_limits.0 * 100.0),
            trim(options.rise_time_limits.1 * 100.0)
        ));
    }

    // 7. the Table 5 unit
    out.push(
        "Table 5 labels its limits in cm; they are tilt angles, and both columns here are in rad."
            .into(),
    );

    // 8. magnitudes
    let peaks: Vec<String> = Strategy::ALL
        .iter()
        .filter_map(|s| run_of(*s).map(|r| (s, r)))
        .map(|(s, r)| {
            let t = &metrics_of(r).tilt;
            format!(
                "{} {}/{} rad (paper {}/{})",
                s.name().to_uppercase(),
                signed(t.upper_limit, 2),
                signed(t.lower_limit, 2),
                paper_value(table5, "upper limit", column(*s))
                    .map(paper_number)
                    .unwrap_or_default(),
                paper_value(table5, "lower limit", column(*s))
                    .map(paper_number)
                    .unwrap_or_default(),
            )
        })
        .collect();
    out.push(match setup.plant.model {
        PlantModel::PaperLinear => format!(
            "Tables 4–5 do not follow from eq. 5 and Table 3 under any reading of the impulse tried (model notes), and this report does not tune the setup towards them, so the magnitudes differ: θ's upper/lower limits are {}.",
            list_and(&peaks)
        ),
        PlantModel::Nonlinear => format!(
            "With another plant and retuned gains the magnitudes are not comparable one to one (and Tables 4–5 do not follow even from eq. 5 and Table 3, model notes): θ's upper/lower limits are {}.",
            list_and(&peaks)
        ),
    });

    // 9. the FLC
    let flc = &setup.controller.flc;
    out.push(format!(
        "The FLC's membership functions and input scaling (Fig. 7–9) are not in the text: this run uses the `{}` rule table with errors scaled by {} /rad and {} s/rad and an output scale of {} V.",
        format!("{:?}", flc.rules).to_lowercase(),
        trim(flc.error_scale_per_rad),
        trim(flc.error_rate_scale_per_rad_s),
        trim(flc.output_scale_v)
    ));

    // 10. the actuator
    let peak_v: Vec<String> = runs
        .iter()
        .map(|r| {
            format!(
                "{} {} V",
                r.label().to_uppercase(),
                sig(metrics_of(r).voltage.peak_abs_voltage_v, 2)
            )
        })
        .collect();
    out.push(format!(
        "The paper gives no actuator limit and no voltage plot; {} and the peak |V| is {}.",
        match setup.plant.voltage_limit() {
            Some(limit) => format!("this run saturates the motor at ±{} V", trim(limit)),
            None => "this run has none".into(),
        },
        list_and(&peak_v)
    ));
    Ok(out)
}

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
        .map(|(r, t)| format!("{} {:.3} s", r.label().to_uppercase(), t.as_secs_f64()))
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
    for run in runs {
        let label = run.label();
        let how = setup
            .run
            .tuning
            .get(label)
            .map(String::as_str)
            .unwrap_or("not stated by the preset (its `balancebot.tuning` has no entry)");
        let _ = writeln!(out, "- {}: {how}.", label.to_uppercase());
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

/// Writes report.md, the two CSVs, the plots and the trajectories into `options.out_dir`.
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
    let (table4, table5) = paper_tables(runs)?;
    files.push(write(
        "table4_x.csv",
        &table_csv(runs, table4, TableSignal::Position),
    )?);
    files.push(write(
        "table5_theta.csv",
        &table_csv(runs, table5, TableSignal::Tilt),
    )?);
    for run in runs {
        files.push(write(
            &format!("trajectory-{}.csv", run.label()),
            &run.trajectory.to_csv(),
        )?);
    }
    let (plots, clip_notes) = write_plots(setup, runs, dir)?;
    files.extend(plots);
    let differences = differences(setup, runs)?;

    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Four-controller comparison: PD, LQR, SMC and FLC under the impulse\n"
    );
    let _ = writeln!(
        md,
        "Reproduces Tables 4–5 and Fig. 12 of *The Design of a Two-Wheeled Auto-Balancing Robot under Impulse Interruption*; this run's numbers stand beside the paper's, and every difference the model explains is listed below.\n"
    );
    md.push_str(&setup_section(setup, runs, wall_times, options));
    let _ = writeln!(md, "\n## Tables 4 and 5\n");
    md.push_str(&report::render(setup, runs, Format::Markdown)?);
    let _ = writeln!(
        md,
        "\nx in cm, θ in rad; — where the signal did not settle within the run. The same numbers as CSV: `table4_x.csv`, `table5_theta.csv` (ours beside the paper's).\n"
    );
    let _ = writeln!(md, "## Figures\n");
    let _ = writeln!(
        md,
        "Fig. 12 of the paper, θ(t) and x(t), and the control voltage V(t), which the paper does not plot; the shaded span is the impulse. Each as SVG and PNG.\n"
    );
    for (stem, alt) in [
        ("fig12_theta", "tilt θ(t)"),
        ("fig12_x", "position x(t)"),
        ("voltage", "control voltage V(t)"),
    ] {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_are_utc_calendar_dates() {
        let at = |s: u64| std::time::UNIX_EPOCH + Duration::from_secs(s);
        assert_eq!(utc_timestamp(at(0)), "19700101T000000Z");
        assert_eq!(utc_timestamp(at(951_782_400)), "20000229T000000Z");
        assert_eq!(utc_timestamp(at(1_767_225_599)), "20251231T235959Z");
    }

    #[test]
    fn cubic_roots_of_table_3_surface() {
        let roots = cubic_roots([3.2, 220.0, 20.0, 1.2]);
        let fast = roots.iter().map(|c| c.re).fold(0.0, f64::min);
        assert!((fast + 68.66).abs() < 0.05, "{roots:?}");
        let slow = slowest(&roots).unwrap();
        assert!((slow.re + 0.045).abs() < 0.002, "{roots:?}");
        assert!((slow.im.abs() - 0.058).abs() < 0.003, "{roots:?}");
    }

    #[test]
    fn significant_digits() {
        assert_eq!(sig(-0.02253, 3), "−0.0225");
        assert_eq!(sig(44.38, 3), "44.4");
        assert_eq!(signed(13.835, 4), "+13.84");
    }
}

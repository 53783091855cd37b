//! `balancebot compare`: the paper's controller comparison as a report folder.
//!
//! Runs every registered controller (the paper's PD, LQR, SMC and FLC, the MPC, and any a
//! binary registers; or the ones asked for) on one setup, over DDS with the node processes
//! (lockstep, through [`crate::launch::launch`]) or in-process ([`crate::scenario::execute`]) —
//! the numbers are the same either way — and writes, in one folder:
//!
//! - `report.md`: the setup and how each controller was tuned, Tables 4 and 5 of this run beside
//!   the paper's values, the figures, and one sentence for each difference from the paper that
//!   the model explains, written from what this run measured ([`narrative`]);
//! - `table4_x.csv`, `table5_theta.csv`: this run's metrics beside the paper's ([`tables`]);
//! - `fig12_theta`, `fig12_x` (the paper's Fig. 12) and `voltage` (the control voltage, which the
//!   paper does not plot), each as `.svg` and `.png` ([`figures`]);
//! - `trajectory-<controller>.csv` per controller, and with DDS `runs/<controller>/` (the
//!   launcher's parameter files, node logs and trajectory) and `bags/<controller>/`.

pub mod figures;
pub mod narrative;
pub mod report_md;
pub mod tables;

use crate::format::utc_timestamp;
use crate::launch::{self, LaunchOptions, TimeMode};
use crate::scenario::{self, Run, RunMetrics};
use crate::setup::Setup;
use controller::Strategy;
use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

pub use report_md::{repo_file, write_report};

/// How the runs are made.
#[derive(Clone, Debug)]
pub enum Transport {
    /// The node processes over DDS, lockstep (as `balancebot run --time lockstep`).
    Dds {
        /// Directory holding the node binaries.
        bin_dir: PathBuf,
        /// The controller node binary (default: `controller` in `bin_dir`): one built with
        /// extra controllers (`controller_node::run_with`) serves those too.
        controller_node: Option<PathBuf>,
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
    /// The controllers, in column order (`controller::registry::strategies()` for all).
    pub strategies: Vec<Strategy>,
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
    /// One run per strategy, in the order asked for.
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

fn progress_bar(enabled: bool, runs: usize) -> indicatif::ProgressBar {
    use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
    let bar = ProgressBar::with_draw_target(
        Some(runs as u64),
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
    if !bar.is_hidden() {
        bar.enable_steady_tick(Duration::from_millis(120));
    }
    bar
}

/// The metrics of a run of a comparison: [`run_controllers`] has checked that every run has them.
fn metrics_of(run: &Run) -> &RunMetrics {
    run.metrics
        .as_ref()
        .expect("run_controllers returns measured runs only")
}

/// Most control periods per controller a comparison takes: it keeps every controller's
/// trajectory for its plots and tables (72 bytes a sample, ≈ 144 MB each at the limit).
/// `balancebot sim` streams longer runs in flat memory.
pub const MAX_PERIODS_PER_RUN: f64 = 2e6;

/// Refuses a run longer than [`MAX_PERIODS_PER_RUN`] in one line naming
/// `balancebot.duration_s`, for a command that keeps whole trajectories: `why` says what it
/// keeps them for, `per` what the limit applies to (e.g. " per controller", or "").
pub fn check_kept_length(setup: &Setup, why: &str, per: &str) -> Result<(), String> {
    let period_s = setup.controller.control_period_s;
    let periods = (setup.run.duration_s / period_s).round();
    if periods > MAX_PERIODS_PER_RUN {
        return Err(format!(
            "parameter 'balancebot.duration_s': {why}, at most {} control periods{per} ({} s at this control period; got {} s = {} periods); `balancebot sim` streams longer runs",
            params::number(MAX_PERIODS_PER_RUN),
            params::number(MAX_PERIODS_PER_RUN * period_s),
            params::number(setup.run.duration_s),
            params::number(periods)
        ));
    }
    Ok(())
}

/// Runs `strategies` in order; returns the runs and their wall times.
pub fn run_controllers(
    setup: &Setup,
    strategies: &[Strategy],
    transport: &Transport,
    out_dir: &Path,
    progress: bool,
) -> Result<(Vec<Run>, Vec<Duration>), String> {
    check_kept_length(
        setup,
        "a comparison keeps every trajectory for its plots",
        " per controller",
    )?;
    let bar = progress_bar(progress, strategies.len());
    let mut runs = Vec::new();
    let mut wall_times = Vec::new();
    for &strategy in strategies {
        let name = strategy.title();
        bar.set_message(match transport {
            Transport::Dds { .. } => format!("{name} over DDS"),
            Transport::InProcess => format!("{name} in-process"),
        });
        let started = Instant::now();
        let run = match transport {
            Transport::InProcess => scenario::execute(setup, Some(strategy), None),
            Transport::Dds {
                bin_dir,
                controller_node,
                discovery_timeout,
            } => {
                let options = LaunchOptions {
                    strategy,
                    time: TimeMode::Lockstep,
                    plant: launch::PlantSide::Sim,
                    run_dir: out_dir.join("runs").join(strategy.name()),
                    discovery_timeout: *discovery_timeout,
                    bin_dir: bin_dir.clone(),
                    controller_node: controller_node.clone(),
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

/// Runs the comparison and writes the report folder.
pub fn compare(setup: &Setup, options: &CompareOptions) -> Result<Comparison, String> {
    if options.strategies.is_empty() {
        return Err("no controllers to compare".into());
    }
    std::fs::create_dir_all(&options.out_dir)
        .map_err(|e| format!("{}: {e}", options.out_dir.display()))?;
    let (runs, wall_times) = run_controllers(
        setup,
        &options.strategies,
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

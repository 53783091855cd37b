//! The robustness lab: many in-process runs of the closed loop, fast, on every core, and
//! across machines. No DDS and no I/O but the results files.
//!
//! - [`config`]: a run's configuration, the nominal one plus overrides of real parameter-file
//!   keys (`plant_sim.robot.pendulum_mass_kg`, `controller.lqr.r`, …), and the `lab` section
//!   (sensor bias and noise, control delay);
//! - [`batch`]: the runner, four runs across SIMD lanes ([`lanes`]), each controller behind the
//!   node's `Supervisor`; a run ends at its fall;
//! - [`metrics`]: a run's metrics, those of `balancebot analyze`, bit for bit;
//! - [`job`]: sweeps (grids over keys) and Monte Carlo (draws from an [`uncertainty`] file) as
//!   numbered runs, and shards of them;
//! - [`engine`]: a slice of a job on every core, records handed over in index order;
//! - [`results`]: JSON Lines and CSV files, resume, merge;
//! - [`roa`]: bisection for regions of attraction; [`stats`]: Wilson intervals, quantiles.
//!
//! The command line (`balancebot sweep|montecarlo|roa|robustness|merge`) is a thin layer over
//! this crate in `nodes/balancebot/src/cli/`, with the reports in `nodes/balancebot/src/lab_report.rs`.

pub mod batch;
pub mod config;
pub mod engine;
pub mod job;
pub mod lanes;
pub mod metrics;
pub mod results;
pub mod roa;
pub mod stats;
pub mod uncertainty;

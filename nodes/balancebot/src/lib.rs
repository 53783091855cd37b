//! balancebot's in-process core: configuration assembly, scenarios, the deterministic lockstep
//! runner, response metrics, model analysis and reports. No DDS here: tests and batch runs
//! drive it directly.

pub mod analyze;
pub mod bag_record;
pub mod cli;
pub mod compare;
pub mod format;
pub mod interrupt;
pub mod launch;
pub mod margins;
pub mod metrics;
pub mod model;
pub mod paper;
pub mod plot;
pub mod replay;
pub mod report;
pub mod robustness;
pub mod runner;
pub mod scenario;
pub mod setup;
pub mod tune;

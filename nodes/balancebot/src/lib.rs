//! balancebot's in-process core: scenarios, the deterministic lockstep runner and response metrics.

pub mod metrics;

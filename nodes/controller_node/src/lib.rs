//! balancebot's `controller` ROS 2 node: the controller library behind DDS, with run-time
//! strategy switching, bumpless transfer and a safety cutoff.
//!
//! - [`control_loop`] — one control period: the controller library's supervisor (safety gate,
//!   bumpless switching; the same code as the in-process runner) with the realtime node's
//!   stale-state hold and the status message (pure);
//! - [`run_config`] — the node's own `run.*` parameters;
//! - [`ros_params`] — the parameters as ROS 2 parameters (declare, validate, apply);
//! - [`node`] — endpoints and the lockstep / realtime loops;
//! - [`cli`] — the `--help` text.

pub mod cli;
pub mod control_loop;
pub mod node;
pub mod ros_params;
pub mod run_config;

use controller::registry::{self, ControllerKind};
use std::process::ExitCode;

/// The `controller` node binary: runs until SIGINT/SIGTERM/SIGHUP.
pub fn main() -> ExitCode {
    run_with(&[])
}

/// The controller node with `extra` controllers registered first: a crate with controllers of
/// its own gets the whole node for them (parameters, `set_strategy`, bumpless switching, the
/// safety cutoff, watchdogs, status) from a two-line `main` (see `docs/adding-a-controller.md`).
pub fn run_with(extra: &[&'static dyn ControllerKind]) -> ExitCode {
    for kind in extra {
        if let Err(e) = registry::register(*kind) {
            rosnode::errln!("controller: {e}");
            return ExitCode::FAILURE;
        }
    }
    match node::run() {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            rosnode::errln!("controller: {e}");
            ExitCode::FAILURE
        }
    }
}

//! balancebot's `controller` ROS 2 node: the controller library behind DDS, with run-time
//! strategy switching, bumpless transfer and a safety cutoff.
//!
//! - [`switching`] — the active controller and the bumpless transfer between strategies (pure);
//! - [`safety_gate`] — when the motors may be driven (fall latch, non-finite and stale state);
//! - [`control_loop`] — one control period and the status message (pure);
//! - [`run_config`] — the node's own `run.*` parameters;
//! - [`ros_params`] — the parameters as ROS 2 parameters (declare, validate, apply);
//! - [`node`] — endpoints and the lockstep / realtime loops;
//! - [`cli`] — the `--help` text.

pub mod cli;
pub mod control_loop;
pub mod node;
pub mod ros_params;
pub mod run_config;
pub mod safety_gate;
pub mod switching;

//! The `hw_bridge` ROS 2 node and the `mcu_emulator` binary: I/O shells over the `hw_bridge` core.
//!
//! - [`config`]: the bridge's parameters (`port`, `estimator`, `safety.*`, `run.*`, …) and `--help`;
//! - [`link`]: the serial port (open, raw reads with a short timeout, whole-frame writes);
//! - [`status`]: fault events as `BridgeStatus` bits and log lines;
//! - [`bridge`]: the node's loop: frames → estimator → `state`/`imu`/`joint_states`,
//!   `voltage_command` → safety supervisor → motor frames;
//! - [`emulator_app`]: the emulator binary: a pseudo-terminal, `McuEmulator` in real time, the
//!   truth and latency CSVs.
//!
//! Protocol: `docs/protocol.md`. Topics, types and QoS are plant_sim's (`rosnode::topics`), so
//! the controller cannot tell the two apart.

pub mod bridge;
pub mod config;
pub mod emulator_app;
pub mod link;
pub mod status;

/// Parses `std::env::args()`, runs the bridge, and turns failures into one stderr line and exit
/// code 1.
pub fn bridge_main() -> std::process::ExitCode {
    match bridge::run(std::env::args().collect()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            rosnode::errln!("hw_bridge: {error}");
            std::process::ExitCode::FAILURE
        }
    }
}

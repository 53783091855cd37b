//! The `mcu_emulator` binary: the robot's microcontroller on a pseudo-terminal (see `emulator_app`).

fn main() -> std::process::ExitCode {
    hw_bridge_node::emulator_app::main_with_env_args()
}

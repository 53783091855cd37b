//! The `plant_sim` node binary; everything but the exit code lives in the library.

fn main() -> std::process::ExitCode {
    plant_sim_node::main_with_env_args()
}

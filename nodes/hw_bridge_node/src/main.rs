//! The `hw_bridge` node binary; everything but the exit code lives in the library.

fn main() -> std::process::ExitCode {
    hw_bridge_node::bridge_main()
}

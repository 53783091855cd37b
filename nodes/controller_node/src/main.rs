//! The `controller` binary: see `controller --help` and the `controller_node` library.

fn main() -> std::process::ExitCode {
    controller_node::main()
}

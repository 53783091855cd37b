//! The `controller` binary: see `controller --help` and the `controller_node` library.

use std::process::ExitCode;

fn main() -> ExitCode {
    match controller_node::node::run() {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            rosnode::errln!("controller: {e}");
            ExitCode::FAILURE
        }
    }
}

//! The controller node with the pole-placement controller:
//! `controller-pp --ros-args -p strategy:=pole-placement`.

fn main() -> std::process::ExitCode {
    controller_node::run_with(&[&custom_controller::POLE_PLACEMENT])
}

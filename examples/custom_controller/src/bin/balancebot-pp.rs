//! `balancebot` with the pole-placement controller: `balancebot-pp sim --controller pole-placement`.

fn main() -> std::process::ExitCode {
    balancebot::cli::main_with(&[&custom_controller::POLE_PLACEMENT])
}

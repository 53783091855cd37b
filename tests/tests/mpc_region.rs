//! The MPC plans for the 12 V limit where the LQR's law is clipped, on the Table-1 nonlinear
//! plant (preset `nonlinear-12v`, the same weights for both): from rest, displaced from the
//! point both regulate to, the largest displacement each comes back from (by bisection), and
//! the largest initial lean. The MPC's displacement region is several times the LQR's; its lean
//! region is not smaller (both are bounded by what 12 V can do against gravity).

use balancebot::scenario;
use balancebot::setup::{self, Choices};
use controller::Strategy;

/// Whether `strategy` brings the robot back from `initial` (`KEY:=VALUE` overrides of the
/// initial state): never past the 0.8 rad fall limit, and within 5 mrad at the end.
fn recovers(strategy: Strategy, initial: &str) -> bool {
    let setup = setup::load(&Choices {
        scenario: Some("quiet".into()),
        overrides: vec![initial.to_string(), "balancebot.duration_s:=8".into()],
        ..Choices::default()
    })
    .expect("built-in configuration");
    let run = scenario::execute(&setup, Some(strategy), None).expect("run");
    let samples = &run.trajectory.samples;
    let upright = samples.iter().all(|s| s.state.tilt_rad.abs() < 0.8);
    let last = samples.last().expect("samples").state;
    upright && last.tilt_rad.abs() < 0.005 && last.position_m.abs() < 0.05
}

/// The largest value in `[0, high]` (to `step`) from which `strategy` recovers, by bisection.
fn largest(strategy: Strategy, key: &str, high: f64, step: f64) -> f64 {
    let (mut low, mut high) = (0.0, high);
    assert!(recovers(strategy, &format!("{key}:={low:?}")));
    while high - low > step {
        let mid = 0.5 * (low + high);
        if recovers(strategy, &format!("{key}:={mid:?}")) {
            low = mid;
        } else {
            high = mid;
        }
    }
    low
}

#[test]
fn the_mpc_comes_back_from_several_times_the_displacement_the_clipped_lqr_does() {
    let key = "plant_sim.initial_state.position_m";
    let lqr = largest(Strategy::LQR, key, 4.0, 0.02);
    let mpc = largest(Strategy::MPC, key, 4.0, 0.02);
    eprintln!("largest displacement recovered from: LQR {lqr:.2} m, MPC {mpc:.2} m");
    assert!(lqr > 0.1, "the LQR recovers from {lqr} m only");
    assert!(mpc > 2.0 * lqr, "MPC {mpc} m against LQR {lqr} m");
}

#[test]
fn the_mpc_comes_back_from_at_least_the_lean_the_clipped_lqr_does() {
    let key = "plant_sim.initial_state.tilt_rad";
    let lqr = largest(Strategy::LQR, key, 0.5, 0.002);
    let mpc = largest(Strategy::MPC, key, 0.5, 0.002);
    eprintln!("largest lean recovered from: LQR {lqr:.3} rad, MPC {mpc:.3} rad");
    assert!(lqr > 0.2, "{lqr}");
    assert!(mpc >= lqr, "MPC {mpc} rad against LQR {lqr} rad");
}

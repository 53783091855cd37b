//! Every registered controller (the paper's four and the MPC), with the preset meant for its
//! plant, keeps both plants up from a 0.1 rad tilt and under the paper's impulse, and brings the
//! tilt back into the band.
//!
//! The band is absolute, ±2 mrad (0.11°): a band relative to the peak is meaningless when the
//! peak itself is a fraction of a milliradian. Table 3's SMC on eq. 5 returns with a ≈ 22 s time
//! constant (its surface polynomial 3.2 s³ + 220 s² + 20 s + 1.2 has roots −68.7 and
//! −0.045 ± 0.058j), so its runs are given 150 s instead of 10 s.

use balancebot::metrics::{self, ResponseMetrics, ResponseOptions, SettlingBand};
use balancebot::scenario::{self, Run};
use balancebot::setup::{self, Choices};
use controller::Strategy;
use plant_sim::params::PlantModel;

/// Far below the 0.8 rad fall limit and the small-angle range of the linear model.
const MAX_TILT_RAD: f64 = 0.35;
const TILT_BAND_RAD: f64 = 0.002;

fn duration_s(plant: PlantModel, strategy: Strategy) -> f64 {
    if plant == PlantModel::PaperLinear && strategy == Strategy::SMC {
        150.0
    } else {
        10.0
    }
}

fn run(plant: PlantModel, scenario_name: &str, strategy: Strategy) -> (setup::Setup, Run) {
    let setup = setup::load(&Choices {
        plant: Some(plant),
        scenario: Some(scenario_name.to_string()),
        overrides: vec![format!(
            "balancebot.duration_s:={}",
            duration_s(plant, strategy)
        )],
        ..Choices::default()
    })
    .expect("built-in configuration");
    let run = scenario::execute(&setup, Some(strategy), None).expect("run");
    (setup, run)
}

fn banded(run: &Run, values: Vec<f64>, band: f64) -> ResponseMetrics {
    let options = ResponseOptions {
        t0_s: run.disturbance_onset_s,
        settling_band: SettlingBand::Absolute(band),
        ..ResponseOptions::default()
    };
    metrics::response_metrics(&run.trajectory.times_s(), &values, &options).unwrap()
}

fn check(plant: PlantModel, scenario_name: &str) {
    let mut failures = Vec::new();
    for strategy in controller::registry::strategies() {
        let (setup, run) = run(plant, scenario_name, strategy);
        let tilt = &banded(&run, run.trajectory.tilts_rad(), TILT_BAND_RAD);
        let label = format!(
            "{} on {} / {}",
            strategy.name(),
            plant.name(),
            scenario_name
        );
        let peak = tilt.upper_limit.abs().max(tilt.lower_limit.abs());
        if peak.is_nan() || peak >= MAX_TILT_RAD {
            failures.push(format!("{label}: |tilt| reached {peak:.4} rad"));
        }
        if tilt.settling_time_s.is_none() {
            let last = run.trajectory.samples.last().unwrap().state.tilt_rad;
            failures.push(format!(
                "{label}: tilt never returned into the band ±{:.2e} rad (final {last:.3e})",
                tilt.settling_band
            ));
        }
        if let Some(limit) = setup.plant.voltage_limit() {
            let peak_v = run.measured().unwrap().voltage.peak_abs_voltage_v;
            if peak_v > limit + 1e-12 {
                failures.push(format!(
                    "{label}: applied {peak_v} V beyond the {limit} V limit"
                ));
            }
        }
        if run.trajectory.samples.iter().any(|s| !s.state.is_finite()) {
            failures.push(format!("{label}: non-finite state"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn paper_plant_recovers_from_initial_tilt() {
    check(PlantModel::PaperLinear, "initial-tilt");
}

#[test]
fn paper_plant_rejects_paper_impulse() {
    check(PlantModel::PaperLinear, "paper-impulse");
}

#[test]
fn nonlinear_plant_recovers_from_initial_tilt() {
    check(PlantModel::Nonlinear, "initial-tilt");
}

#[test]
fn nonlinear_plant_rejects_paper_impulse() {
    check(PlantModel::Nonlinear, "paper-impulse");
}

#[test]
fn tuned_preset_brings_position_back() {
    // The tuned preset closes the position loop too (the paper's tilt-only PD does not).
    for strategy in controller::registry::strategies() {
        let (_, run) = run(PlantModel::Nonlinear, "paper-impulse", strategy);
        let x = &banded(&run, run.trajectory.positions_m(), 0.005);
        assert!(
            x.settling_time_s.is_some() && x.steady_state_error.abs() < 0.01,
            "{}: x did not come back: settling {:?}, steady-state error {} m",
            strategy.name(),
            x.settling_time_s,
            x.steady_state_error
        );
    }
}

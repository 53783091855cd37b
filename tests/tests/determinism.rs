//! The in-process runner is deterministic: the same configuration gives bit-identical
//! trajectories, run after run.

use balancebot::scenario;
use balancebot::setup::{self, Choices};
use controller::Strategy;
use plant_sim::params::PlantModel;

#[test]
fn same_inputs_give_bit_identical_trajectories() {
    for plant in [PlantModel::Nonlinear, PlantModel::PaperLinear] {
        let setup = setup::load(&Choices {
            plant: Some(plant),
            ..Choices::default()
        })
        .unwrap();
        for strategy in Strategy::PAPER {
            let first = scenario::execute(&setup, Some(strategy), None)
                .unwrap()
                .trajectory;
            let second = scenario::execute(&setup, Some(strategy), None)
                .unwrap()
                .trajectory;
            assert_eq!(first.samples.len(), second.samples.len());
            for (a, b) in first.samples.iter().zip(&second.samples) {
                let bits = |s: &balancebot::runner::Sample| {
                    [
                        s.time_s,
                        s.state.position_m,
                        s.state.velocity_m_s,
                        s.state.tilt_rad,
                        s.state.tilt_rate_rad_s,
                        s.applied_voltage_v,
                    ]
                    .map(f64::to_bits)
                };
                assert_eq!(
                    bits(a),
                    bits(b),
                    "{} on {}: runs differ at t = {}",
                    strategy.name(),
                    plant.name(),
                    a.time_s
                );
            }
            // the CSV, what users compare, is identical too
            assert_eq!(first.to_csv(), second.to_csv());
        }
    }
}

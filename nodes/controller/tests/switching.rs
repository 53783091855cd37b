//! Bumpless switching along a closed-loop simulation of the nonlinear plant: PD → LQR → SMC →
//! FLC → MPC → PD keeps the robot up, the command continuous at each switch, and each later step within
//! the documented bound.

use controller::Strategy;
use controller::config::ControllerConfig;
use controller::lqr::LqrConfig;
use controller::switching::{SwitchingController, transfer_step_bound_v};
use params::ParameterSet;
use plant_sim::PlantInput;
use plant_sim::linearize::{LinearModel, linearize_upright};
use plant_sim::params::{InitialState, PlantConfig};
use plant_sim::simulator::Simulator;

const PRESET: &str = include_str!("../../../config/presets/nonlinear-12v.yaml");
const TAU_S: f64 = 0.1;

fn preset_config() -> ControllerConfig {
    let mut set = ParameterSet::new();
    set.load_str(PRESET, "preset").unwrap();
    ControllerConfig::read(&set, "controller", &["run"]).unwrap()
}

/// The Table-1 nonlinear plant linearised at upright (the preset's design model).
fn design_model() -> LinearModel {
    let plant = PlantConfig::default().build_plant().unwrap();
    linearize_upright(plant.as_ref())
}

fn simulator(initial_tilt_rad: f64) -> Simulator {
    Simulator::from_config(&PlantConfig {
        voltage_saturation: true,
        voltage_limit_v: 12.0,
        initial_state: InitialState {
            tilt_rad: initial_tilt_rad,
            ..InitialState::default()
        },
        ..PlantConfig::default()
    })
    .unwrap()
}

#[test]
fn switching_pd_lqr_smc_flc_mpc_and_back_is_bumpless_and_keeps_the_robot_up() {
    let mut config = preset_config();
    config.strategy = Strategy::PD;
    let period_s = config.control_period_s;
    let model = design_model();
    let mut switching = SwitchingController::new(config.clone(), model, TAU_S).unwrap();
    let mut sim = simulator(0.08);
    // (period index, strategy): switch while the robot still moves, so the laws disagree.
    let switches = [
        (40, Strategy::LQR),
        (120, Strategy::SMC),
        (250, Strategy::FLC),
        (330, Strategy::MPC),
        (420, Strategy::PD),
    ];
    let periods = 2500;
    let mut voltages_v = Vec::with_capacity(periods);
    let mut max_tilt_rad: f64 = 0.0;
    // A freshly built copy of the new law, fed the same states: its outputs are n_k.
    let mut shadow: Option<Box<dyn controller::Controller>> = None;
    let mut shadow_outputs_v = Vec::new();
    let mut jumps_v = Vec::new();
    for k in 0..periods {
        if let Some(&(_, strategy)) = switches.iter().find(|(at, _)| *at == k) {
            switching.switch_to(strategy).unwrap();
            assert_eq!(switching.strategy(), strategy);
            let mut candidate = config.clone();
            candidate.strategy = strategy;
            shadow = Some(candidate.build(strategy, &model).unwrap());
            shadow_outputs_v.push(Vec::new());
        }
        let state = sim.state();
        max_tilt_rad = max_tilt_rad.max(state.tilt_rad.abs());
        let output = switching.update(&state, period_s);
        if let Some(shadow) = shadow.as_mut() {
            let n = shadow.update(&state, period_s).voltage_v;
            let outputs = shadow_outputs_v.last_mut().unwrap();
            if outputs.is_empty() {
                jumps_v.push(voltages_v.last().copied().unwrap_or(0.0) - n);
            }
            outputs.push(n);
        }
        voltages_v.push(output.voltage_v);
        sim.advance(
            PlantInput {
                voltage_v: output.voltage_v,
                ..PlantInput::default()
            },
            period_s,
        );
    }
    assert!(max_tilt_rad < 0.15, "max |tilt| {max_tilt_rad} rad");
    assert!(sim.state().tilt_rad.abs() < 0.02, "final {:?}", sim.state());

    let window = 60;
    for (i, &(at, strategy)) in switches.iter().enumerate() {
        let jump_v = jumps_v[i];
        let bound_v = transfer_step_bound_v(jump_v, period_s, TAU_S);
        // The switching period itself: no step at all.
        let switch_step_v = (voltages_v[at] - voltages_v[at - 1]).abs();
        assert!(
            switch_step_v <= 1e-12,
            "{strategy:?}: step at the switch {switch_step_v} V"
        );
        let n = &shadow_outputs_v[i];
        let mut largest_step_v: f64 = 0.0;
        let mut largest_extra_v: f64 = 0.0;
        for j in 1..window {
            let step_v = voltages_v[at + j] - voltages_v[at + j - 1];
            let own_step_v = n[j] - n[j - 1];
            largest_step_v = largest_step_v.max(step_v.abs());
            largest_extra_v = largest_extra_v.max((step_v - own_step_v).abs());
            assert!(
                step_v.abs() <= own_step_v.abs() + bound_v + 1e-9,
                "{strategy:?} +{j}: step {step_v} V, own {own_step_v} V, bound {bound_v} V"
            );
        }
        println!(
            "switch to {:>3} at {:.3} s: hard-switch jump {jump_v:+.4} V, step at switch \
             {switch_step_v:.2e} V, transfer's extra step ≤ {largest_extra_v:.4} V (bound \
             {bound_v:.4} V), largest step in the next {window} periods {largest_step_v:.4} V",
            strategy.name(),
            at as f64 * period_s
        );
    }
}

#[test]
fn without_a_switch_the_output_is_the_controllers_bit_for_bit() {
    let config = preset_config();
    let model = design_model();
    let mut switching = SwitchingController::new(config.clone(), model, TAU_S).unwrap();
    let mut plain = config.build(config.strategy, &model).unwrap();
    let mut sim = simulator(0.05);
    for _ in 0..500 {
        let state = sim.state();
        let ours = switching.update(&state, config.control_period_s);
        let theirs = plain.update(&state, config.control_period_s);
        assert_eq!(ours.voltage_v.to_bits(), theirs.voltage_v.to_bits());
        assert_eq!(ours.saturated, theirs.saturated);
        sim.advance(
            PlantInput {
                voltage_v: ours.voltage_v,
                ..PlantInput::default()
            },
            config.control_period_s,
        );
    }
}

#[test]
fn a_new_lqr_weight_re_solves_the_gain_bumplessly() {
    let config = preset_config();
    let model = design_model();
    let mut switching = SwitchingController::new(config.clone(), model, TAU_S).unwrap();
    let state = plant_sim::State {
        tilt_rad: 0.03,
        ..plant_sim::State::UPRIGHT
    };
    let before = switching.update(&state, config.control_period_s).voltage_v;
    let mut heavier = config.clone();
    let mut lqr = *config.builtin::<LqrConfig>();
    lqr.q_diagonal[2] *= 20.0;
    heavier.set_law(lqr);
    switching.reconfigure(heavier.clone()).unwrap();
    let at_switch = switching.update(&state, config.control_period_s).voltage_v;
    assert!((at_switch - before).abs() < 1e-12);
    let transfer = switching.transfer().expect("a transfer runs");
    assert!(
        transfer.jump_v.abs() > 0.01,
        "new gain gives another voltage"
    );
    // An invalid candidate changes nothing.
    let mut bad = heavier;
    bad.set_law(LqrConfig { r: -1.0, ..lqr });
    assert!(switching.reconfigure(bad).is_err());
    assert_eq!(
        switching.config().builtin::<LqrConfig>().q_diagonal[2],
        config.builtin::<LqrConfig>().q_diagonal[2] * 20.0
    );
}

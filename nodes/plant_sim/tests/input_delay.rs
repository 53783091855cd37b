//! `plant_sim.input_delay_s`: the voltage reaches the motor a fixed time after it was asked
//! for; pushes act at once, the limit acts at the motor.

use params::ParameterSet;
use plant_sim::nonlinear::NonlinearPlant;
use plant_sim::params::PlantConfig;
use plant_sim::simulator::Simulator;
use plant_sim::{PlantInput, State};

const PERIOD_S: f64 = 1e-3;

fn sim(delay_s: f64, limit: Option<f64>) -> Simulator {
    let leaning = State {
        tilt_rad: 0.02,
        ..State::UPRIGHT
    };
    Simulator::new(Box::new(NonlinearPlant::table1()), leaning, 1e-3, limit)
        .and_then(|s| s.with_input_delay(delay_s))
        .expect("valid simulator")
}

fn input(voltage_v: f64, force_n: f64) -> PlantInput {
    PlantInput {
        voltage_v,
        body_force_n: force_n,
        ..PlantInput::default()
    }
}

/// A command sequence with a push in the middle.
fn commands(k: usize) -> (f64, f64) {
    let v = 3.0 * ((k as f64) * 0.037).sin() + if k.is_multiple_of(7) { 1.0 } else { 0.0 };
    let f = if (20..40).contains(&k) { 1.05 } else { 0.0 };
    (v, f)
}

#[test]
fn a_delay_of_whole_periods_shifts_the_commands_bit_for_bit() {
    for periods in [1usize, 3, 17] {
        let mut delayed = sim(periods as f64 * PERIOD_S, None);
        let mut shifted = sim(0.0, None);
        for k in 0..400 {
            let (v, f) = commands(k);
            let late = if k >= periods {
                commands(k - periods).0
            } else {
                0.0
            };
            let a = delayed.advance(input(v, f), PERIOD_S);
            shifted.advance(input(late, f), PERIOD_S);
            assert_eq!(a.applied_voltage_v, late, "period {k}, delay {periods}");
            assert_eq!(a.substeps, 1);
            assert_eq!(
                delayed.state(),
                shifted.state(),
                "period {k}, delay {periods}"
            );
        }
    }
}

#[test]
fn a_delay_between_periods_splits_the_interval_where_the_command_arrives() {
    // 1.5 periods: each period is half the command of two periods ago, half the last one's
    let mut delayed = sim(1.5 * PERIOD_S, None);
    let mut reference = sim(0.0, None);
    let mut previous = [0.0, 0.0];
    for k in 0..150 {
        let (v, f) = commands(k);
        delayed.advance(input(v, f), PERIOD_S);
        // [t, t + T/2): the command of k − 2; [t + T/2, t + T): the one of k − 1
        reference.advance(input(previous[1], f), PERIOD_S / 2.0);
        reference.advance(input(previous[0], f), PERIOD_S / 2.0);
        previous = [v, previous[0]];
        let (a, b) = (delayed.state().to_vector(), reference.state().to_vector());
        assert!((a - b).amax() < 1e-10, "period {k}: {a:?} vs {b:?}");
    }
}

#[test]
fn the_limit_clips_the_voltage_that_reaches_the_motor() {
    let mut s = sim(2.0 * PERIOD_S, Some(12.0));
    let reports: Vec<_> = [20.0, -30.0, 5.0, 0.0]
        .iter()
        .map(|&v| s.advance(input(v, 0.0), PERIOD_S))
        .collect();
    let applied: Vec<(f64, bool)> = reports
        .iter()
        .map(|r| (r.applied_voltage_v, r.saturated))
        .collect();
    assert_eq!(
        applied,
        [(0.0, false), (0.0, false), (12.0, true), (-12.0, true)]
    );
}

#[test]
fn a_non_finite_command_is_rejected_when_given_and_reaches_the_motor_as_zero() {
    let mut s = sim(PERIOD_S, None);
    s.advance(input(2.0, 0.0), PERIOD_S);
    let r = s.advance(input(f64::NAN, 0.0), PERIOD_S);
    assert!(r.rejected_non_finite_input);
    assert_eq!(r.applied_voltage_v, 2.0);
    let r = s.advance(input(1.0, 0.0), PERIOD_S);
    assert!(!r.rejected_non_finite_input);
    assert_eq!(r.applied_voltage_v, 0.0);
    assert!(s.state().is_finite());
}

#[test]
fn clearing_forgets_the_commands_on_their_way() {
    let mut s = sim(3.0 * PERIOD_S, None);
    for v in [1.0, 2.0, 3.0] {
        s.advance(input(v, 0.0), PERIOD_S);
    }
    s.clear_input_delay();
    let r = s.advance(input(4.0, 0.0), PERIOD_S);
    assert_eq!(r.applied_voltage_v, 0.0);
}

#[test]
fn the_key_is_read_and_validated() {
    let read = |value: &str| {
        let mut set = ParameterSet::new();
        set.load_str(
            &format!("plant_sim:\n  ros__parameters:\n    input_delay_s: {value}\n"),
            "delay.yaml",
        )
        .expect("yaml");
        set.read::<PlantConfig>("plant_sim", "")
            .map_err(|e| e.to_string())
    };
    let config = read("0.004").expect("a valid delay");
    assert_eq!(config.input_delay_s, 0.004);
    assert_eq!(
        Simulator::from_config(&config)
            .expect("simulator")
            .input_delay_s(),
        0.004
    );
    for bad in ["-0.001", "2.0"] {
        let e = read(bad).unwrap_err();
        assert!(e.contains("input_delay_s"), "{e}");
    }
    assert_eq!(PlantConfig::default().input_delay_s, 0.0);
}

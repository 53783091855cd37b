//! The simulator: substeps that land on the duration, saturation, rejection, determinism.

use plant_sim::nonlinear::NonlinearPlant;
use plant_sim::params::{PlantConfig, PlantModel};
use plant_sim::rk4::rk4_integrate;
use plant_sim::simulator::Simulator;
use plant_sim::{PlantInput, State};
use proptest::prelude::*;

fn leaning() -> State {
    State {
        tilt_rad: 0.05,
        ..State::UPRIGHT
    }
}

fn sim(limit: Option<f64>) -> Simulator {
    Simulator::new(Box::new(NonlinearPlant::table1()), leaning(), 1e-3, limit)
        .expect("valid simulator")
}

fn volts(v: f64) -> PlantInput {
    PlantInput {
        voltage_v: v,
        ..Default::default()
    }
}

#[test]
fn substeps_land_on_the_duration() {
    let mut s = sim(None);
    let r = s.advance(volts(1.0), 0.01);
    assert_eq!((r.substeps, r.substep_s), (10, 0.001));
    // 0.003/0.001 rounds to 2.9999999999999996: still three steps
    assert_eq!(s.advance(volts(1.0), 0.003).substeps, 3);
    let r = s.advance(volts(1.0), 0.0025);
    assert_eq!(r.substeps, 3);
    assert!((r.substep_s * 3.0 - 0.0025).abs() < 1e-18);
    assert_eq!(s.time_s(), 0.01 + 0.003 + 0.0025);
    // a duration shorter than a step takes one step of that length
    assert_eq!(s.advance(volts(1.0), 1e-5).substeps, 1);
}

#[test]
fn advance_equals_direct_rk4() {
    let mut s = sim(None);
    s.advance(volts(2.0), 0.02);
    let direct = rk4_integrate(
        &NonlinearPlant::table1(),
        &leaning().to_vector(),
        &volts(2.0),
        0.001,
        20,
    );
    assert_eq!(s.state().to_vector(), direct);
}

#[test]
fn non_finite_inputs_are_rejected_and_flagged() {
    for bad in [
        volts(f64::NAN),
        volts(f64::INFINITY),
        PlantInput {
            body_force_n: f64::NEG_INFINITY,
            ..Default::default()
        },
        PlantInput {
            pitch_torque_n_m: f64::NAN,
            ..Default::default()
        },
    ] {
        let mut s = sim(Some(12.0));
        let mut zero = sim(Some(12.0));
        let r = s.advance(bad, 0.01);
        zero.advance(PlantInput::default(), 0.01);
        assert!(r.rejected_non_finite_input, "{bad:?}");
        assert!(!r.saturated);
        assert_eq!(r.applied_input, PlantInput::default());
        assert_eq!(r.applied_voltage_v, 0.0);
        assert!(s.state().is_finite());
        assert_eq!(s.state(), zero.state());
    }
    let r = sim(None).advance(volts(3.0), 0.01);
    assert!(!r.rejected_non_finite_input);
}

#[test]
fn saturation_clips_to_the_limit() {
    let mut clipped = sim(Some(5.0));
    let mut exact = sim(None);
    let r = clipped.advance(volts(-12.0), 0.01);
    exact.advance(volts(-5.0), 0.01);
    assert!(r.saturated);
    assert_eq!(r.applied_voltage_v, -5.0);
    assert_eq!(clipped.state(), exact.state());
    let r = clipped.advance(volts(4.9), 0.01);
    assert!(!r.saturated);
    assert_eq!(r.applied_voltage_v, 4.9);
    // without a limit nothing is clipped
    assert!(!sim(None).advance(volts(1e3), 0.001).saturated);
}

#[test]
fn non_finite_state_is_refused() {
    let mut s = sim(None);
    let bad = State {
        velocity_m_s: f64::NAN,
        ..State::UPRIGHT
    };
    assert!(s.set_state(bad).is_err());
    assert_eq!(s.state(), leaning());
    assert!(Simulator::new(Box::new(NonlinearPlant::table1()), bad, 1e-3, None).is_err());
    assert!(Simulator::new(Box::new(NonlinearPlant::table1()), leaning(), 0.0, None).is_err());
    assert!(
        Simulator::new(
            Box::new(NonlinearPlant::table1()),
            leaning(),
            1e-3,
            Some(-1.0)
        )
        .is_err()
    );
}

#[test]
fn degenerate_durations_take_no_step() {
    let mut s = sim(None);
    for d in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let r = s.advance(volts(1.0), d);
        assert_eq!(r.substeps, 0);
    }
    assert_eq!(s.state(), leaning());
    assert_eq!(s.time_s(), 0.0);
}

#[test]
fn built_from_config() {
    let config = PlantConfig {
        model: PlantModel::PaperLinear,
        voltage_saturation: true,
        voltage_limit_v: 6.0,
        ..PlantConfig::default()
    };
    let s = Simulator::from_config(&config).expect("valid config");
    assert_eq!(s.plant().name(), "paper-linear");
    assert_eq!(s.voltage_limit_v(), Some(6.0));
    assert_eq!(s.integration_step_s(), 0.001);
    let bad = PlantConfig {
        integration_step_s: 0.02,
        ..PlantConfig::default()
    };
    assert_eq!(
        Simulator::from_config(&bad).unwrap_err().key,
        "integration_step_s"
    );
}

/// One 10 s closed-loop run at a 10 ms control period (1 ms RK4), returning its wall time.
fn timed_ten_second_run() -> f64 {
    let mut s = sim(None);
    let start = std::time::Instant::now();
    for k in 0..1000 {
        let state = s.state();
        let v = -(20.0 * state.tilt_rad + 1.0 * state.tilt_rate_rad_s) + (k % 7) as f64 * 1e-3;
        s.advance(volts(v), 0.01);
    }
    std::hint::black_box(s.state());
    start.elapsed().as_secs_f64()
}

#[test]
fn ten_second_run_is_fast_enough() {
    // a guard for the benchmark (> 500 runs/s needs well under 2 ms per 10 s run in release);
    // debug builds are ~20× slower, so this only catches gross regressions such as allocation
    let best = (0..5)
        .map(|_| timed_ten_second_run())
        .fold(f64::INFINITY, f64::min);
    eprintln!("best 10 s run: {best} s");
    assert!(best < 0.5, "10 s of simulation took {best} s");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn same_inputs_give_bit_identical_states(
        inputs in prop::collection::vec(
            (-15.0..15.0f64, -2.0..2.0f64, -0.1..0.1f64, 0.0005..0.02f64),
            1..60,
        ),
        model_is_linear in any::<bool>(),
    ) {
        let config = PlantConfig {
            model: if model_is_linear { PlantModel::PaperLinear } else { PlantModel::Nonlinear },
            voltage_saturation: true,
            voltage_limit_v: 12.0,
            viscous_friction_n_s_per_m: 0.1,
            ..PlantConfig::default()
        };
        let mut a = Simulator::from_config(&config).expect("valid");
        let mut b = Simulator::from_config(&config).expect("valid");
        for (v, f, t, d) in inputs {
            let u = PlantInput { voltage_v: v, body_force_n: f, pitch_torque_n_m: t };
            let ra = a.advance(u, d);
            let rb = b.advance(u, d);
            prop_assert_eq!(ra, rb);
            let (sa, sb) = (a.state().to_vector(), b.state().to_vector());
            for i in 0..4 {
                prop_assert_eq!(sa[i].to_bits(), sb[i].to_bits());
            }
            prop_assert_eq!(a.time_s().to_bits(), b.time_s().to_bits());
        }
    }
}

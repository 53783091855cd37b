//! LQR: Table 3 read as a gain and as weights, on both models, and the controller law.

use controller::Controller;
use controller::Strategy;
use controller::config::ControllerConfig;
use controller::lqr::{
    Lqr, LqrConfig, LqrMode, closed_loop_eigenvalues, solve_discrete_gain, solve_gain,
};
use nalgebra::{Matrix4, Vector4};
use plant_sim::State;
use plant_sim::linearize::{LinearModel, linearize_upright};
use plant_sim::nonlinear::NonlinearPlant;

fn paper_eq5() -> LinearModel {
    LinearModel {
        a: Matrix4::new(
            0.0, 1.0, 0.0, 0.0, 0.0, -2.63, -2.95, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -30.47, 82.64, 0.0,
        ),
        b: Vector4::new(0.0, 3.09, 0.0, 101.76),
    }
}

fn table1_rounded() -> LinearModel {
    LinearModel {
        a: Matrix4::new(
            0.0, 1.0, 0.0, 0.0, 0.0, -3.09136, -6.04143, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -62.36526,
            169.16015, 0.0,
        ),
        b: Vector4::new(0.0, 0.24211, 0.0, 4.88437),
    }
}

fn paper_q() -> Matrix4<f64> {
    LqrConfig::PAPER_WEIGHTS.q_matrix()
}

fn assert_close(got: &[f64; 4], want: &[f64; 4], rel: f64) {
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() <= rel * w.abs(), "got {got:?}, want {want:?}");
    }
}

fn sorted_real_parts(model: &LinearModel, k: &[f64; 4]) -> Vec<f64> {
    let mut re: Vec<f64> = closed_loop_eigenvalues(model, k)
        .iter()
        .map(|l| l.re)
        .collect();
    re.sort_by(f64::total_cmp);
    re
}

#[test]
fn table3_row_as_gain_stabilises_eq5_with_the_published_poles() {
    let poles = sorted_real_parts(&paper_eq5(), &LqrConfig::PAPER_GAIN.gain);
    let expected = [-84.41, -17.07, -1.714, -0.0225];
    for (p, e) in poles.iter().zip(expected) {
        assert!((p - e).abs() < 5e-3 * e.abs().max(1.0), "poles {poles:?}");
    }
    assert!(
        closed_loop_eigenvalues(&paper_eq5(), &LqrConfig::PAPER_GAIN.gain)
            .iter()
            .all(|l| l.im.abs() < 1e-9)
    );
}

#[test]
fn table3_row_as_weights_on_eq5() {
    let s = solve_gain(&paper_eq5(), &paper_q(), 1.0).unwrap();
    assert_close(&s.k, &[-0.31623, -0.61569, 5.22348, 1.06010], 1e-5);
    assert!(s.relative_residual < 1e-9);
    let poles = sorted_real_parts(&paper_eq5(), &s.k);
    for (p, e) in poles.iter().zip([-102.53, -3.755, -2.101, -0.217]) {
        assert!((p - e).abs() < 1e-3 * e.abs().max(1.0), "poles {poles:?}");
    }
}

#[test]
fn table3_row_as_weights_on_the_table1_model() {
    // python-control lqr on the 5-digit matrices: [-0.31622777, -25.65713915, 96.49309172, 7.03466108]
    let s = solve_gain(&table1_rounded(), &paper_q(), 1.0).unwrap();
    assert_close(
        &s.k,
        &[-0.31622777, -25.65713915, 96.49309172, 7.03466108],
        1e-7,
    );
    // the plant crate's own linearization of the consistent nonlinear model (docs/model.md)
    let model = linearize_upright(&NonlinearPlant::table1());
    let s = solve_gain(&model, &paper_q(), 1.0).unwrap();
    assert_close(&s.k, &[-0.31623, -25.65718, 96.49324, 7.03467], 1e-5);
    let poles = sorted_real_parts(&model, &s.k);
    for (p, e) in poles.iter().zip([-15.608, -9.587, -6.020, -0.0247]) {
        assert!((p - e).abs() < 2e-3 * e.abs().max(1.0), "poles {poles:?}");
    }
}

#[test]
fn p_is_symmetric_positive_definite() {
    for model in [paper_eq5(), table1_rounded()] {
        let p = solve_gain(&model, &paper_q(), 1.0).unwrap().p;
        assert!((p - p.transpose()).norm() < 1e-12 * p.norm());
        assert!(p.symmetric_eigenvalues().min() > 0.0);
    }
}

#[test]
fn discrete_gain_at_1khz_is_close_to_the_continuous_one() {
    for model in [paper_eq5(), table1_rounded()] {
        let c = solve_gain(&model, &paper_q(), 1.0).unwrap();
        // the discrete weights are the continuous ones times the period (sampled cost)
        let d = solve_discrete_gain(&model, &(paper_q() * 1e-3), 1e-3, 1e-3).unwrap();
        assert!(d.relative_residual < 1e-9);
        for (kd, kc) in d.k.iter().zip(&c.k) {
            assert!(
                (kd - kc).abs() < 0.06 * kc.abs().max(0.1),
                "{:?} vs {:?}",
                d.k,
                c.k
            );
        }
    }
}

#[test]
fn control_law_and_saturation() {
    let mut lqr = Lqr::from_gain([-0.1, -0.38, 15.0, 1.0], 12.0);
    let state = State {
        position_m: 1.0,
        velocity_m_s: 0.5,
        tilt_rad: 0.1,
        tilt_rate_rad_s: -0.2,
    };
    let out = lqr.update(&state, 1e-3);
    let expected = -(-0.1 * 1.0 - 0.38 * 0.5 + 15.0 * 0.1 + 1.0 * -0.2);
    assert!((out.voltage_v - expected).abs() < 1e-12 && !out.saturated);
    lqr.set_position_reference(1.0);
    let out = lqr.update(&state, 1e-3);
    assert!((out.voltage_v - (expected - 0.1)).abs() < 1e-12);
    let out = lqr.update(
        &State {
            tilt_rad: 1.0,
            ..State::UPRIGHT
        },
        1e-3,
    );
    assert_eq!((out.voltage_v, out.saturated), (-12.0, true));
}

#[test]
fn weights_mode_builds_through_the_factory_and_bad_weights_name_the_key() {
    let mut config = LqrConfig::PAPER_WEIGHTS;
    let lqr = Lqr::new(&config, &paper_eq5(), 1e-3, 0.0).unwrap();
    assert_close(&lqr.gain(), &[-0.31623, -0.61569, 5.22348, 1.06010], 1e-5);
    config.discrete = true;
    assert!(Lqr::new(&config, &paper_eq5(), 1e-3, 0.0).is_ok());
    config.discrete = false;
    config.r = 0.0;
    assert_eq!(
        Lqr::new(&config, &paper_eq5(), 1e-3, 0.0).unwrap_err().key,
        "r"
    );
    config.r = 1.0;
    config.q_diagonal[1] = -1.0;
    assert_eq!(
        Lqr::new(&config, &paper_eq5(), 1e-3, 0.0).unwrap_err().key,
        "q_diagonal[1]"
    );
    // no weight at all: the unstable tilt mode is not detectable
    config.q_diagonal = [0.0; 4];
    let err = Lqr::new(&config, &paper_eq5(), 1e-3, 0.0).unwrap_err();
    assert_eq!(err.key, "q_diagonal");
    assert!(err.problem.contains("detectable"), "{err}");
    let gain_mode = LqrConfig {
        mode: LqrMode::Gain,
        gain: [0.0, 0.0, f64::NAN, 0.0],
        ..LqrConfig::PAPER_GAIN
    };
    assert_eq!(
        Lqr::new(&gain_mode, &paper_eq5(), 1e-3, 0.0)
            .unwrap_err()
            .key,
        "gain[2]"
    );
}

#[test]
fn config_deserialises_kebab_case_mode() {
    let mut set = params::ParameterSet::new();
    set.load_str(
        "controller:\n  ros__parameters:\n    lqr: {mode: gain, gain: [-0.1, -0.38, 15.0, 1.0]}\n",
        "t.yaml",
    )
    .unwrap();
    let c: LqrConfig = set.read("controller", "lqr").unwrap();
    assert_eq!(c, LqrConfig::PAPER_GAIN);
}

#[test]
fn factory_reports_lqr_keys_with_their_section() {
    let text = include_str!("../../../config/presets/paper.yaml");
    let mut set = params::ParameterSet::new();
    set.load_str(text, "paper.yaml").unwrap();
    let mut config = ControllerConfig::read(&set, "controller", &["run"]).unwrap();
    let lqr = *config.builtin::<LqrConfig>();
    config.set_law(LqrConfig { r: -1.0, ..lqr });
    let error = config.build(Strategy::LQR, &paper_eq5()).err().unwrap();
    assert_eq!(error.key, "lqr.r");
}

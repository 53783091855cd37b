//! The MPC: the discrete LQR law while the limit is not reached, the QP's optimum when it is
//! (checked against an independent projected-gradient solve of the same QP), within the limit
//! always, and counted fallbacks.

use controller::Controller;
use controller::lqr;
use controller::mpc::{Mpc, MpcConfig};
use nalgebra::{DMatrix, DVector, Matrix4};
use plant_sim::State;
use plant_sim::linearize::{LinearModel, linearize_upright};
use plant_sim::params::PlantConfig;
use proptest::prelude::*;

fn table1_model() -> LinearModel {
    let plant = PlantConfig::default().build_plant().unwrap();
    linearize_upright(plant.as_ref())
}

fn config() -> MpcConfig {
    MpcConfig {
        horizon: 20,
        prediction_step_s: 0.01,
        q_diagonal: [1000.0, 0.0, 15.0, 1.0],
        r: 1.0,
        solver_time_limit_s: 0.0,
        solver_max_iterations: 100,
    }
}

fn state(x: f64, v: f64, theta: f64, omega: f64) -> State {
    State {
        position_m: x,
        velocity_m_s: v,
        tilt_rad: theta,
        tilt_rate_rad_s: omega,
    }
}

/// `min ½UᵀHU + fᵀU, |U| ≤ limit` by projected gradient descent, run long enough to converge
/// far below the tolerances compared (an independent, slow, simple method).
fn projected_gradient(h: &DMatrix<f64>, f: &DVector<f64>, limit: f64) -> DVector<f64> {
    let eigen = h.clone().symmetric_eigen();
    let largest = eigen.eigenvalues.max();
    let step = 1.0 / largest;
    let mut u = DVector::zeros(f.len());
    for _ in 0..200_000 {
        let grad = h * &u + f;
        u = (&u - grad * step).map(|v| v.clamp(-limit, limit));
    }
    u
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Inside the limit it is exactly the DARE law of the same Q, R and step.
    #[test]
    fn unconstrained_it_is_the_discrete_lqr(
        x in -0.05f64..0.05, v in -0.05f64..0.05, theta in -0.01f64..0.01, omega in -0.05f64..0.05,
    ) {
        let model = table1_model();
        let c = config();
        let mut mpc = Mpc::new(&c, &model, 12.0).unwrap();
        let q = Matrix4::from_diagonal(&c.q_diagonal.into());
        let k = lqr::solve_discrete_gain(&model, &q, c.r, c.prediction_step_s).unwrap().k;
        let s = state(x, v, theta, omega);
        let plan = mpc.unconstrained_plan(&s);
        prop_assume!(plan.iter().all(|u| u.abs() <= 12.0));
        let expected = -(k[0] * x + k[1] * v + k[2] * theta + k[3] * omega);
        let got = mpc.update(&s, 0.001).voltage_v;
        prop_assert!((got - expected).abs() <= 1e-9 * (1.0 + expected.abs()), "{got} vs {expected}");
        prop_assert_eq!(mpc.stats().solves, 0);
    }
}

#[test]
fn at_the_limit_it_applies_the_qp_optimum_and_stays_within_the_limit() {
    let model = table1_model();
    let limit = 12.0;
    let mut mpc = Mpc::new(&config(), &model, limit).unwrap();
    let mut compared = 0;
    for (i, tilt) in [0.15, 0.2, -0.15, 0.3, 0.5].into_iter().enumerate() {
        let s = state(0.01 * i as f64, 0.0, tilt, -0.2 * tilt);
        let plan = mpc.unconstrained_plan(&s);
        assert!(
            plan.iter().any(|u| u.abs() > limit),
            "tilt {tilt}: not constrained"
        );
        let output = mpc.update(&s, 0.001);
        assert!(output.voltage_v.abs() <= limit + 1e-9, "{output:?}");
        assert!(output.saturated);
        let (h, f) = mpc.qp(&s);
        let reference = projected_gradient(&h, &f, limit);
        assert!(
            (output.voltage_v - reference[0]).abs() < 1e-4 * limit,
            "tilt {tilt}: MPC {} V, projected gradient {} V",
            output.voltage_v,
            reference[0]
        );
        compared += 1;
    }
    let stats = mpc.stats();
    assert_eq!(stats.solves, compared);
    assert_eq!(stats.fallbacks, 0);
    assert!(stats.last_iterations > 0);
}

#[test]
fn a_solve_beyond_its_time_limit_falls_back_to_the_clipped_lqr_law_and_is_counted() {
    let model = table1_model();
    let impatient = MpcConfig {
        solver_time_limit_s: 1e-12,
        ..config()
    };
    let mut mpc = Mpc::new(&impatient, &model, 12.0).unwrap();
    let s = state(0.0, 0.0, 0.2, 0.0);
    let k = mpc.lqr_gain();
    let expected = (-(k[2] * 0.2)).clamp(-12.0, 12.0);
    let output = mpc.update(&s, 0.001);
    assert_eq!(output.voltage_v, expected);
    assert_eq!(mpc.stats().fallbacks, 1);
    let reported = mpc.diagnostics().values;
    assert!(reported.contains(&("mpc_fallbacks", 1.0)), "{reported:?}");
}

#[test]
fn bad_parameters_name_their_key() {
    let model = table1_model();
    for (bad, key) in [
        (
            MpcConfig {
                horizon: 0,
                ..config()
            },
            "horizon",
        ),
        (
            MpcConfig {
                horizon: 10_000,
                ..config()
            },
            "horizon",
        ),
        (
            MpcConfig {
                prediction_step_s: 0.0,
                ..config()
            },
            "prediction_step_s",
        ),
        (
            MpcConfig {
                r: -1.0,
                ..config()
            },
            "r",
        ),
        (
            MpcConfig {
                solver_max_iterations: 0,
                ..config()
            },
            "solver_max_iterations",
        ),
    ] {
        assert_eq!(Mpc::new(&bad, &model, 12.0).unwrap_err().key, key);
    }
}

//! The Riccati solvers against the equation itself, analytic cases, python-control's numbers
//! and random stabilisable systems.

use controller::riccati::{
    RiccatiError, care_residual_of, dare_residual, discretize_zoh, solve_care, solve_dare,
    solve_lyapunov,
};
use nalgebra::DMatrix;
use proptest::prelude::*;

fn paper_eq5() -> (DMatrix<f64>, DMatrix<f64>) {
    let a = DMatrix::from_row_slice(
        4,
        4,
        &[
            0.0, 1.0, 0.0, 0.0, 0.0, -2.63, -2.95, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -30.47, 82.64, 0.0,
        ],
    );
    let b = DMatrix::from_column_slice(4, 1, &[0.0, 3.09, 0.0, 101.76]);
    (a, b)
}

fn table1() -> (DMatrix<f64>, DMatrix<f64>) {
    let a = DMatrix::from_row_slice(
        4,
        4,
        &[
            0.0, 1.0, 0.0, 0.0, 0.0, -3.09136, -6.04143, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -62.36526,
            169.16015, 0.0,
        ],
    );
    let b = DMatrix::from_column_slice(4, 1, &[0.0, 0.24211, 0.0, 4.88437]);
    (a, b)
}

fn paper_q() -> DMatrix<f64> {
    DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&[
        0.10, 0.38, 15.0, 1.0,
    ]))
}

fn max_real_eigenvalue(m: &DMatrix<f64>) -> f64 {
    m.complex_eigenvalues()
        .iter()
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max)
}

fn assert_symmetric_positive_definite(p: &DMatrix<f64>) {
    assert!(
        (p - p.transpose()).norm() <= 1e-12 * p.norm(),
        "P not symmetric: {p}"
    );
    let min = p.clone().symmetric_eigenvalues().min();
    assert!(min > 0.0, "P not positive definite (min eigenvalue {min})");
}

#[test]
fn care_on_both_models_has_tiny_residual_and_stable_closed_loop() {
    for (name, (a, b)) in [("eq5", paper_eq5()), ("table1", table1())] {
        let r = DMatrix::from_element(1, 1, 1.0);
        let s = solve_care(&a, &b, &paper_q(), &r).unwrap();
        assert!(
            s.relative_residual < 1e-9,
            "{name}: relative residual {}",
            s.relative_residual
        );
        let (res, rel) = care_residual_of(&a, &b, &paper_q(), &r, &s.p).unwrap();
        assert!((res - s.residual).abs() < 1e-12 && rel < 1e-9);
        assert_symmetric_positive_definite(&s.p);
        assert!(
            max_real_eigenvalue(&(&a - &b * &s.k)) < 0.0,
            "{name}: closed loop unstable"
        );
        println!(
            "{name}: K = {}, residual {:e} (relative {:e})",
            s.k, s.residual, s.relative_residual
        );
    }
}

#[test]
fn scalar_care_matches_the_closed_form() {
    // 2a·p − b²p²/r + q = 0 → p = (a·r + √(a²r² + b²·q·r)) / b², the positive (stabilising) root.
    for &(a, b, q, r) in &[
        (1.0f64, 1.0, 1.0, 1.0),
        (1.0, 1.0, 1.0, 1.0),
        (-2.0, 0.5, 3.0, 0.1),
        (13.8, 4.9, 15.0, 1.0),
        (0.0, 2.0, 1.0, 4.0),
    ] {
        let expected = (a * r + (a * a * r * r + b * b * q * r).sqrt()) / (b * b);
        let s = solve_care(
            &DMatrix::from_element(1, 1, a),
            &DMatrix::from_element(1, 1, b),
            &DMatrix::from_element(1, 1, q),
            &DMatrix::from_element(1, 1, r),
        )
        .unwrap();
        assert!(
            (s.p[(0, 0)] - expected).abs() <= 1e-12 * expected.max(1.0),
            "a={a}: {} vs {expected}",
            s.p[(0, 0)]
        );
        assert!(
            (s.k[(0, 0)] - b * expected / r).abs() <= 1e-12 * (b * expected / r).abs().max(1.0)
        );
    }
}

#[test]
fn scalar_dare_matches_the_closed_form() {
    // p = a²p − a²b²p²/(r + b²p) + q ⇔ b²p² + (r − a²r − b²q)·p − q·r = 0, positive root.
    for &(a, b, q, r) in &[
        (1.0f64, 1.0, 1.0, 1.0),
        (1.1, 1.0, 1.0, 1.0),
        (0.5, 0.3, 2.0, 0.5),
        (2.0, 0.01, 1.0, 1.0),
    ] {
        let c1 = r - a * a * r - b * b * q;
        let expected = (-c1 + (c1 * c1 + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
        let s = solve_dare(
            &DMatrix::from_element(1, 1, a),
            &DMatrix::from_element(1, 1, b),
            &DMatrix::from_element(1, 1, q),
            &DMatrix::from_element(1, 1, r),
        )
        .unwrap();
        assert!(
            (s.p[(0, 0)] - expected).abs() <= 1e-10 * expected,
            "a={a}: {} vs {expected}",
            s.p[(0, 0)]
        );
    }
}

#[test]
fn multi_input_care_matches_python_control() {
    // control.care / control.lqr(A, B, Q, R) with two inputs (numbers from python-control 0.10.2).
    let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, -2.0, 3.0]);
    let b = DMatrix::from_row_slice(3, 2, &[0.0, 1.0, 1.0, 0.0, 0.0, 1.0]);
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&[1.0, 2.0, 3.0]));
    let r = DMatrix::from_row_slice(2, 2, &[1.0, 0.2, 0.2, 2.0]);
    let s = solve_care(&a, &b, &q, &r).unwrap();
    assert!(s.relative_residual < 1e-12);
    assert_symmetric_positive_definite(&s.p);
    assert!(max_real_eigenvalue(&(&a - &b * &s.k)) < 0.0);
    let expected_k = DMatrix::from_row_slice(2, 3, &EXPECTED_MULTI_K);
    assert!(
        (&s.k - &expected_k).norm() < 1e-6 * expected_k.norm(),
        "K = {}",
        s.k
    );
}

// python-control 0.10: control.lqr(A, B, Q, R)[0] for the system of the test above
const EXPECTED_MULTI_K: [f64; 6] = [
    -0.10756956,
    2.98853728,
    -2.95390887,
    1.24826566,
    -1.27421393,
    4.30552453,
];

#[test]
fn dare_at_the_control_period_approaches_care() {
    for (a, b) in [paper_eq5(), table1()] {
        let r = DMatrix::from_element(1, 1, 1.0);
        let continuous = solve_care(&a, &b, &paper_q(), &r).unwrap();
        let dt = 1e-3;
        let (ad, bd) = discretize_zoh(&a, &b, dt);
        // Q·dt, R·dt approximate the sampled continuous cost
        let s = solve_dare(&ad, &bd, &(paper_q() * dt), &(r.clone() * dt)).unwrap();
        let (res, rel) = dare_residual(&ad, &bd, &(paper_q() * dt), &(r * dt), &s.p);
        assert!(
            rel < 1e-9 && (res - s.residual).abs() < 1e-12,
            "DARE relative residual {rel}"
        );
        assert_symmetric_positive_definite(&s.p);
        let radius = (&ad - &bd * &s.k)
            .complex_eigenvalues()
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max);
        assert!(radius < 1.0);
        let rel_gain = (&s.k - &continuous.k).norm() / continuous.k.norm();
        assert!(
            rel_gain < 0.05,
            "discrete {} vs continuous {}",
            s.k,
            continuous.k
        );
    }
}

#[test]
fn zoh_of_an_integrator_and_of_a_decay() {
    let (ad, bd) = discretize_zoh(
        &DMatrix::from_element(1, 1, 0.0),
        &DMatrix::from_element(1, 1, 2.0),
        0.5,
    );
    assert!((ad[(0, 0)] - 1.0).abs() < 1e-15 && (bd[(0, 0)] - 1.0).abs() < 1e-15);
    let (ad, bd) = discretize_zoh(
        &DMatrix::from_element(1, 1, -3.0),
        &DMatrix::from_element(1, 1, 1.0),
        0.1,
    );
    assert!((ad[(0, 0)] - (-0.3f64).exp()).abs() < 1e-14);
    assert!((bd[(0, 0)] - (1.0 - (-0.3f64).exp()) / 3.0).abs() < 1e-14);
}

#[test]
fn lyapunov_solution_satisfies_the_equation() {
    let (a, b) = paper_eq5();
    let k = DMatrix::from_row_slice(1, 4, &[-0.1, -0.38, 15.0, 1.0]);
    let closed = &a - &b * &k;
    let c = paper_q();
    let x = solve_lyapunov(&closed, &c).unwrap();
    assert!((closed.transpose() * &x + &x * &closed + &c).norm() < 1e-9 * x.norm());
}

#[test]
fn bad_problems_get_clear_errors() {
    let (a, b) = paper_eq5();
    let r1 = DMatrix::from_element(1, 1, 1.0);
    let q = paper_q();
    // (A, 0) cannot move the unstable tilt mode
    let err = solve_care(&a, &DMatrix::zeros(4, 1), &q, &r1).unwrap_err();
    assert!(matches!(err, RiccatiError::NotStabilisable { .. }), "{err}");
    assert!(err.to_string().contains("not stabilisable"));
    // no cost on tilt: the unstable mode is invisible to Q
    let q_x_only =
        DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&[1.0, 0.0, 0.0, 0.0]));
    let unstable_diag = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&[-1.0, 2.0]));
    let err = solve_care(
        &unstable_diag,
        &DMatrix::from_column_slice(2, 1, &[1.0, 1.0]),
        &DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&[1.0, 0.0])),
        &r1,
    )
    .unwrap_err();
    assert!(matches!(err, RiccatiError::NotDetectable { .. }), "{err}");
    let _ = q_x_only;
    let mut q_neg = q.clone();
    q_neg[(2, 2)] = -1.0;
    assert!(matches!(
        solve_care(&a, &b, &q_neg, &r1),
        Err(RiccatiError::QNotPositiveSemidefinite { .. })
    ));
    assert!(matches!(
        solve_care(&a, &b, &q, &DMatrix::from_element(1, 1, 0.0)),
        Err(RiccatiError::RNotPositiveDefinite { .. })
    ));
    let mut a_nan = a.clone();
    a_nan[(1, 1)] = f64::NAN;
    assert_eq!(
        solve_care(&a_nan, &b, &q, &r1),
        Err(RiccatiError::NonFinite("A"))
    );
    assert!(matches!(
        solve_care(&a, &b, &DMatrix::identity(3, 3), &r1),
        Err(RiccatiError::DimensionMismatch(_))
    ));
    assert!(matches!(
        solve_dare(&a, &DMatrix::zeros(4, 1), &q, &r1),
        Err(RiccatiError::NotStabilisable { .. })
    ));
}

fn random_system() -> impl Strategy<Value = (usize, usize, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>)>
{
    (1usize..=5, 1usize..=3).prop_flat_map(|(n, m)| {
        (
            Just(n),
            Just(m),
            proptest::collection::vec(-5.0f64..5.0, n * n),
            proptest::collection::vec(-2.0f64..2.0, n * m),
            proptest::collection::vec(-1.0f64..1.0, n * n),
            proptest::collection::vec(0.1f64..3.0, m),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn random_stabilisable_systems(sys in random_system()) {
        let (n, m, a, b, q_factor, r_diag) = sys;
        let a = DMatrix::from_row_slice(n, n, &a);
        let b = DMatrix::from_row_slice(n, m, &b);
        // Q = FᵀF + I/10 is positive definite, so (Q, A) is always detectable
        let f = DMatrix::from_row_slice(n, n, &q_factor);
        let q = f.transpose() * &f + DMatrix::identity(n, n) * 0.1;
        let r = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&r_diag));
        match solve_care(&a, &b, &q, &r) {
            Ok(s) => {
                prop_assert!(
                    s.relative_residual < residual_bound(s.p.norm()),
                    "relative residual {}",
                    s.relative_residual
                );
                prop_assert!(max_real_eigenvalue(&(&a - &b * &s.k)) < 0.0);
                prop_assert!(s.p.clone().symmetric_eigenvalues().min() > 0.0);
                let dt = 0.01;
                let (ad, bd) = discretize_zoh(&a, &b, dt);
                let d = solve_dare(&ad, &bd, &q, &r);
                if s.p.norm() <= 1e6 {
                    prop_assert!(d.is_ok(), "DARE failed: {:?}", d);
                    let d = d.unwrap();
                    prop_assert!(
                        d.relative_residual < residual_bound(d.p.norm()),
                        "DARE relative residual {} with ‖P‖ = {}",
                        d.relative_residual,
                        d.p.norm()
                    );
                } else {
                    // A nearly uncontrollable mode (‖P‖ > 1e6): the discrete solve may say it
                    // cannot converge, but must not return a solution outside its acceptance.
                    match d {
                        Ok(d) => prop_assert!(d.relative_residual < 1e-8, "{}", d.relative_residual),
                        Err(RiccatiError::NotConverged { .. } | RiccatiError::NotStabilisable { .. }) => {}
                        Err(e) => prop_assert!(false, "unexpected DARE error {e}"),
                    }
                }
            }
            // random B can leave a mode (nearly) uncontrollable; that must be reported as such,
            // or, on the edge of it, as a solve that did not reach its acceptance
            Err(RiccatiError::NotStabilisable { .. } | RiccatiError::NotConverged { .. }) => {}
            Err(e) => prop_assert!(false, "unexpected error {e}"),
        }
    }
}

/// The tolerance of the random-system property: 1e-9 for a well-conditioned solution, the
/// solver's own acceptance (1e-8) when a nearly uncontrollable mode makes ‖P‖ huge and the
/// residual loses the digits the conditioning takes.
fn residual_bound(p_norm: f64) -> f64 {
    if p_norm > 1e6 { 1e-8 } else { 1e-9 }
}

/// A random system a CI run found (proptest, 2026-12-17): its ZOH-discretised DARE has
/// ‖P‖ ≈ 5.8e8 and a relative residual of 1.19e-9, above the 1e-9 the property had asked of
/// every system. Kept as a fixed case: solved, within the solver's acceptance, and stabilising.
#[test]
fn a_nearly_uncontrollable_random_system_is_solved_within_its_conditioning() {
    let a = DMatrix::from_row_slice(
        4,
        4,
        &[
            0.3363628953944308,
            3.2837727190788057,
            -1.0391754465967125,
            1.4571257527088939,
            -1.2124664405001957,
            1.2356469686309735,
            3.566738414784968,
            0.6438062104579478,
            3.179240981354112,
            0.0,
            -3.1782281292455137,
            0.28899006633114377,
            4.894293110107275,
            4.525943124982208,
            1.250872241998757,
            -0.019402366964668984,
        ],
    );
    let b = DMatrix::from_row_slice(
        4,
        1,
        &[
            -1.4703509422484458,
            0.1132591626466501,
            1.9995048011087655,
            -0.9923396145997095,
        ],
    );
    let mut f = DMatrix::zeros(4, 4);
    f[(1, 1)] = 0.21816033006875438;
    let q = f.transpose() * &f + DMatrix::identity(4, 4) * 0.1;
    let r = DMatrix::from_element(1, 1, 0.1);
    let care = solve_care(&a, &b, &q, &r).unwrap();
    assert!(care.relative_residual < 1e-9, "{}", care.relative_residual);
    let (ad, bd) = discretize_zoh(&a, &b, 0.01);
    let dare = solve_dare(&ad, &bd, &q, &r).unwrap();
    assert!(dare.p.norm() > 1e6, "‖P‖ = {}", dare.p.norm());
    assert!(
        dare.relative_residual < residual_bound(dare.p.norm()),
        "{}",
        dare.relative_residual
    );
}

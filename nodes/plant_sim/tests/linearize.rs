//! Linearization and analysis: the notes' `A`, `B`, eigenvalues and the paper's eq. 6.

use approx::assert_relative_eq;
use nalgebra::{Matrix4, Vector4};
use plant_sim::linearize::{
    Complex, LinearModel, analyse, characteristic_polynomial, controllability, eigenvalues,
    linearize, linearize_upright, tilt_transfer_function,
};
use plant_sim::nonlinear::NonlinearPlant;
use plant_sim::paper_linear::{A5, B5, PaperLinearPlant};
use plant_sim::{PlantInput, State};

fn tilt_flip() -> Matrix4<f64> {
    Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, -1.0, -1.0))
}

/// The linearization of `docs/model.md` (section 2), written in the paper's tilt `φ = θₚ − π`
/// (its tilt rows and columns flipped).
fn notes_model() -> LinearModel {
    LinearModel {
        a: Matrix4::new(
            0.0, 1.0, 0.0, 0.0, //
            0.0, -3.09136, 6.04143, 0.0, //
            0.0, 0.0, 0.0, 1.0, //
            0.0, 62.36526, 169.16015, 0.0,
        ),
        b: Vector4::new(0.0, 0.24211, 0.0, -4.88437),
    }
}

fn assert_eigenvalues(actual: &[Complex], expected: &[f64]) {
    let mut expected = expected.to_vec();
    expected.sort_by(f64::total_cmp);
    assert_eq!(actual.len(), expected.len());
    for (a, e) in actual.iter().zip(&expected) {
        assert!(
            (a.re - e).abs() < 1e-4 && a.im.abs() < 1e-9,
            "{actual:?} vs {expected:?}"
        );
    }
}

#[test]
fn nonlinear_jacobian_matches_notes_after_tilt_flip() {
    let model = linearize_upright(&NonlinearPlant::table1());
    let t = tilt_flip();
    let notes = notes_model();
    let (a_expected, b_expected) = (t * notes.a * t, t * notes.b);
    for i in 0..4 {
        for j in 0..4 {
            assert!(
                (model.a[(i, j)] - a_expected[(i, j)]).abs() < 1e-4,
                "A[{i}][{j}] = {} vs {}",
                model.a[(i, j)],
                a_expected[(i, j)]
            );
        }
        assert!(
            (model.b[i] - b_expected[i]).abs() < 1e-4,
            "B[{i}] = {}",
            model.b[i]
        );
    }
    // B' = [0, +0.242, 0, +4.884]: positive voltage accelerates forward and tips forward
    assert!(model.b[1] > 0.0 && model.b[3] > 0.0);
}

#[test]
fn nonlinear_eigenvalues_match_notes() {
    let model = linearize_upright(&NonlinearPlant::table1());
    assert_eigenvalues(
        &eigenvalues(&model.a),
        &[0.0, -11.03238, -5.89442, 13.83544],
    );
}

#[test]
fn paper_linear_eigenvalues() {
    let model = linearize_upright(&PaperLinearPlant::new());
    assert_eigenvalues(&eigenvalues(&model.a), &[0.0, -8.14503, -3.97478, 9.48981]);
}

#[test]
fn paper_linear_jacobian_is_the_mapped_eq5() {
    let plant = PaperLinearPlant::new();
    let model = linearize_upright(&plant);
    let t = tilt_flip();
    let a5 = Matrix4::from_fn(|i, j| A5[i][j]);
    let b5 = Vector4::from_column_slice(&B5);
    assert_relative_eq!(model.a, t * a5 * t, epsilon = 1e-8);
    assert_relative_eq!(model.b, -(t * b5), epsilon = 1e-8);
    assert_relative_eq!(
        model.b,
        Vector4::new(0.0, 3.09, 0.0, 101.76),
        epsilon = 1e-8
    );
}

fn assert_within_fraction(actual: &[f64], expected: &[f64], fraction: f64) {
    assert_eq!(actual.len(), expected.len(), "{actual:?} vs {expected:?}");
    for (a, e) in actual.iter().zip(expected) {
        assert!(
            (a - e).abs() <= fraction * e.abs(),
            "{actual:?} vs {expected:?}"
        );
    }
}

#[test]
fn paper_linear_reproduces_eq6() {
    let model = linearize_upright(&PaperLinearPlant::new());
    let tf = tilt_transfer_function(&model);
    assert_eq!(tf.cancelled_roots_at_zero, 1);
    assert_within_fraction(&tf.numerator, &[101.8, 173.5], 0.005);
    assert_within_fraction(&tf.denominator, &[1.0, 2.63, -82.64, -307.3], 0.005);
}

#[test]
fn eq6_also_holds_in_the_papers_coordinates() {
    // θ and V both flip between eq. 5 and the project convention, so θ/V is the same.
    let model = LinearModel {
        a: Matrix4::from_fn(|i, j| A5[i][j]),
        b: Vector4::from_column_slice(&B5),
    };
    let tf = tilt_transfer_function(&model);
    assert_within_fraction(&tf.numerator, &[101.8, 173.5], 0.005);
    assert_within_fraction(&tf.denominator, &[1.0, 2.63, -82.64, -307.3], 0.005);
}

#[test]
fn transfer_function_matches_resolvent() {
    let model = linearize_upright(&NonlinearPlant::table1());
    let tf = tilt_transfer_function(&model);
    // C·(sI − A)⁻¹·B at a real s away from the poles
    let s = 2.5;
    let resolvent = (Matrix4::identity() * s - model.a)
        .try_inverse()
        .expect("s is not a pole");
    let direct = (resolvent * model.b)[2];
    let value = tf.evaluate(Complex { re: s, im: 0.0 });
    assert_relative_eq!(value.re, direct, max_relative = 1e-9);
    assert!(value.im.abs() < 1e-12);
}

#[test]
fn characteristic_polynomial_roots_are_the_eigenvalues() {
    let model = linearize_upright(&NonlinearPlant::table1());
    let p = characteristic_polynomial(&model.a);
    assert_eq!(p.len(), 5);
    assert_eq!(p[0], 1.0);
    for z in eigenvalues(&model.a) {
        let value = p.iter().fold(0.0, |acc, c| acc * z.re + c);
        assert!(value.abs() < 1e-6 * 169.0 * 14.0, "p({}) = {value}", z.re);
    }
}

#[test]
fn both_models_are_controllable() {
    for model in [
        linearize_upright(&NonlinearPlant::table1()),
        linearize_upright(&PaperLinearPlant::new()),
    ] {
        let c = controllability(&model);
        assert_eq!(c.rank, 4, "{c:?}");
        assert!(c.is_controllable());
    }
}

#[test]
fn uncontrollable_model_has_lower_rank() {
    // a voltage that reaches only x: the tilt subsystem is unreachable
    let model = LinearModel {
        a: Matrix4::new(
            0.0, 1.0, 0.0, 0.0, //
            0.0, -1.0, 0.0, 0.0, //
            0.0, 0.0, 0.0, 1.0, //
            0.0, 0.0, 100.0, 0.0,
        ),
        b: Vector4::new(0.0, 1.0, 0.0, 0.0),
    };
    assert_eq!(controllability(&model).rank, 2);
}

#[test]
fn linearize_away_from_upright_sees_the_tilt() {
    // at θ = 0.3 rad the gravity column shrinks like cos θ (roughly) and ẍ depends on θ
    let plant = NonlinearPlant::table1();
    let at = State {
        tilt_rad: 0.3,
        ..State::UPRIGHT
    };
    let upright = linearize_upright(&plant);
    let tilted = linearize(&plant, &at, &PlantInput::default());
    assert!(tilted.a[(3, 2)] < upright.a[(3, 2)]);
    assert!(tilted.a.iter().all(|v| v.is_finite()));
}

#[test]
fn analysis_serializes() {
    let analysis = analyse(&linearize_upright(&NonlinearPlant::table1()));
    assert_eq!(analysis.eigenvalues.len(), 4);
    assert_eq!(analysis.controllability.rank, 4);
    assert_eq!(analysis.tilt_transfer_function.cancelled_roots_at_zero, 1);
    assert_eq!(analysis.tilt_transfer_function.numerator.len(), 2);
    assert_eq!(analysis.tilt_transfer_function.denominator.len(), 4);
}

#[test]
#[ignore = "prints the measured numbers for the report"]
fn print_numbers() {
    for (name, model) in [
        ("nonlinear", linearize_upright(&NonlinearPlant::table1())),
        ("paper-linear", linearize_upright(&PaperLinearPlant::new())),
    ] {
        println!("{name}: A = {:.6} B = {:.6}", model.a, model.b.transpose());
        println!("{name}: {:#?}", analyse(&model));
    }
}

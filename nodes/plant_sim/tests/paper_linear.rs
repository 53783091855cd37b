//! The paper's eq. 5 plant: the published matrices, the mapping, and RK4 against `exp(A·t)`.

use approx::assert_relative_eq;
use nalgebra::{Matrix4, Matrix5, Vector4, Vector5};
use plant_sim::paper_linear::PaperLinearPlant;
use plant_sim::rk4::rk4_integrate;
use plant_sim::{Plant, PlantInput};
use proptest::prelude::*;

#[test]
fn derivative_is_the_mapped_eq5() {
    let plant = PaperLinearPlant::new();
    // one state and input, checked by hand against the printed rows in the paper's coordinates
    let (x, xd, th, thd, v) = (0.2, -0.1, 0.05, 0.3, 1.5);
    let d = plant.derivative(
        &Vector4::new(x, xd, th, thd),
        &PlantInput {
            voltage_v: v,
            ..Default::default()
        },
    );
    // paper coordinates: θ₅ = −θ, V₅ = −V
    let (th5, thd5, v5) = (-th, -thd, -v);
    let xdd = -2.63 * xd + 2.95 * th5 - 3.09 * v5;
    let thdd5 = 30.47 * xd + 82.64 * th5 + 101.76 * v5;
    assert_relative_eq!(
        d,
        Vector4::new(xd, xdd, -thd5, -thdd5),
        max_relative = 1e-14
    );
}

#[test]
fn positive_voltage_drives_forward() {
    let d = PaperLinearPlant::new().derivative(
        &Vector4::zeros(),
        &PlantInput {
            voltage_v: 1.0,
            ..Default::default()
        },
    );
    assert!(d[1] > 0.0);
}

#[test]
fn friction_only_touches_velocity_columns() {
    let plain = PaperLinearPlant::new();
    let damped = PaperLinearPlant::new().with_viscous_friction(3.0);
    let u = PlantInput::default();
    let still = Vector4::new(1.0, 0.0, 0.1, 0.2);
    assert_eq!(plain.derivative(&still, &u), damped.derivative(&still, &u));
    let moving = Vector4::new(0.0, 1.0, 0.0, 0.0);
    assert!(damped.derivative(&moving, &u)[1] < plain.derivative(&moving, &u)[1]);
}

/// The exact solution of `ṡ = A·s + d` from `s0` after `t`, via the augmented exponential.
fn exact(a: &Matrix4<f64>, d: &Vector4<f64>, s0: &Vector4<f64>, t: f64) -> Vector4<f64> {
    let mut m = Matrix5::zeros();
    m.fixed_view_mut::<4, 4>(0, 0).copy_from(a);
    m.fixed_view_mut::<4, 1>(0, 4).copy_from(d);
    let e = (m * t).exp();
    let s = e * Vector5::new(s0[0], s0[1], s0[2], s0[3], 1.0);
    Vector4::new(s[0], s[1], s[2], s[3])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn rk4_matches_the_matrix_exponential(
        voltage in -5.0..5.0f64,
        force in -3.0..3.0f64,
        torque in -0.2..0.2f64,
        s0 in prop::array::uniform4(-0.2..0.2f64),
        steps in 50usize..300,
    ) {
        let plant = PaperLinearPlant::new();
        let u = PlantInput { voltage_v: voltage, body_force_n: force, pitch_torque_n_m: torque };
        let s0 = Vector4::from(s0);
        let h = 1e-3;
        let d = plant.b() * voltage
            + plant.body_force_column() * force
            + plant.pitch_torque_column() * torque;
        let want = exact(&plant.a(), &d, &s0, h * steps as f64);
        let got = rk4_integrate(&plant, &s0, &u, h, steps);
        let err = (got - want).abs().max();
        prop_assert!(err < 1e-9 * want.abs().max().max(1.0), "error {} on {}", err, want);
    }
}

//! RK4: fourth-order convergence and exactness on polynomials it must integrate exactly.

use nalgebra::Vector4;
use plant_sim::nonlinear::NonlinearPlant;
use plant_sim::rk4::{rk4_integrate, rk4_step};
use plant_sim::{Plant, PlantInput};

fn final_state(step_s: f64, duration_s: f64) -> Vector4<f64> {
    let plant = NonlinearPlant::table1();
    let u = PlantInput {
        voltage_v: 1.5,
        body_force_n: 0.3,
        pitch_torque_n_m: -0.01,
    };
    let n = (duration_s / step_s).round() as usize;
    rk4_integrate(&plant, &Vector4::new(0.0, 0.1, 0.1, -0.2), &u, step_s, n)
}

#[test]
fn convergence_order_is_four() {
    let duration = 0.4;
    let reference = final_state(1e-4, duration);
    let coarse = (final_state(0.01, duration) - reference).norm();
    let fine = (final_state(0.005, duration) - reference).norm();
    let ratio = coarse / fine;
    assert!(
        (13.0..19.0).contains(&ratio),
        "error ratio {ratio} ({coarse} / {fine})"
    );
}

/// `ṡ = (1, 2t-like, …)`: a plant whose exact solution is a cubic in time.
struct Cubic;
impl Plant for Cubic {
    fn name(&self) -> &'static str {
        "cubic"
    }
    fn derivative(&self, s: &Vector4<f64>, u: &PlantInput) -> Vector4<f64> {
        // s₀ = t, s₁ = t², s₂ = t³, s₃ grows with the input
        Vector4::new(1.0, 2.0 * s[0], 3.0 * s[1], u.voltage_v)
    }
}

#[test]
fn integrates_cubics_exactly_with_the_input_held() {
    let u = PlantInput {
        voltage_v: 2.0,
        ..Default::default()
    };
    let s = rk4_integrate(&Cubic, &Vector4::zeros(), &u, 0.25, 8);
    assert!((s[0] - 2.0).abs() < 1e-14);
    assert!((s[1] - 4.0).abs() < 1e-13);
    assert!((s[2] - 8.0).abs() < 1e-12);
    assert!((s[3] - 4.0).abs() < 1e-14);
    assert_eq!(rk4_integrate(&Cubic, &s, &u, 0.1, 0), s);
    assert_eq!(
        rk4_step(&Cubic, &Vector4::zeros(), &u, 0.25),
        rk4_integrate(&Cubic, &Vector4::zeros(), &u, 0.25, 1)
    );
}

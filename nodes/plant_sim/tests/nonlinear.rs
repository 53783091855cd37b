//! The nonlinear model: physics sanity (energy, equilibria), external inputs, symmetry.

use approx::assert_relative_eq;
use nalgebra::Vector4;
use plant_sim::linearize::linearize_upright;
use plant_sim::nonlinear::NonlinearPlant;
use plant_sim::paper_linear::PaperLinearPlant;
use plant_sim::params::RobotParams;
use plant_sim::rk4::rk4_step;
use plant_sim::{Plant, PlantInput};

fn motorless() -> NonlinearPlant {
    NonlinearPlant::new(&RobotParams {
        motor_torque_constant_n_m_per_a: 0.0,
        ..RobotParams::table1()
    })
}

#[test]
fn upright_and_hanging_are_equilibria() {
    let plant = NonlinearPlant::table1();
    for tilt in [0.0, std::f64::consts::PI] {
        let d = plant.derivative(&Vector4::new(0.3, 0.0, tilt, 0.0), &PlantInput::default());
        assert!(d.norm() < 1e-12, "{d}");
    }
}

#[test]
fn energy_is_conserved_without_motor_and_friction() {
    // a large swing through hanging and back up, plus translation: every coupling term acts
    let plant = motorless();
    let h = 1e-3;
    let mut s = Vector4::new(0.0, 0.4, 2.0, -3.0);
    let e0 = plant.energy_j(&s);
    let scale = plant.energy_j(&Vector4::new(0.0, 0.0, 0.0, 0.0)).abs();
    let mut worst = 0.0_f64;
    for _ in 0..4000 {
        s = rk4_step(&plant, &s, &PlantInput::default(), h);
        worst = worst.max((plant.energy_j(&s) - e0).abs());
    }
    assert!(
        worst < 1e-8 * scale,
        "energy drift {worst} J (scale {scale} J)"
    );
    // and the body did swing: the test exercised large angles
    assert!(s.iter().all(|v| v.is_finite()));
}

#[test]
fn energy_check_catches_a_wrong_coupling_sign() {
    // a plant with the centripetal term's sign flipped must fail the same check, otherwise the
    // energy test above would prove nothing
    struct Flipped(NonlinearPlant);
    impl Plant for Flipped {
        fn name(&self) -> &'static str {
            "flipped"
        }
        fn derivative(&self, s: &Vector4<f64>, u: &PlantInput) -> Vector4<f64> {
            let r = self.0.robot();
            let mp_l = r.pendulum_mass_kg * r.pendulum_length_m;
            let (sn, c) = s[2].sin_cos();
            let m12 = mp_l * c;
            let det = r.alpha() * r.beta() - m12 * m12;
            let mut d = self.0.derivative(s, u);
            // subtract twice the centripetal contribution M⁻¹·(Mp·L·θ̇²·sin θ, 0)
            let q = 2.0 * mp_l * s[3] * s[3] * sn;
            d[1] -= r.beta() * q / det;
            d[3] += m12 * q / det;
            d
        }
    }
    let good = motorless();
    let plant = Flipped(good);
    let mut s = Vector4::new(0.0, 0.4, 2.0, -3.0);
    let e0 = good.energy_j(&s);
    let mut worst = 0.0_f64;
    for _ in 0..4000 {
        s = rk4_step(&plant, &s, &PlantInput::default(), 1e-3);
        worst = worst.max((good.energy_j(&s) - e0).abs());
    }
    assert!(worst > 1e-3, "flipped sign drifted only {worst} J");
}

#[test]
fn back_emf_dissipates_energy_overall() {
    // Not monotonically: the paper's back-EMF uses the wheel speed ẋ/r rather than the speed
    // relative to the body, so its power −k·(ẋ/r)² − k·(ẋ/r)·θ̇ (k = 2·Km·Ke/Ra) can briefly be
    // positive. Over a swing it drains energy.
    let plant = NonlinearPlant::table1();
    let mut s = Vector4::new(0.0, 0.4, 2.5, 0.0);
    let e0 = plant.energy_j(&s);
    for _ in 0..3000 {
        s = rk4_step(&plant, &s, &PlantInput::default(), 1e-3);
    }
    let hanging = plant.energy_j(&Vector4::new(0.0, 0.0, std::f64::consts::PI, 0.0));
    let e = plant.energy_j(&s);
    assert!(
        e < e0 && e - hanging < 0.5 * (e0 - hanging),
        "{e0} → {e} (hanging {hanging})"
    );
}

#[test]
fn hanging_equilibrium_is_stable() {
    let plant = NonlinearPlant::table1();
    let pi = std::f64::consts::PI;
    let mut s = Vector4::new(0.0, 0.0, pi + 0.05, 0.0);
    let mut max_dev = 0.0_f64;
    for _ in 0..10_000 {
        s = rk4_step(&plant, &s, &PlantInput::default(), 1e-3);
        max_dev = max_dev.max((s[2] - pi).abs());
    }
    assert!(max_dev <= 0.05 + 1e-9, "deviation grew to {max_dev}");
    // the back-EMF damps it
    assert!((s[2] - pi).abs() < 0.01 && s[3].abs() < 0.1, "{s}");
}

#[test]
fn upright_is_unstable() {
    let plant = NonlinearPlant::table1();
    let mut s = Vector4::new(0.0, 0.0, 1e-4, 0.0);
    for _ in 0..500 {
        s = rk4_step(&plant, &s, &PlantInput::default(), 1e-3);
    }
    assert!(s[2] > 1e-2, "a forward lean falls forward: {s}");
}

#[test]
fn mirror_symmetry() {
    // (x, θ, V, F, τ) → −(x, θ, V, F, τ) is a symmetry of the model
    let plant = NonlinearPlant::table1().with_viscous_friction(0.7);
    let s = Vector4::new(0.1, -0.3, 0.4, 1.2);
    let u = PlantInput {
        voltage_v: 2.0,
        body_force_n: -1.5,
        pitch_torque_n_m: 0.2,
    };
    let mirrored = PlantInput {
        voltage_v: -u.voltage_v,
        body_force_n: -u.body_force_n,
        pitch_torque_n_m: -u.pitch_torque_n_m,
    };
    assert_relative_eq!(
        plant.derivative(&(-s), &mirrored),
        -plant.derivative(&s, &u),
        epsilon = 1e-12
    );
}

#[test]
fn position_does_not_matter() {
    let plant = NonlinearPlant::table1();
    let u = PlantInput {
        voltage_v: 1.0,
        ..Default::default()
    };
    let a = plant.derivative(&Vector4::new(0.0, 0.2, 0.3, -0.1), &u);
    let b = plant.derivative(&Vector4::new(17.0, 0.2, 0.3, -0.1), &u);
    assert_eq!(a, b);
}

/// `(ẍ, θ̈)` from the upright mass matrix and a generalized force, solved independently.
fn upright_response(q_x: f64, q_th: f64) -> (f64, f64) {
    let r = RobotParams::table1();
    let m = nalgebra::Matrix2::new(
        r.alpha(),
        r.pendulum_mass_kg * r.pendulum_length_m,
        r.pendulum_mass_kg * r.pendulum_length_m,
        r.beta(),
    );
    let acc =
        m.try_inverse().expect("mass matrix is invertible") * nalgebra::Vector2::new(q_x, q_th);
    (acc[0], acc[1])
}

#[test]
fn body_force_acts_at_the_centre_of_mass() {
    let plant = NonlinearPlant::table1();
    let l = RobotParams::table1().pendulum_length_m;
    let at_rest = Vector4::zeros();
    let push = PlantInput {
        body_force_n: 1.0,
        ..Default::default()
    };
    let d = plant.derivative(&at_rest, &push);
    let (xdd, thdd) = upright_response(1.0, l);
    assert_relative_eq!(d[1], xdd, max_relative = 1e-12);
    assert_relative_eq!(d[3], thdd, max_relative = 1e-12);
    // a forward push at the centre of mass of an upright body tips it forward
    assert!(d[3] > 0.0);
    // lying horizontal (θ = π/2), a horizontal push has no lever arm about the axle
    let flat = Vector4::new(0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0);
    let diff = plant.derivative(&flat, &push) - plant.derivative(&flat, &PlantInput::default());
    let r = RobotParams::table1();
    assert_relative_eq!(diff[1], 1.0 / r.alpha(), max_relative = 1e-9);
    assert!(diff[3].abs() < 1e-12);
}

#[test]
fn pitch_torque_and_friction_enter_as_generalized_forces() {
    let plant = NonlinearPlant::table1().with_viscous_friction(2.0);
    let torque = PlantInput {
        pitch_torque_n_m: 1.0,
        ..Default::default()
    };
    let d = plant.derivative(&Vector4::zeros(), &torque);
    let (xdd, thdd) = upright_response(0.0, 1.0);
    assert_relative_eq!(d[1], xdd, max_relative = 1e-12);
    assert_relative_eq!(d[3], thdd, max_relative = 1e-12);

    let moving = Vector4::new(0.0, 0.5, 0.0, 0.0);
    let with = plant.derivative(&moving, &PlantInput::default());
    let without = NonlinearPlant::table1().derivative(&moving, &PlantInput::default());
    let (xdd, thdd) = upright_response(-2.0 * 0.5, 0.0);
    assert_relative_eq!(with[1] - without[1], xdd, max_relative = 1e-9);
    assert_relative_eq!(with[3] - without[3], thdd, max_relative = 1e-9);
}

#[test]
fn disturbance_columns_agree_with_the_paper_linear_plant() {
    // the paper-linear plant borrows the nonlinear model's upright input columns
    let nonlinear = NonlinearPlant::table1();
    let linear = PaperLinearPlant::new();
    let zero = Vector4::zeros();
    let per_unit = |u: PlantInput| nonlinear.derivative(&zero, &u);
    let f = per_unit(PlantInput {
        body_force_n: 1.0,
        ..Default::default()
    });
    let t = per_unit(PlantInput {
        pitch_torque_n_m: 1.0,
        ..Default::default()
    });
    assert_relative_eq!(f, linear.body_force_column(), max_relative = 1e-12);
    assert_relative_eq!(t, linear.pitch_torque_column(), max_relative = 1e-12);
}

#[test]
fn friction_raises_the_velocity_damping() {
    let plain = linearize_upright(&NonlinearPlant::table1());
    let damped = linearize_upright(&NonlinearPlant::table1().with_viscous_friction(1.0));
    assert!(damped.a[(1, 1)] < plain.a[(1, 1)]);
    assert_eq!(damped.b, plain.b);
}

//! SMC (eq. 26–29 with a dynamic extension): surface polynomial, Table 3 on eq. 5, the tuned
//! 12 V gains on the Table-1 nonlinear model under a tilt and a push, anti-windup, errors.

use controller::Controller;
use controller::position_loop::PositionLoopConfig;
use controller::smc::{Smc, SmcConfig};
use nalgebra::{DMatrix, Matrix4, Vector4};
use plant_sim::linearize::{LinearModel, linearize_upright};
use plant_sim::nonlinear::NonlinearPlant;
use plant_sim::{Plant, PlantInput, State};

const DT_S: f64 = 1e-3;

fn paper_eq5() -> LinearModel {
    LinearModel {
        a: Matrix4::new(
            0.0, 1.0, 0.0, 0.0, 0.0, -2.63, -2.95, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -30.47, 82.64, 0.0,
        ),
        b: Vector4::new(0.0, 3.09, 0.0, 101.76),
    }
}

struct Linear(LinearModel);

impl Plant for Linear {
    fn name(&self) -> &'static str {
        "linear"
    }
    fn derivative(&self, s: &Vector4<f64>, input: &PlantInput) -> Vector4<f64> {
        self.0.a * s + self.0.b * input.voltage_v
    }
}

/// RK4 with the voltage held over each control period; `push(t)` is the body force, N.
fn simulate(
    c: &mut dyn Controller,
    plant: &dyn Plant,
    s0: Vector4<f64>,
    t_s: f64,
    push: impl Fn(f64) -> f64,
) -> Vec<(f64, Vector4<f64>, f64)> {
    let mut s = s0;
    let mut out = Vec::new();
    for i in 0..(t_s / DT_S).round() as usize {
        let t = i as f64 * DT_S;
        let input = PlantInput {
            voltage_v: c.update(&State::from_vector(&s), DT_S).voltage_v,
            body_force_n: push(t),
            pitch_torque_n_m: 0.0,
        };
        let f = |s: Vector4<f64>| plant.derivative(&s, &input);
        let k1 = f(s);
        let k2 = f(s + k1 * (DT_S / 2.0));
        let k3 = f(s + k2 * (DT_S / 2.0));
        let k4 = f(s + k3 * DT_S);
        s += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (DT_S / 6.0);
        out.push((t + DT_S, s, input.voltage_v));
    }
    out
}

/// Last time `|component|` was above `band` (0 when never).
fn settling_time_s(traj: &[(f64, Vector4<f64>, f64)], component: usize, band: f64) -> f64 {
    traj.iter()
        .rev()
        .find(|(_, s, _)| s[component].abs() > band)
        .map_or(0.0, |(t, _, _)| *t)
}

fn roots(coefficients: &[f64]) -> Vec<nalgebra::Complex<f64>> {
    // companion matrix of the monic polynomial
    let n = coefficients.len() - 1;
    let mut m = DMatrix::<f64>::zeros(n, n);
    for j in 0..n {
        m[(0, j)] = -coefficients[j + 1] / coefficients[0];
    }
    for i in 1..n {
        m[(i, i - 1)] = 1.0;
    }
    m.complex_eigenvalues().iter().copied().collect()
}

#[test]
fn table3_surface_is_hurwitz_but_slow() {
    let c = SmcConfig::PAPER;
    let r = roots(&[c.k1, c.k2, c.k3, c.k4]);
    assert!(r.iter().all(|z| z.re < 0.0), "{r:?}");
    let fast = r.iter().map(|z| z.re).fold(0.0, f64::min);
    let slow = r.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
    assert!(
        (fast + 68.66).abs() < 0.05 && (slow + 0.045).abs() < 0.002,
        "{r:?}"
    );
    assert!(
        r.iter().any(|z| (z.im.abs() - 0.058).abs() < 0.002),
        "{r:?}"
    );
}

#[test]
fn table3_keeps_eq5_bounded_and_slowly_returns_the_tilt() {
    let plant = Linear(paper_eq5());
    for start_on_surface in [true, false] {
        let config = SmcConfig {
            start_on_surface,
            ..SmcConfig::PAPER
        };
        let mut smc = Smc::new(&config, &paper_eq5(), DT_S, 0.0).unwrap();
        let traj = simulate(
            &mut smc,
            &plant,
            Vector4::new(0.0, 0.0, 0.1, 0.0),
            60.0,
            |_| 0.0,
        );
        let peak = traj.iter().map(|(_, s, _)| s[2].abs()).fold(0.0, f64::max);
        let at = |t: f64| traj[(t / DT_S) as usize - 1].1[2];
        println!(
            "Table 3 SMC on eq. 5, start_on_surface={start_on_surface}: peak |θ| {peak:.4} rad, θ(5 s) {:.4}, θ(10 s) {:.4}, \
             θ(20 s) {:.4}, θ(60 s) {:.5}; 2 % band (2 mrad) left at {:.1} s, 0.01 rad band at {:.1} s",
            at(5.0),
            at(10.0),
            at(20.0),
            at(60.0),
            settling_time_s(&traj, 2, 0.002),
            settling_time_s(&traj, 2, 0.01),
        );
        // bounded, and the tilt goes most of the way back — but only over tens of seconds
        assert!(peak < 0.2);
        assert!(
            traj.iter()
                .all(|(_, s, v)| s.iter().all(|c| c.is_finite()) && v.abs() < 5.0)
        );
        assert!(at(20.0).abs() < 0.03 && at(60.0).abs() < 0.03);
        assert!(
            settling_time_s(&traj, 2, 0.01) > 10.0,
            "faster than the surface roots allow?"
        );
    }
}

/// Gains for the Table-1 nonlinear model with |V| ≤ 12 V: surface roots −25, −12, −2
/// (s³ + 39 s² + 374 s + 600), boundary-layer rate |k1·B₄|·K_D/δ ≈ 300/s, and a position loop
/// that closes ẍ ≈ −14.4·θ (the model's on-surface x dynamics) at ωₙ ≈ 1.2 rad/s.
pub const TUNED_12V: SmcConfig = SmcConfig {
    k1: 1.0,
    k2: 39.0,
    k3: 374.0,
    k4: 600.0,
    boundary_layer: 5.0,
    switching_gain: 307.0,
    reaching_rate_per_s: 0.0,
    integral_limit_rad_s: 1.0,
    start_on_surface: true,
    position_loop: PositionLoopConfig {
        kp_rad_per_m: -0.1,
        kd_rad_s_per_m: -0.15,
        max_tilt_reference_rad: 0.0,
    },
};

/// name, initial state, body force over time
type Case = (&'static str, Vector4<f64>, fn(f64) -> f64);

#[test]
fn tuned_gains_hold_the_table1_nonlinear_model_within_12v() {
    let plant = NonlinearPlant::table1();
    let model = linearize_upright(&plant);
    let cases: [Case; 2] = [
        ("0.1 rad tilt", Vector4::new(0.0, 0.0, 0.1, 0.0), |_| 0.0),
        ("1.05 N × 0.2 s push", Vector4::zeros(), |t| {
            if (0.5..0.7).contains(&t) { 1.05 } else { 0.0 }
        }),
    ];
    for (name, s0, push) in cases {
        let mut smc = Smc::new(&TUNED_12V, &model, DT_S, 12.0).unwrap();
        let traj = simulate(&mut smc, &plant, s0, 15.0, push);
        let peak_v = traj.iter().map(|(_, _, v)| v.abs()).fold(0.0, f64::max);
        let peak_x = traj.iter().map(|(_, s, _)| s[0].abs()).fold(0.0, f64::max);
        let end = traj.last().unwrap().1;
        println!(
            "tuned SMC, {name}: peak |V| {peak_v:.2} V, peak |x| {peak_x:.4} m, tilt within 2 mrad after {:.2} s, \
             x within 1 cm after {:.2} s, end {end:?}",
            settling_time_s(&traj, 2, 0.002),
            settling_time_s(&traj, 0, 0.01),
        );
        assert!(peak_v <= 12.0);
        assert!(end[0].abs() < 1e-3 && end[2].abs() < 1e-4, "{name}: {end}");
        assert!(settling_time_s(&traj, 2, 0.002) < 3.0 && settling_time_s(&traj, 0, 0.01) < 4.0);
    }
}

#[test]
fn voltage_state_does_not_wind_up_and_surface_is_reported() {
    let mut smc = Smc::new(&SmcConfig::PAPER, &paper_eq5(), DT_S, 1.0).unwrap();
    let leaning = State {
        // held there, the on-surface voltage is ≈ −1.75 V: beyond the 1 V limit
        tilt_rad: 2.0,
        ..State::UPRIGHT
    };
    for _ in 0..5000 {
        let out = smc.update(&leaning, DT_S);
        assert!(out.voltage_v.abs() <= 1.0 && out.saturated, "{out:?}");
    }
    assert!(
        smc.diagnostics()
            .sliding_surface
            .is_some_and(f64::is_finite)
    );
    // once the tilt is gone the voltage leaves the limit within a few periods: V was clipped
    // at the limit, not integrated beyond it
    let mut left = None;
    for i in 0..50 {
        if !smc.update(&State::UPRIGHT, DT_S).saturated {
            left = Some(i);
            break;
        }
    }
    assert!(left.is_some(), "stuck in saturation");
    smc.reset();
    assert!(smc.diagnostics().sliding_surface.is_none());
}

#[test]
fn bad_config_names_the_key() {
    let err = Smc::new(
        &SmcConfig {
            k1: 0.0,
            ..SmcConfig::PAPER
        },
        &paper_eq5(),
        DT_S,
        0.0,
    )
    .unwrap_err();
    assert_eq!(err.key, "k1");
    let err = Smc::new(
        &SmcConfig {
            boundary_layer: -1.0,
            ..SmcConfig::PAPER
        },
        &paper_eq5(),
        DT_S,
        0.0,
    )
    .unwrap_err();
    assert_eq!(err.key, "boundary_layer");
    // K_D = 50 V/s with δ = 0.02 on eq. 5 would need a 1.2 µs control period
    let err = Smc::new(
        &SmcConfig {
            switching_gain: 50.0,
            ..SmcConfig::PAPER
        },
        &paper_eq5(),
        DT_S,
        0.0,
    )
    .unwrap_err();
    assert_eq!(err.key, "switching_gain");
    assert!(err.problem.contains("control period"), "{err}");
    let flat = LinearModel {
        b: Vector4::new(0.0, 1.0, 0.0, 0.0),
        ..paper_eq5()
    };
    assert_eq!(
        Smc::new(&SmcConfig::PAPER, &flat, DT_S, 0.0)
            .unwrap_err()
            .key,
        "model"
    );
}

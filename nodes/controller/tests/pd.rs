//! PD (eq. 7): the law, Table 3's closed-loop poles on eq. 5, anti-windup and a tuned cascade.

use controller::Controller;
use controller::pd::{Pd, PdConfig};
use controller::position_loop::PositionLoopConfig;
use nalgebra::{Matrix4, RowVector4, Vector4};
use plant_sim::State;

fn paper_eq5() -> (Matrix4<f64>, Vector4<f64>) {
    (
        Matrix4::new(
            0.0, 1.0, 0.0, 0.0, 0.0, -2.63, -2.95, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -30.47, 82.64, 0.0,
        ),
        Vector4::new(0.0, 3.09, 0.0, 101.76),
    )
}

fn table1() -> (Matrix4<f64>, Vector4<f64>) {
    (
        Matrix4::new(
            0.0, 1.0, 0.0, 0.0, 0.0, -3.09136, -6.04143, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -62.36526,
            169.16015, 0.0,
        ),
        Vector4::new(0.0, 0.24211, 0.0, 4.88437),
    )
}

/// RK4 of `ṡ = A·s + B·V` with `V` held over the period: returns the state trajectory.
fn simulate(
    c: &mut dyn Controller,
    a: Matrix4<f64>,
    b: Vector4<f64>,
    s0: Vector4<f64>,
    t_s: f64,
) -> Vec<(Vector4<f64>, f64)> {
    let dt = 1e-3;
    let mut s = s0;
    let mut out = Vec::new();
    for _ in 0..(t_s / dt) as usize {
        let v = c.update(&State::from_vector(&s), dt).voltage_v;
        let f = |s: Vector4<f64>| a * s + b * v;
        let k1 = f(s);
        let k2 = f(s + k1 * (dt / 2.0));
        let k3 = f(s + k2 * (dt / 2.0));
        let k4 = f(s + k3 * dt);
        s += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        out.push((s, v));
    }
    out
}

#[test]
fn law_is_minus_kp_theta_minus_kd_rate() {
    let mut pd = Pd::new(&PdConfig::PAPER, 0.0).unwrap();
    let state = State {
        tilt_rad: 0.1,
        tilt_rate_rad_s: -0.5,
        position_m: 3.0,
        velocity_m_s: 1.0,
    };
    let out = pd.update(&state, 1e-3);
    assert!((out.voltage_v - -(2.8 * 0.1 + 0.027 * -0.5)).abs() < 1e-15);
    // the position loop is off by default: x and ẋ do not matter
    assert!(pd.diagnostics().tilt_reference_rad.is_none());
}

#[test]
fn table3_closed_loop_poles_on_eq5() {
    let (a, b) = paper_eq5();
    let k = RowVector4::new(0.0, 0.0, 2.8, 0.027);
    let mut poles: Vec<_> = (a - b * k).complex_eigenvalues().iter().copied().collect();
    poles.sort_by(|p, q| p.re.total_cmp(&q.re).then(p.im.total_cmp(&q.im)));
    let expected = [
        (-2.249, -14.070),
        (-2.249, 14.070),
        (-0.879, 0.0),
        (0.0, 0.0),
    ];
    for (p, (re, im)) in poles.iter().zip(expected) {
        assert!(
            (p.re - re).abs() < 1e-3 && (p.im - im).abs() < 1e-3,
            "{poles:?}"
        );
    }
}

#[test]
fn table3_returns_the_tilt_of_eq5_to_zero() {
    let (a, b) = paper_eq5();
    let mut pd = Pd::new(&PdConfig::PAPER, 0.0).unwrap();
    let traj = simulate(&mut pd, a, b, Vector4::new(0.0, 0.0, 0.1, 0.0), 8.0);
    assert!(traj.iter().all(|(s, _)| s[2].abs() < 0.2));
    assert!(traj.last().unwrap().0[2].abs() < 1e-3);
}

#[test]
fn integral_removes_a_constant_offset_and_does_not_wind_up() {
    let config = PdConfig {
        ki: 5.0,
        ..PdConfig::PAPER
    };
    let mut pd = Pd::new(&config, 1.0).unwrap();
    // a held tilt saturates the output; the integral must not grow while it does
    let held = State {
        tilt_rad: 1.0,
        ..State::UPRIGHT
    };
    for _ in 0..10_000 {
        let out = pd.update(&held, 1e-3);
        assert!(out.saturated && out.voltage_v == -1.0);
    }
    // back at upright the output leaves saturation at once (no stored windup)
    let out = pd.update(&State::UPRIGHT, 1e-3);
    assert!(out.voltage_v.abs() < 1e-12, "{out:?}");
    // unsaturated, the integral accumulates: e = −0.01 rad for 1 s → ∫e = −0.01 rad·s
    let mut pd = Pd::new(&config, 0.0).unwrap();
    let small = State {
        tilt_rad: 0.01,
        ..State::UPRIGHT
    };
    let mut last = 0.0;
    for _ in 0..1000 {
        last = pd.update(&small, 1e-3).voltage_v;
    }
    assert!((last - (-2.8 * 0.01 + 5.0 * -0.01)).abs() < 1e-9, "{last}");
    pd.reset();
    assert!((pd.update(&small, 0.0).voltage_v - -0.028).abs() < 1e-12);
}

#[test]
fn bad_config_names_the_key() {
    let config = PdConfig {
        kd: f64::NAN,
        ..PdConfig::PAPER
    };
    assert_eq!(Pd::new(&config, 0.0).unwrap_err().key, "kd");
    let config = PdConfig {
        position_loop: PositionLoopConfig {
            max_tilt_reference_rad: -1.0,
            ..Default::default()
        },
        ..PdConfig::PAPER
    };
    assert_eq!(
        Pd::new(&config, 0.0).unwrap_err().key,
        "position_loop.max_tilt_reference_rad"
    );
}

/// The tuned cascade for the Table-1 model at 12 V: the PD + position loop is the static
/// feedback `K = [kp·kpx, kp·kdx, kp, kd]`, chosen equal to the LQR gain for
/// Q = diag(1000, 1, 15, 1), R = 1.
pub const TUNED_12V: PdConfig = PdConfig {
    kp: 111.4,
    kd: 7.918,
    ki: 0.0,
    position_loop: PositionLoopConfig {
        kp_rad_per_m: -0.2839,
        kd_rad_s_per_m: -0.3154,
        max_tilt_reference_rad: 0.0,
    },
};

#[test]
fn tuned_cascade_brings_tilt_and_position_back_on_the_table1_model_within_12v() {
    let (a, b) = table1();
    let mut pd = Pd::new(&TUNED_12V, 12.0).unwrap();
    let traj = simulate(&mut pd, a, b, Vector4::new(0.0, 0.0, 0.1, 0.0), 10.0);
    assert!(traj.iter().all(|(_, v)| v.abs() <= 12.0));
    let (end, _) = traj.last().unwrap();
    assert!(end[0].abs() < 1e-3 && end[2].abs() < 1e-4, "{end}");
}

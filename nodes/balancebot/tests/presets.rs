//! The built-in presets are what their `tuning` notes say they are.

use balancebot::setup::{self, Choices};
use nalgebra::{Complex, Matrix4, RowVector4};

/// `nonlinear-12v`'s PD is pole placement: tilt pair at ωn = 20 rad/s, ζ = 0.7, position pair at
/// ωn = 2.5 rad/s, ζ = 0.8, on the linearisation at upright. Its gains are rounded to four
/// figures, so the poles match to a few hundredths of a rad/s; and it is not the LQR's gain.
#[test]
fn the_nonlinear_pd_places_the_poles_its_tuning_note_states() {
    let setup = setup::load(&Choices::default()).unwrap();
    assert_eq!(setup.preset, "nonlinear-12v");
    assert!(setup.run.tuning["pd"].starts_with("pole placement"));
    let model = balancebot::model::linear_model(&setup).unwrap();
    let pd = setup.controller.builtin::<controller::pd::PdConfig>();
    let k = RowVector4::new(
        pd.kp * pd.position_loop.kp_rad_per_m,
        pd.kp * pd.position_loop.kd_rad_s_per_m,
        pd.kp,
        pd.kd,
    );
    let closed: Matrix4<f64> = model.a - model.b * k;
    let poles = closed.complex_eigenvalues();
    let pair = |wn: f64, zeta: f64| {
        let im = wn * (1.0 - zeta * zeta).sqrt();
        [Complex::new(-zeta * wn, im), Complex::new(-zeta * wn, -im)]
    };
    for target in pair(20.0, 0.7).into_iter().chain(pair(2.5, 0.8)) {
        let nearest = poles
            .iter()
            .map(|p| (p - target).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest < 0.05,
            "no closed-loop pole near {target}: {poles:?}"
        );
    }
    let c = &setup.controller;
    let lqr_config = c.builtin::<controller::lqr::LqrConfig>();
    let lqr = controller::lqr::Lqr::new(lqr_config, &model, c.control_period_s, c.voltage_limit_v)
        .unwrap();
    let lqr_k = lqr.gain();
    let differs = (0..4).any(|i| ((k[i] - lqr_k[i]) / lqr_k[i]).abs() > 0.1);
    assert!(differs, "the PD is the LQR's gain again: {k} vs {lqr_k:?}");
}

//! `balancebot margins`: the linear laws are the controllers' own in their linear regime, the
//! margins are where the loop's stability changes, and the delay margin holds in simulation:
//! the nonlinear plant with a delay just under it stays up, just over it does not.

use balancebot::margins::law::{self, LinearLaw};
use balancebot::margins::lti::LoopSystem;
use balancebot::margins::{self, MarginsReport};
use balancebot::setup::{self, Choices, Setup};
use balancebot::{model, scenario};
use controller::Strategy;
use nalgebra::{DVector, Vector4};
use plant_sim::State;

fn setup_with(overrides: &[&str]) -> Setup {
    setup::load(&Choices {
        overrides: overrides.iter().map(|s| s.to_string()).collect(),
        ..Choices::default()
    })
    .expect("configuration")
}

fn report(setup: &Setup) -> MarginsReport {
    margins::analyse(setup, &setup.controller.strategies()).expect("margins")
}

/// A small, varied state sequence around upright.
fn states(n: usize, size: f64) -> Vec<Vector4<f64>> {
    (0..n)
        .map(|k| {
            let t = k as f64;
            Vector4::new(
                (0.3 * t).sin(),
                (0.17 * t + 1.0).cos(),
                (0.11 * t).sin() + 0.2 * (0.9 * t).cos(),
                (0.23 * t + 0.5).sin(),
            ) * size
        })
        .collect()
}

/// The sampled law driven by `states`, from zero controller state.
fn law_outputs(law: &LinearLaw, states: &[Vector4<f64>]) -> Vec<f64> {
    let s = &law.sampled;
    let mut z = DVector::zeros(s.order());
    states
        .iter()
        .map(|x| {
            let u = (&s.c * &z)[0] + (s.d * x)[0];
            z = &s.a * &z + &s.b * x;
            u
        })
        .collect()
}

#[test]
fn every_linear_law_is_the_controller_itself_for_small_signals() {
    // SMC from V = 0 (not started on its surface) and a PD with an integral term, so that
    // every kind of controller state is exercised
    let setup = setup_with(&[
        "controller.smc.start_on_surface:=false",
        "controller.pd.ki:=40.0",
    ]);
    let model = model::linear_model(&setup).unwrap();
    for strategy in setup.controller.strategies() {
        let law = law::linear_law(&setup.controller, strategy, &model).unwrap();
        let mut controller = setup.controller.build(strategy, &model).unwrap();
        // small enough for the SMC to stay deep inside its boundary layer, the FLC inside its
        // lookup cell at zero
        let inputs = states(400, 1e-10);
        let ours = law_outputs(&law, &inputs);
        let scale = ours.iter().fold(0.0_f64, |m, u| m.max(u.abs()));
        assert!(scale > 0.0, "{strategy}");
        for (k, (x, u)) in inputs.iter().zip(&ours).enumerate() {
            let theirs = controller
                .update(&State::from_vector(x), setup.controller.control_period_s)
                .voltage_v;
            assert!(
                (theirs - u).abs() <= 1e-6 * scale,
                "{strategy} period {k}: controller {theirs} vs linear law {u} (scale {scale})"
            );
        }
    }
}

/// Strictly stable closed loop of `system` with its loop gain scaled by `k`.
fn stable_with_gain(system: &LoopSystem, k: f64) -> bool {
    let scaled = LoopSystem {
        c: &system.c * k,
        ..system.clone()
    };
    scaled.margins().closed_loop_stable
}

#[test]
fn the_gain_margins_are_where_the_closed_loop_changes_stability() {
    let setup = setup_with(&[]);
    let model = model::linear_model(&setup).unwrap();
    for strategy in setup.controller.strategies() {
        let law = law::linear_law(&setup.controller, strategy, &model).unwrap();
        let system = law.loop_system(&model);
        let m = system.margins();
        assert!(m.closed_loop_stable, "{strategy}");
        let lower = m
            .lower_gain_margin
            .expect("an unstable plant has a lower gain margin");
        assert!(stable_with_gain(&system, lower * 1.001), "{strategy}");
        assert!(!stable_with_gain(&system, lower * 0.999), "{strategy}");
        match m.upper_gain_margin {
            Some(upper) => {
                assert!(stable_with_gain(&system, upper * 0.999), "{strategy}");
                assert!(!stable_with_gain(&system, upper * 1.001), "{strategy}");
            }
            None => assert!(stable_with_gain(&system, 1e3), "{strategy}"),
        }
    }
}

#[test]
fn every_crossover_is_found_on_a_dense_frequency_grid() {
    let setup = setup_with(&["controller.pd.ki:=40.0"]);
    let model = model::linear_model(&setup).unwrap();
    for strategy in setup.controller.strategies() {
        let law = law::linear_law(&setup.controller, strategy, &model).unwrap();
        let system = law.loop_system(&model);
        let m = system.margins();
        let grid = margins::lti::log_space(1e-3, 1e5, 16_000);
        let l: Vec<_> = grid.iter().map(|&w| system.response(w)).collect();
        let gain_changes = l
            .windows(2)
            .filter(|p| (p[0].norm() - 1.0).signum() != (p[1].norm() - 1.0).signum())
            .count();
        assert_eq!(gain_changes, m.gain_crossovers.len(), "{strategy}");
        let negative_real = l
            .windows(2)
            .filter(|p| p[0].im.signum() != p[1].im.signum() && p[0].re + p[1].re < 0.0)
            .count();
        let at_zero = m
            .phase_crossovers
            .iter()
            .filter(|p| p.omega_rad_s == 0.0)
            .count();
        assert_eq!(
            negative_real,
            m.phase_crossovers.len() - at_zero,
            "{strategy}"
        );
        for g in &m.gain_crossovers {
            assert!(
                (system.response(g.omega_rad_s).norm() - 1.0).abs() < 1e-12,
                "{strategy}"
            );
        }
    }
}

/// The peak |θ| after `from_s`, and whether the run fell (|θ| past the safety limit).
fn run_with_delay(strategy: Strategy, delay_periods: usize, extra: &[&str]) -> (f64, f64, bool) {
    let delay = format!("plant_sim.input_delay_s:={}", delay_periods as f64 * 1e-3);
    let mut overrides = vec![delay.as_str(), "balancebot.duration_s:=40"];
    overrides.extend_from_slice(extra);
    let setup = setup_with(&overrides);
    let run = scenario::execute(&setup, Some(strategy), None).unwrap();
    let peak = |from: f64, to: f64| {
        run.trajectory
            .samples
            .iter()
            .filter(|s| s.time_s >= from && s.time_s < to)
            .fold(0.0_f64, |m, s| m.max(s.state.tilt_rad.abs()))
    };
    let fell = peak(0.0, 40.0) > setup.controller.safety.fall_tilt_limit_rad;
    (peak(5.0, 10.0), peak(35.0, 40.0), fell)
}

/// The margins of the preset as configured, with the voltage limits off: the margin is the
/// linear loop's, and with a limit an unstable loop ends in a bounded oscillation instead of
/// a fall.
const NO_LIMITS: [&str; 2] = [
    "plant_sim.voltage_saturation:=false",
    "controller.voltage_limit_v:=0.0",
];

#[test]
fn a_delay_just_under_the_margin_stays_up_and_just_over_it_falls() {
    let setup = setup_with(&NO_LIMITS);
    for c in &report(&setup).controllers {
        let strategy = Strategy::parse(c.controller).unwrap();
        let n = c
            .sampled
            .delay_margin_periods
            .expect("stable without delay");
        let continuous = c.margins.delay_margin_s.unwrap();
        // the hold adds about half a period: the sampled margin sits within 2 periods below
        let gap = continuous - n as f64 * 1e-3;
        assert!(
            (0.0..2e-3).contains(&gap),
            "{}: {continuous} s vs {n} periods",
            c.controller
        );
        match strategy {
            // linear laws: the paper impulse, on the nonlinear plant
            s if [Strategy::PD, Strategy::LQR, Strategy::MPC].contains(&s) => {
                let (_, late, fell) = run_with_delay(s, n, &NO_LIMITS);
                assert!(
                    !fell && late < 1e-3,
                    "{s} with {n} periods: late peak {late}"
                );
                let (_, _, fell) = run_with_delay(s, n + 1, &NO_LIMITS);
                assert!(fell, "{s} with {} periods stayed up", n + 1);
            }
            // SMC and FLC are linear only near zero (the boundary layer, the cell of the rule
            // surface at zero): a 10 µrad lean, no push; just over the margin the oscillation
            // grows until their nonlinearity bounds it, just under it dies out
            s => {
                let small = [
                    NO_LIMITS[0],
                    NO_LIMITS[1],
                    "disturbance.amplitude:=0.0",
                    "plant_sim.initial_state.tilt_rad:=0.00001",
                ];
                let (early, late, fell) = run_with_delay(s, n, &small);
                assert!(
                    !fell && late < 0.2 * early,
                    "{s} with {n} periods: {early} → {late}"
                );
                let (early, late, _) = run_with_delay(s, n + 1, &small);
                assert!(
                    late > 3.0 * early,
                    "{s} with {} periods: {early} → {late}",
                    n + 1
                );
            }
        }
    }
}

mod random_loops {
    use super::*;
    use controller::Strategy;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        /// Random LQR weights and PD(I) gains with position loops: the crossovers found are
        /// those of a dense grid, whatever the loop.
        #[test]
        fn crossovers_match_a_dense_grid(
            q in prop::array::uniform4(-2.0f64..4.0),
            r in -2.0f64..2.0,
            kp in 60.0f64..400.0,
            kd in 3.0f64..30.0,
            ki in prop_oneof![Just(0.0), 1.0f64..200.0],
            loop_kp in -1.0f64..-0.02,
            loop_kd in -1.0f64..-0.02,
        ) {
            let q_text = format!(
                "controller.lqr.q_diagonal:=[{}]",
                q.iter().map(|v| format!("{}", 10f64.powf(*v))).collect::<Vec<_>>().join(",")
            );
            let overrides = [
                q_text,
                format!("controller.lqr.r:={}", 10f64.powf(r)),
                format!("controller.pd.kp:={kp}"),
                format!("controller.pd.kd:={kd}"),
                format!("controller.pd.ki:={ki}"),
                format!("controller.pd.position_loop.kp_rad_per_m:={loop_kp}"),
                format!("controller.pd.position_loop.kd_rad_s_per_m:={loop_kd}"),
            ];
            let refs: Vec<&str> = overrides.iter().map(String::as_str).collect();
            let setup = setup_with(&refs);
            let model = model::linear_model(&setup).unwrap();
            for strategy in [Strategy::LQR, Strategy::PD] {
                let law = law::linear_law(&setup.controller, strategy, &model).unwrap();
                let system = law.loop_system(&model);
                let m = system.margins();
                let grid = margins::lti::log_space(1e-4, 1e6, 20_000);
                let l: Vec<_> = grid.iter().map(|&w| system.response(w)).collect();
                let gain_changes = l
                    .windows(2)
                    .filter(|p| (p[0].norm() - 1.0).signum() != (p[1].norm() - 1.0).signum())
                    .count();
                prop_assert_eq!(gain_changes, m.gain_crossovers.len(), "{} {:?}", strategy, m);
                let negative_real = l
                    .windows(2)
                    .filter(|p| p[0].im.signum() != p[1].im.signum() && p[0].re + p[1].re < 0.0)
                    .count();
                let at_zero = m.phase_crossovers.iter().filter(|p| p.omega_rad_s == 0.0).count();
                prop_assert_eq!(negative_real, m.phase_crossovers.len() - at_zero, "{} {:?}", strategy, m);
            }
        }
    }
}

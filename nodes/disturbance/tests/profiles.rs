//! Sample counts, boundaries and determinism of the disturbance profiles at a lockstep rate.

use approx::assert_relative_eq;
use disturbance::{
    AnyProfile, DisturbanceConfig, Injection, Profile, ProfileKind, Pulse, PulseTrain, Ramp,
    RandomPushSettings, RandomPushes, Step,
};
use plant_sim::PlantInput;
use proptest::prelude::*;

const RATE_HZ: f64 = 1000.0;

/// Sample times `0, dt, 2·dt, …` up to `end_s`, computed three ways a runner might.
fn grids(end_s: f64) -> Vec<Vec<f64>> {
    let dt = 1.0 / RATE_HZ;
    let n = (end_s * RATE_HZ).round() as usize;
    let multiplied = (0..n).map(|k| k as f64 * dt).collect();
    let divided = (0..n).map(|k| k as f64 / RATE_HZ).collect();
    let mut accumulated = Vec::with_capacity(n);
    let mut t = 0.0;
    for _ in 0..n {
        accumulated.push(t);
        t += dt;
    }
    vec![multiplied, divided, accumulated]
}

fn nonzero_samples(profile: &impl Profile, grid: &[f64]) -> usize {
    grid.iter().filter(|&&t| profile.value(t) != 0.0).count()
}

#[test]
fn pulse_of_0_2_s_is_exactly_200_samples_at_1_khz() {
    let pulse = Pulse {
        amplitude: 1.05,
        start_s: 1.0,
        duration_s: 0.2,
    };
    for grid in grids(3.0) {
        assert_eq!(nonzero_samples(&pulse, &grid), 200);
        let first = grid.iter().position(|&t| pulse.value(t) != 0.0).unwrap();
        assert_eq!(first, 1000, "the first sample on is the one at start_s");
    }
}

#[test]
fn pulse_counts_hold_for_many_starts_and_widths() {
    for start_ms in [0, 1, 7, 250, 999, 1234] {
        for width_ms in [1, 2, 13, 200, 500] {
            let pulse = Pulse {
                amplitude: -2.0,
                start_s: start_ms as f64 / 1000.0,
                duration_s: width_ms as f64 / 1000.0,
            };
            for grid in grids(2.0) {
                assert_eq!(
                    nonzero_samples(&pulse, &grid),
                    width_ms,
                    "start {start_ms} ms, width {width_ms} ms"
                );
            }
        }
    }
}

#[test]
fn pulse_is_half_open() {
    let pulse = Pulse {
        amplitude: 3.0,
        start_s: 1.0,
        duration_s: 0.2,
    };
    assert_eq!(pulse.value(1.0), 3.0);
    assert_eq!(
        pulse.value(1.0 - 1e-12),
        3.0,
        "an ulp-level early sample counts as at the edge"
    );
    assert_eq!(pulse.value(0.999), 0.0);
    assert_eq!(pulse.value(1.199), 3.0);
    assert_eq!(pulse.value(1.2), 0.0);
    assert_eq!(pulse.value(1.2 - 1e-12), 0.0);
    assert_eq!(pulse.value(-5.0), 0.0);
}

#[test]
fn step_turns_on_at_start_and_stays() {
    let step = Step {
        amplitude: 0.5,
        start_s: 2.0,
    };
    assert_eq!(step.value(1.999), 0.0);
    assert_eq!(step.value(2.0), 0.5);
    assert_eq!(step.value(1e6), 0.5);
    for grid in grids(3.0) {
        assert_eq!(nonzero_samples(&step, &grid), 1000);
    }
}

#[test]
fn ramp_rises_then_holds_or_releases() {
    let held = Ramp {
        slope_per_s: 2.0,
        start_s: 1.0,
        end_s: Some(1.5),
        hold: true,
    };
    assert_eq!(held.value(0.5), 0.0);
    assert_eq!(held.value(1.0), 0.0);
    assert_relative_eq!(held.value(1.25), 0.5, epsilon = 1e-12);
    assert_relative_eq!(held.value(1.5), 1.0, epsilon = 1e-12);
    assert_relative_eq!(held.value(10.0), 1.0, epsilon = 1e-12);
    let released = Ramp {
        hold: false,
        ..held
    };
    assert_relative_eq!(released.value(1.499), 0.998, epsilon = 1e-12);
    assert_eq!(released.value(1.5), 0.0);
    let endless = Ramp {
        end_s: None,
        ..held
    };
    assert_relative_eq!(endless.value(11.0), 20.0, epsilon = 1e-12);
    assert!(
        held.value(1.0 - 1e-12) >= 0.0,
        "no negative sliver before the start"
    );
}

#[test]
fn pulse_train_gives_count_times_width_samples() {
    let train = PulseTrain {
        amplitude: 1.0,
        start_s: 0.5,
        width_s: 0.05,
        period_s: 0.2,
        count: 3,
    };
    for grid in grids(2.0) {
        assert_eq!(nonzero_samples(&train, &grid), 150);
        let on: Vec<usize> = (0..grid.len())
            .filter(|&k| train.value(grid[k]) != 0.0)
            .collect();
        let starts: Vec<usize> = on
            .iter()
            .copied()
            .filter(|k| !on.contains(&(k - 1)))
            .collect();
        assert_eq!(starts, vec![500, 700, 900]);
    }
    assert_eq!(train.value(0.5499), 1.0);
    assert_eq!(train.value(0.55), 0.0);
    assert_eq!(train.value(0.7), 1.0);
    assert_eq!(train.value(1.1), 0.0, "no fourth pulse");
}

#[test]
fn pulse_train_with_width_equal_to_period_is_continuous() {
    let train = PulseTrain {
        amplitude: 1.0,
        start_s: 0.0,
        width_s: 0.1,
        period_s: 0.1,
        count: 5,
    };
    for grid in grids(1.0) {
        assert_eq!(nonzero_samples(&train, &grid), 500);
    }
}

fn push_settings(seed: u64) -> RandomPushSettings {
    RandomPushSettings {
        seed,
        start_s: 1.0,
        end_s: 61.0,
        mean_interval_s: 2.0,
        width_s: 0.1,
        amplitude_min: 0.5,
        amplitude_max: 1.5,
        random_sign: false,
    }
}

#[test]
fn random_pushes_are_deterministic_per_seed() {
    let a = RandomPushes::new(push_settings(7));
    let b = RandomPushes::new(push_settings(7));
    let c = RandomPushes::new(push_settings(8));
    assert_eq!(a.pushes(), b.pushes());
    assert_ne!(a.pushes(), c.pushes());
    let grid = &grids(61.0)[0];
    let sample = |p: &RandomPushes| grid.iter().map(|&t| p.value(t)).collect::<Vec<_>>();
    assert_eq!(sample(&a), sample(&b));
    assert_ne!(sample(&a), sample(&c));
}

#[test]
fn random_pushes_match_their_recorded_schedule() {
    // recorded from this implementation; a change here means seeds no longer reproduce old runs
    let pushes = RandomPushes::new(push_settings(42));
    let first: Vec<(f64, f64)> = pushes
        .pushes()
        .iter()
        .take(3)
        .map(|p| (p.start_s, p.amplitude))
        .collect();
    let expected = RECORDED_SEED_42;
    for ((start_s, amplitude), (want_start_s, want_amplitude)) in first.iter().zip(expected) {
        assert_eq!(
            start_s.to_bits(),
            want_start_s.to_bits(),
            "start {start_s} vs {want_start_s}"
        );
        assert_eq!(
            amplitude.to_bits(),
            want_amplitude.to_bits(),
            "amplitude {amplitude} vs {want_amplitude}"
        );
    }
}

const RECORDED_SEED_42: [(f64, f64); 3] = [
    (2.6194795573033214, 0.6333066325043945),
    (3.204772020341167, 0.6176168856040601),
    (3.69545137656855, 1.3604862235913338),
];

#[test]
fn random_pushes_respect_range_spacing_and_window() {
    let settings = push_settings(3);
    let pushes = RandomPushes::new(settings);
    let list = pushes.pushes();
    assert!(
        list.len() > 15 && list.len() < 50,
        "about 30 pushes expected, got {}",
        list.len()
    );
    for p in list {
        assert!((0.5..=1.5).contains(&p.amplitude));
        assert!(p.start_s >= 1.0 && p.start_s < 61.0);
        assert_eq!(p.width_s, 0.1);
    }
    for pair in list.windows(2) {
        assert!(
            pair[1].start_s >= pair[0].start_s + pair[0].width_s,
            "pushes must not overlap"
        );
    }
    let mean_interval = (list.last().unwrap().start_s - list[0].start_s) / (list.len() - 1) as f64;
    assert!(
        (1.2..2.8).contains(&mean_interval),
        "mean interval {mean_interval}"
    );
    let grid = &grids(61.0)[0];
    for &t in grid {
        let v = pushes.value(t);
        assert!(v == 0.0 || (0.5..=1.5).contains(&v));
    }
    assert_eq!(nonzero_samples(&pushes, grid), 100 * list.len());
}

#[test]
fn random_sign_flips_some_pushes_and_keeps_times() {
    let plain = RandomPushes::new(push_settings(11));
    let signed = RandomPushes::new(RandomPushSettings {
        random_sign: true,
        ..push_settings(11)
    });
    assert_eq!(plain.pushes().len(), signed.pushes().len());
    let mut flipped = 0;
    for (p, s) in plain.pushes().iter().zip(signed.pushes()) {
        assert_eq!(p.start_s, s.start_s);
        assert_eq!(p.amplitude.abs(), s.amplitude.abs());
        flipped += usize::from(s.amplitude < 0.0);
    }
    assert!(flipped > 0 && flipped < signed.pushes().len());
}

proptest! {
    #[test]
    fn random_push_values_stay_in_range(seed in any::<u64>(), lo in -5.0..5.0f64, span in 0.0..5.0f64, t in -1.0..40.0f64) {
        let settings = RandomPushSettings { seed, amplitude_min: lo, amplitude_max: lo + span, end_s: 40.0, ..push_settings(seed) };
        let pushes = RandomPushes::new(settings);
        let v = pushes.value(t);
        prop_assert!(v == 0.0 || (lo..=lo + span).contains(&v));
    }
}

#[test]
fn paper_impulse_is_a_1_05_newton_body_force_pulse() {
    let config = DisturbanceConfig::paper_impulse();
    assert_eq!(config.profile, ProfileKind::Pulse);
    assert_eq!(config.injection, Injection::BodyForce);
    assert_relative_eq!(config.amplitude.unwrap(), 1.05, epsilon = 1e-12);
    let disturbance = config.build().unwrap();
    for grid in grids(3.0) {
        assert_eq!(nonzero_samples(&disturbance.profile, &grid), 200);
    }
    let injected = disturbance.at(1.1);
    assert_relative_eq!(injected.input.body_force_n, 1.05, epsilon = 1e-12);
    assert_eq!(injected.input.voltage_v, 0.0);
    assert_eq!(injected.position_reference_offset_m, 0.0);
    // 1 cm in 0.2 s for the translational mass, had nothing resisted
    let alpha_kg = 2.1;
    let displacement_m = 0.5 * (injected.input.body_force_n / alpha_kg) * 0.2 * 0.2;
    assert_relative_eq!(displacement_m, 0.01, epsilon = 1e-12);
}

#[test]
fn each_injection_adds_to_its_own_place() {
    let base = PlantInput {
        voltage_v: 1.0,
        body_force_n: 2.0,
        pitch_torque_n_m: 3.0,
    };
    let cases = [
        (
            Injection::BodyForce,
            PlantInput {
                body_force_n: 2.5,
                ..base
            },
            0.0,
        ),
        (
            Injection::PitchTorque,
            PlantInput {
                pitch_torque_n_m: 3.5,
                ..base
            },
            0.0,
        ),
        (
            Injection::Voltage,
            PlantInput {
                voltage_v: 1.5,
                ..base
            },
            0.0,
        ),
        (Injection::PositionOffset, base, 0.5),
    ];
    for (injection, want_input, want_offset) in cases {
        let injected = injection.inject(0.5);
        assert_eq!(injected.applied_to(base), want_input, "{injection:?}");
        assert_eq!(
            injected.position_reference_offset_m, want_offset,
            "{injection:?}"
        );
    }
}

#[test]
fn none_profile_is_silent() {
    let disturbance = DisturbanceConfig::default().build().unwrap();
    assert_eq!(disturbance.profile, AnyProfile::None);
    assert_eq!(disturbance.value(1.0), 0.0);
}

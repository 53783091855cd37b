//! Tests of the Mamdani fuzzy controller: exact centroid, surface symmetry, configuration errors, closed loops.

use controller::flc::membership::{CentroidScratch, Trapezoid, clipped_centroid};
use controller::flc::{Flc, FlcConfig, FuzzySets, Inference, RulePreset};
use controller::position_loop::PositionLoopConfig;
use controller::{ControlOutput, Controller};
use plant_sim::State;
use proptest::prelude::*;

// ---------------------------------------------------------------- helpers

fn trap(points: &[f64]) -> Trapezoid {
    Trapezoid::from_points(points).unwrap()
}

/// Centroid of the clipped trapezoid `[a, b, c, d]` at `level` by decomposition into two
/// triangles and a rectangle.
fn analytic_clipped_centroid(t: Trapezoid, level: f64) -> f64 {
    let b = t.a + level * (t.b - t.a);
    let c = t.d - level * (t.d - t.c);
    let pieces = [
        (0.5 * level * (b - t.a), (t.a + 2.0 * b) / 3.0),
        (level * (c - b), 0.5 * (b + c)),
        (0.5 * level * (t.d - c), (2.0 * c + t.d) / 3.0),
    ];
    let area: f64 = pieces.iter().map(|p| p.0).sum();
    pieces.iter().map(|p| p.0 * p.1).sum::<f64>() / area
}

/// Midpoint-rule centroid of the aggregate on a fine grid.
fn sampled_centroid(sets: &[Trapezoid], levels: &[f64], samples: usize) -> Option<f64> {
    let (mut area, mut moment) = (0.0, 0.0);
    let h = 2.0 / samples as f64;
    for k in 0..samples {
        let y = -1.0 + (k as f64 + 0.5) * h;
        let f = sets
            .iter()
            .zip(levels)
            .map(|(s, &l)| s.degree(y).min(l))
            .fold(0.0, f64::max);
        area += f * h;
        moment += f * y * h;
    }
    (area > 0.0).then(|| moment / area)
}

fn symmetric(inference: Inference) -> Flc {
    let config = FlcConfig {
        inference,
        ..FlcConfig::symmetric(1.0, 1.0, 1.0)
    };
    Flc::new(&config, 0.0).unwrap()
}

fn tilted(tilt_rad: f64, tilt_rate_rad_s: f64) -> State {
    State {
        tilt_rad,
        tilt_rate_rad_s,
        ..State::UPRIGHT
    }
}

type Matrix = [[f64; 4]; 4];

/// Eq. 5 in the project convention.
const EQ5_A: Matrix = [
    [0.0, 1.0, 0.0, 0.0],
    [0.0, -2.63, -2.95, 0.0],
    [0.0, 0.0, 0.0, 1.0],
    [0.0, -30.47, 82.64, 0.0],
];
const EQ5_B: [f64; 4] = [0.0, 3.09, 0.0, 101.76];

/// The consistent Table-1 model linearised at upright, project convention.
const TABLE1_A: Matrix = [
    [0.0, 1.0, 0.0, 0.0],
    [0.0, -3.09136, -6.04143, 0.0],
    [0.0, 0.0, 0.0, 1.0],
    [0.0, -62.36526, 169.16015, 0.0],
];
const TABLE1_B: [f64; 4] = [0.0, 0.24211, 0.0, 4.88437];

struct Run {
    /// `[x, ẋ, θ, θ̇]` at the end.
    last: [f64; 4],
    /// Largest |θ| over the final second, rad.
    tail_tilt_rad: f64,
    /// Largest |x| over the final second, m.
    tail_position_m: f64,
    /// Largest |V| commanded, V.
    peak_voltage_v: f64,
    diverged: bool,
}

/// 1 kHz zero-order-hold control of `ṡ = A s + B V`, RK4 with a 1 ms step, 10 s.
fn simulate(flc: &mut Flc, a: &Matrix, b: &[f64; 4], tilt0_rad: f64, voltage_limit_v: f64) -> Run {
    let f = |s: &[f64; 4], v: f64| -> [f64; 4] {
        let mut d = [0.0; 4];
        for (i, row) in a.iter().enumerate() {
            d[i] = row.iter().zip(s).map(|(aij, sj)| aij * sj).sum::<f64>() + b[i] * v;
        }
        d
    };
    let axpy = |s: &[f64; 4], k: &[f64; 4], h: f64| -> [f64; 4] {
        std::array::from_fn(|i| s[i] + h * k[i])
    };
    let dt = 1e-3;
    let steps = 10_000;
    let mut s = [0.0, 0.0, tilt0_rad, 0.0];
    let mut run = Run {
        last: s,
        tail_tilt_rad: 0.0,
        tail_position_m: 0.0,
        peak_voltage_v: 0.0,
        diverged: false,
    };
    flc.reset();
    for step in 0..steps {
        let state = State {
            position_m: s[0],
            velocity_m_s: s[1],
            tilt_rad: s[2],
            tilt_rate_rad_s: s[3],
        };
        let ControlOutput { voltage_v, .. } = flc.update(&state, dt);
        let v = if voltage_limit_v > 0.0 {
            voltage_v.clamp(-voltage_limit_v, voltage_limit_v)
        } else {
            voltage_v
        };
        run.peak_voltage_v = run.peak_voltage_v.max(v.abs());
        let k1 = f(&s, v);
        let k2 = f(&axpy(&s, &k1, 0.5 * dt), v);
        let k3 = f(&axpy(&s, &k2, 0.5 * dt), v);
        let k4 = f(&axpy(&s, &k3, dt), v);
        s = std::array::from_fn(|i| s[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        if !s.iter().all(|c| c.is_finite()) || s[2].abs() > 10.0 {
            run.diverged = true;
            break;
        }
        if step >= steps - 1000 {
            run.tail_tilt_rad = run.tail_tilt_rad.max(s[2].abs());
            run.tail_position_m = run.tail_position_m.max(s[0].abs());
        }
    }
    run.last = s;
    run
}

// ---------------------------------------------------------------- exact centroid

#[test]
fn centroid_of_one_clipped_triangle_is_analytic() {
    let mut scratch = CentroidScratch::default();
    let t = trap(&[-0.8, 0.1, 0.6]);
    for level in [1.0, 0.9, 0.5, 0.25, 0.01] {
        let got = clipped_centroid(&[t], &[level], &mut scratch).unwrap();
        let want = analytic_clipped_centroid(t, level);
        assert!((got - want).abs() < 1e-13, "level {level}: {got} vs {want}");
    }
}

#[test]
fn centroid_of_one_clipped_trapezoid_and_shoulder_is_analytic() {
    let mut scratch = CentroidScratch::default();
    for points in [
        [-0.9, -0.4, 0.2, 0.7],
        [-1.0, -1.0, -0.5, 0.0],
        [0.0, 0.5, 1.0, 1.0],
    ] {
        let t = trap(&points);
        for level in [1.0, 0.75, 0.3] {
            let got = clipped_centroid(&[t], &[level], &mut scratch).unwrap();
            let want = analytic_clipped_centroid(t, level);
            assert!(
                (got - want).abs() < 1e-13,
                "{points:?} at {level}: {got} vs {want}"
            );
        }
    }
    // the neg shoulder at full level: (0.5·(−0.75) + 0.25·(−1/3)) / 0.75
    let got = clipped_centroid(&[trap(&[-1.0, -1.0, -0.5, 0.0])], &[1.0], &mut scratch).unwrap();
    assert!((got + 11.0 / 18.0).abs() < 1e-14, "{got}");
}

#[test]
fn centroid_with_nothing_firing_is_none() {
    let mut scratch = CentroidScratch::default();
    assert_eq!(
        clipped_centroid(&[trap(&[-0.5, 0.0, 0.5])], &[0.0], &mut scratch),
        None
    );
}

proptest! {
    #[test]
    fn centroid_of_overlapping_sets_matches_fine_sampling(
        raw in proptest::collection::vec((proptest::array::uniform4(-1.0f64..1.0), 0.0f64..1.0, any::<bool>()), 1..5)
    ) {
        let mut sets = Vec::new();
        let mut levels = Vec::new();
        for (mut p, level, triangle) in raw {
            p.sort_by(f64::total_cmp);
            prop_assume!(p[3] - p[0] > 1e-3);
            sets.push(if triangle { trap(&[p[0], p[1], p[3]]) } else { trap(&p) });
            levels.push(level);
        }
        let mut scratch = CentroidScratch::default();
        let exact = clipped_centroid(&sets, &levels, &mut scratch);
        let sampled = sampled_centroid(&sets, &levels, 200_000);
        match (exact, sampled) {
            (Some(e), Some(s)) => prop_assert!((e - s).abs() < 1e-4, "exact {} sampled {}", e, s),
            (None, Some(_)) => prop_assert!(false, "exact found no area"),
            _ => {}
        }
    }
}

// ---------------------------------------------------------------- surface properties

#[test]
fn symmetric_table_is_the_pd_like_one() {
    let flc = symmetric(Inference::Exact);
    // strongest rule for inputs at the set peaks
    let peaks = [-1.0, 0.0, 1.0];
    let expected = [[-1, -1, 0], [-1, 0, 1], [0, 1, 1]];
    for (j, &de) in peaks.iter().enumerate() {
        for (i, &e) in peaks.iter().enumerate() {
            let u = flc.output_normalised_exact(e, de);
            assert_eq!(u.abs() < 1e-12, expected[j][i] == 0, "({e}, {de}) → {u}");
            if expected[j][i] != 0 {
                assert_eq!(u.signum() as i32, expected[j][i], "({e}, {de}) → {u}");
            }
        }
    }
}

#[test]
fn symmetric_surface_is_odd() {
    for inference in [Inference::Exact, Inference::Table] {
        let mut flc = symmetric(inference);
        let n = 41;
        for j in 0..n {
            for i in 0..n {
                let e = -1.0 + 2.0 * i as f64 / (n - 1) as f64 + 0.013;
                let de = -1.0 + 2.0 * j as f64 / (n - 1) as f64 - 0.007;
                let plus = flc.output_normalised(e, de);
                let minus = flc.output_normalised(-e, -de);
                assert!(
                    (plus + minus).abs() < 1e-9,
                    "{inference:?} ({e}, {de}): {plus} vs {minus}"
                );
            }
        }
    }
}

#[test]
fn zero_input_gives_zero_output_with_the_symmetric_table() {
    for inference in [Inference::Exact, Inference::Table] {
        let mut flc = Flc::new(
            &FlcConfig {
                inference,
                ..FlcConfig::symmetric(5.0, 0.5, 12.0)
            },
            12.0,
        )
        .unwrap();
        let out = flc.update(&State::UPRIGHT, 1e-3);
        assert!(
            out.voltage_v.abs() < 1e-12,
            "{inference:?}: {}",
            out.voltage_v
        );
    }
}

#[test]
fn output_is_bounded_by_output_scale() {
    for rules in [RulePreset::Table2, RulePreset::Symmetric] {
        for inference in [Inference::Exact, Inference::Table] {
            let config = FlcConfig {
                rules,
                inference,
                output_scale_v: 7.5,
                ..FlcConfig::paper_default()
            };
            let mut flc = Flc::new(&config, 0.0).unwrap();
            for j in -30..=30 {
                for i in -30..=30 {
                    let out = flc.update(&tilted(i as f64 * 0.01, j as f64 * 0.1), 1e-3);
                    assert!(
                        out.voltage_v.abs() <= 7.5,
                        "{rules:?} {inference:?}: {}",
                        out.voltage_v
                    );
                    assert!(!out.saturated);
                }
            }
        }
    }
}

/// Largest drop of `û(ê)` below its running maximum along rows of fixed d̂ (0 = monotone).
fn worst_monotonicity_drop(flc: &mut Flc) -> f64 {
    let mut worst = 0.0_f64;
    for j in 0..=40 {
        let de = -1.0 + 0.05 * j as f64;
        let mut running_max = f64::NEG_INFINITY;
        for i in 0..=400 {
            let u = flc.output_normalised(-1.0 + 0.005 * i as f64, de);
            worst = worst.max(running_max - u);
            running_max = running_max.max(u);
        }
    }
    worst
}

#[test]
fn symmetric_surface_with_five_output_sets_is_monotone_in_error() {
    for inference in [Inference::Exact, Inference::Table] {
        let config = FlcConfig {
            inference,
            output: FuzzySets::five_levels(),
            ..FlcConfig::symmetric(1.0, 1.0, 1.0)
        };
        let drop = worst_monotonicity_drop(&mut Flc::new(&config, 0.0).unwrap());
        assert!(drop < 1e-12, "{inference:?}: {drop}");
    }
}

#[test]
fn symmetric_surface_with_three_output_sets_is_only_nearly_monotone() {
    // Merging two cells into one output set makes its clip level max(μ_i, μ_i+1), which dips
    // where the error sets cross, and the clipped shoulder's centroid moves with the level.
    let drop = worst_monotonicity_drop(&mut symmetric(Inference::Exact));
    println!("3 output sets: largest drop below the running maximum {drop:.4}");
    assert!(drop > 0.01 && drop < 0.1, "{drop}");
    let mut along_zero_rate = symmetric(Inference::Exact);
    let mut previous = f64::NEG_INFINITY;
    for i in 0..=400 {
        let u = along_zero_rate.output_normalised(-1.0 + 0.005 * i as f64, 0.0);
        assert!(u >= previous - 1e-12);
        previous = u;
    }
}

#[test]
fn positive_error_asks_for_positive_voltage() {
    // θ > 0 gives e < 0, and the stabilising shape V ≈ −(kp θ + kd θ̇) needs V < 0 there
    let mut flc = Flc::new(&FlcConfig::symmetric(5.0, 0.5, 12.0), 0.0).unwrap();
    assert!(flc.update(&tilted(0.05, 0.0), 1e-3).voltage_v < 0.0);
    assert!(flc.update(&tilted(-0.05, 0.0), 1e-3).voltage_v > 0.0);
    assert!(flc.update(&tilted(0.0, 0.5), 1e-3).voltage_v < 0.0);
}

#[test]
fn lookup_table_stays_close_to_exact_inference() {
    let mut worst = 0.0_f64;
    for rules in [RulePreset::Table2, RulePreset::Symmetric] {
        let config = FlcConfig {
            rules,
            ..FlcConfig::paper_default()
        };
        let mut table = Flc::new(&config, 0.0).unwrap();
        let exact = Flc::new(
            &FlcConfig {
                inference: Inference::Exact,
                ..config
            },
            0.0,
        )
        .unwrap();
        // an irrational-ish stride lands between grid nodes everywhere
        let n = 700;
        for j in 0..n {
            for i in 0..n {
                let e = -1.0 + 2.0 * ((i as f64 * 0.618_034 + 0.31) % n as f64) / n as f64;
                let de = -1.0 + 2.0 * ((j as f64 * 0.414_214 + 0.17) % n as f64) / n as f64;
                let diff =
                    (table.output_normalised(e, de) - exact.output_normalised_exact(e, de)).abs();
                worst = worst.max(diff);
            }
        }
    }
    println!("max |lookup − exact| over the normalised universe (201 × 201): {worst:.3e}");
    assert!(worst < 5e-3, "{worst}");
}

// ---------------------------------------------------------------- configuration

fn rejects(config: &FlcConfig, key: &str) {
    let error = Flc::new(config, 12.0).expect_err("config should be rejected");
    assert_eq!(error.key, key, "{error}");
}

fn custom_rules(rows: &[(&str, &[&str])]) -> FlcConfig {
    FlcConfig {
        rules: RulePreset::Custom,
        rule_table: rows
            .iter()
            .map(|(r, outs)| (r.to_string(), outs.iter().map(|s| s.to_string()).collect()))
            .collect(),
        ..FlcConfig::paper_default()
    }
}

#[test]
fn custom_rule_table_equal_to_the_preset_gives_the_same_surface() {
    let custom = custom_rules(&[
        ("neg", &["neg", "neg", "zero"]),
        ("zero", &["neg", "zero", "pos"]),
        ("pos", &["zero", "pos", "pos"]),
    ]);
    let a = Flc::new(&custom, 0.0).unwrap();
    let b = Flc::new(&FlcConfig::symmetric(5.0, 0.5, 12.0), 0.0).unwrap();
    for (e, de) in [(0.3, -0.2), (-0.7, 0.1), (0.05, 0.9)] {
        assert_eq!(
            a.output_normalised_exact(e, de),
            b.output_normalised_exact(e, de)
        );
    }
}

#[test]
fn rule_errors_name_the_key() {
    let good: &[&str] = &["neg", "zero", "pos"];
    rejects(
        &custom_rules(&[
            ("neg", good),
            ("zero", &["neg", "nul", "pos"]),
            ("pos", good),
        ]),
        "rule_table.zero[1]",
    );
    rejects(
        &custom_rules(&[("neg", good), ("zero", good)]),
        "rule_table.pos",
    );
    rejects(
        &custom_rules(&[("neg", good), ("zero", &["neg", "pos"]), ("pos", good)]),
        "rule_table.zero",
    );
    rejects(
        &custom_rules(&[("neg", good), ("zero", good), ("pos", good), ("huge", good)]),
        "rule_table.huge",
    );
    let preset_with_table = FlcConfig {
        rules: RulePreset::Symmetric,
        ..custom_rules(&[("neg", good), ("zero", good), ("pos", good)])
    };
    rejects(&preset_with_table, "rule_table");
    let five_outputs = FlcConfig {
        output: FuzzySets::new(&[
            ("nb", &[-1.0, -1.0, -0.5]),
            ("ns", &[-1.0, -0.5, 0.0]),
            ("z", &[-0.5, 0.0, 0.5]),
            ("ps", &[0.0, 0.5, 1.0]),
            ("pb", &[0.5, 1.0, 1.0]),
        ]),
        ..FlcConfig::paper_default()
    };
    rejects(&five_outputs, "rules");
    // …which the symmetric preset handles
    Flc::new(
        &FlcConfig {
            rules: RulePreset::Symmetric,
            ..five_outputs
        },
        12.0,
    )
    .unwrap();
}

#[test]
fn set_errors_name_the_key() {
    let with_error_sets = |sets: FuzzySets| FlcConfig {
        error: sets,
        ..FlcConfig::paper_default()
    };
    let mut decreasing = FuzzySets::neg_zero_pos();
    decreasing
        .points
        .insert("zero".into(), vec![-0.5, 0.1, 0.0]);
    rejects(&with_error_sets(decreasing), "error.points.zero");
    let mut outside = FuzzySets::neg_zero_pos();
    outside.points.insert("pos".into(), vec![0.0, 0.5, 1.5]);
    rejects(&with_error_sets(outside), "error.points.pos");
    let mut too_many = FuzzySets::neg_zero_pos();
    too_many
        .points
        .insert("neg".into(), vec![-1.0, -0.9, -0.8, -0.5, 0.0]);
    rejects(&with_error_sets(too_many), "error.points.neg");
    let mut spike = FuzzySets::neg_zero_pos();
    spike.points.insert("zero".into(), vec![0.0, 0.0, 0.0]);
    rejects(&with_error_sets(spike), "error.points.zero");
    let mut missing = FuzzySets::neg_zero_pos();
    missing.points.remove("zero");
    rejects(&with_error_sets(missing), "error.points.zero");
    let mut extra = FuzzySets::neg_zero_pos();
    extra.points.insert("big".into(), vec![0.5, 1.0, 1.0]);
    rejects(&with_error_sets(extra), "error.points.big");
    let mut duplicate = FuzzySets::neg_zero_pos();
    duplicate.sets = vec!["neg".into(), "zero".into(), "neg".into()];
    let config = FlcConfig {
        output: duplicate,
        ..FlcConfig::paper_default()
    };
    rejects(&config, "output.sets[2]");
    let mut dotted = FuzzySets::neg_zero_pos();
    dotted.sets[1] = "ze.ro".into();
    rejects(
        &FlcConfig {
            d_error: dotted,
            ..FlcConfig::paper_default()
        },
        "d_error.sets[1]",
    );
}

#[test]
fn scale_and_table_errors_name_the_key() {
    let base = FlcConfig::paper_default;
    rejects(
        &FlcConfig {
            error_scale_per_rad: 0.0,
            ..base()
        },
        "error_scale_per_rad",
    );
    rejects(
        &FlcConfig {
            error_rate_scale_per_rad_s: -1.0,
            ..base()
        },
        "error_rate_scale_per_rad_s",
    );
    rejects(
        &FlcConfig {
            output_scale_v: f64::NAN,
            ..base()
        },
        "output_scale_v",
    );
    rejects(
        &FlcConfig {
            table_size: 1,
            ..base()
        },
        "table_size",
    );
    rejects(
        &FlcConfig {
            position_loop: PositionLoopConfig {
                max_tilt_reference_rad: -0.1,
                ..PositionLoopConfig::default()
            },
            ..base()
        },
        "position_loop.max_tilt_reference_rad",
    );
}

#[test]
fn yaml_section_reads_with_ros_shapes_and_dotted_overrides() {
    let yaml = "controller:\n  ros__parameters:\n    flc:\n      output:\n        sets: [neg, zero, pos]\n        points: {neg: [-1, -1, -0.5, 0], zero: [-0.5, 0, 0.5], pos: [0, 0.5, 1, 1]}\n      rules: custom\n      inference: exact\n      error_scale_per_rad: 4.0\n      d_error:\n        sets: [decrease, increase]\n        points:\n          decrease: [-1.0, -1.0, 1.0]\n          increase: [-1.0, 1.0, 1.0]\n      rule_table:\n        decrease: [neg, neg, zero]\n        increase: [zero, pos, pos]\n";
    let mut set = params::ParameterSet::new();
    set.load_str(yaml, "flc.yaml").unwrap();
    set.set_override("controller", "flc.output.points.zero", "[-0.4, 0.0, 0.4]")
        .unwrap();
    let config: FlcConfig = set.read("controller", "flc").unwrap();
    assert_eq!(config.rules, RulePreset::Custom);
    assert_eq!(config.inference, Inference::Exact);
    assert_eq!(config.error_scale_per_rad, 4.0);
    assert_eq!(config.d_error, FuzzySets::decrease_increase());
    assert_eq!(config.output.points["zero"], vec![-0.4, 0.0, 0.4]);
    assert_eq!(config.error, FuzzySets::neg_zero_pos());
    let flc = Flc::new(&config, 12.0).unwrap();
    assert_eq!(flc.firing_strengths(0.0, 0.0).len(), 6);

    let mut bad = params::ParameterSet::new();
    bad.load_str(
        &yaml.replace("increase: [zero, pos, pos]", "increase: [zero, pos, big]"),
        "bad.yaml",
    )
    .unwrap();
    let error = bad
        .read::<FlcConfig>("controller", "flc")
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("'controller.flc.rule_table.increase[2]'") && error.contains("big"),
        "{error}"
    );
    let mut unknown = params::ParameterSet::new();
    unknown
        .load_str(
            "controller:\n  ros__parameters:\n    flc: {rule: table2}\n",
            "u.yaml",
        )
        .unwrap();
    let error = unknown
        .read::<FlcConfig>("controller", "flc")
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("'controller.flc.rule'") && error.contains("unknown key"),
        "{error}"
    );
}

#[test]
fn table2_with_two_d_error_sets_uses_its_neg_and_pos_rows() {
    let config = FlcConfig {
        d_error: FuzzySets::decrease_increase(),
        inference: Inference::Exact,
        ..FlcConfig::paper_default()
    };
    let flc = Flc::new(&config, 0.0).unwrap();
    // full Decrease, error zero → Table 2 (Neg, Zero) = Small = neg
    assert!(flc.output_normalised_exact(0.0, -1.0) < -0.5);
    // full Increase → High everywhere
    assert!(flc.output_normalised_exact(-1.0, 1.0) > 0.5);
}

// ---------------------------------------------------------------- controller contract

#[test]
fn controller_contract_and_diagnostics() {
    let mut config = FlcConfig::symmetric(5.0, 0.5, 12.0);
    config.position_loop.kp_rad_per_m = -0.03;
    let mut flc = Flc::new(&config, 12.0).unwrap();
    assert_eq!(flc.name(), "flc");
    assert_eq!(flc.diagnostics().fuzzy_activations, None);
    let state = State {
        position_m: 1.0,
        tilt_rad: 0.02,
        tilt_rate_rad_s: -0.1,
        ..State::UPRIGHT
    };
    let first = flc.update(&state, 1e-3);
    let diagnostics = flc.diagnostics();
    let activations = diagnostics.fuzzy_activations.unwrap();
    assert_eq!(activations.len(), 9);
    assert!(activations.iter().all(|w| (0.0..=1.0).contains(w)));
    assert!((diagnostics.tilt_reference_rad.unwrap() - 0.03).abs() < 1e-15);
    // e = 0.03 − 0.02 = 0.01 rad → ê = 0.05; ė = 0.1 → d̂ = 0.05: zero/zero and zero/pos fire
    assert!((activations[4] - 0.9).abs() < 1e-12, "{activations:?}");
    assert!((activations[5] - 0.1).abs() < 1e-12, "{activations:?}");
    flc.reset();
    assert_eq!(flc.diagnostics().fuzzy_activations, None);
    assert_eq!(flc.update(&state, 1e-3), first);
}

#[test]
fn rule_surface_exports_csv_and_svg() {
    let flc = Flc::new(&FlcConfig::paper_default(), 12.0).unwrap();
    let surface = flc.rule_surface(11);
    let csv = surface.to_csv();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "error,d_error,output_v");
    assert_eq!(lines.len(), 1 + 121);
    // first row: most negative error and d(error), in rad and rad/s
    let first: Vec<f64> = lines[1].split(',').map(|v| v.parse().unwrap()).collect();
    assert!(
        (first[0] + 0.2).abs() < 1e-12 && (first[1] + 2.0).abs() < 1e-12,
        "{first:?}"
    );
    assert_eq!(surface.errors_rad.len(), 11);
    assert!(surface.output_v.iter().all(|v| v.abs() <= 12.0));
    let svg = surface.to_svg();
    assert!(svg.starts_with("<?xml") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("(rad)") && svg.contains("(rad/s)") && svg.contains("output (V)"));
    assert_eq!(svg.matches("<rect").count(), 121 + 50 + 3);
}

proptest! {
    #[test]
    fn never_nan_for_finite_input(
        x in prop_oneof![any::<f64>().prop_filter("finite", |v| v.is_finite()), -1e3f64..1e3],
        v in prop_oneof![any::<f64>().prop_filter("finite", |v| v.is_finite()), -1e3f64..1e3],
        th in prop_oneof![any::<f64>().prop_filter("finite", |v| v.is_finite()), -2.0f64..2.0],
        w in prop_oneof![any::<f64>().prop_filter("finite", |v| v.is_finite()), -50.0f64..50.0],
        exact in any::<bool>(),
        table2 in any::<bool>(),
    ) {
        let mut config = FlcConfig {
            inference: if exact { Inference::Exact } else { Inference::Table },
            rules: if table2 { RulePreset::Table2 } else { RulePreset::Symmetric },
            table_size: 21,
            ..FlcConfig::paper_default()
        };
        config.position_loop.kp_rad_per_m = -10.0;
        config.position_loop.kd_rad_s_per_m = 10.0;
        let mut flc = Flc::new(&config, 12.0).unwrap();
        let out = flc.update(&State { position_m: x, velocity_m_s: v, tilt_rad: th, tilt_rate_rad_s: w }, 1e-3);
        prop_assert!(out.voltage_v.is_finite() && out.voltage_v.abs() <= 12.0, "{:?}", out);
        let activations = flc.diagnostics().fuzzy_activations.unwrap();
        prop_assert!(activations.iter().all(|a| a.is_finite()));
    }
}

// ---------------------------------------------------------------- closed loops

#[test]
fn symmetric_flc_balances_the_paper_linear_model() {
    for inference in [Inference::Table, Inference::Exact] {
        let config = FlcConfig {
            inference,
            ..FlcConfig::symmetric(2.0, 0.08, 1.5)
        };
        let mut flc = Flc::new(&config, 0.0).unwrap();
        let run = simulate(&mut flc, &EQ5_A, &EQ5_B, 0.1, 0.0);
        assert!(!run.diverged, "{inference:?}");
        assert!(run.tail_tilt_rad < 0.002, "{inference:?}: {:?}", run.last);
    }
}

#[test]
fn tuned_flc_balances_the_table1_model_within_12_v_and_returns_home() {
    // the Table-1 model cannot be balanced by tilt feedback alone (θ-only PD leaves a real
    // unstable pole through the ẋ coupling), so the outer loop is part of the design here
    for inference in [Inference::Table, Inference::Exact] {
        let mut config = FlcConfig {
            inference,
            ..FlcConfig::symmetric(3.0, 0.2, 19.6)
        };
        config.position_loop = PositionLoopConfig {
            kp_rad_per_m: -0.1,
            kd_rad_s_per_m: -0.27,
            max_tilt_reference_rad: 0.0,
        };
        let mut flc = Flc::new(&config, 12.0).unwrap();
        let run = simulate(&mut flc, &TABLE1_A, &TABLE1_B, 0.1, 0.0);
        println!(
            "Table-1 model ({inference:?}): peak |V| {:.2} V, final state {:?}, tail |x| {:.2e} m",
            run.peak_voltage_v, run.last, run.tail_position_m
        );
        assert!(!run.diverged);
        assert!(run.tail_tilt_rad < 0.002, "{:?}", run.last);
        assert!(run.tail_position_m < 1e-3, "{:?}", run.last);
        assert!(run.peak_voltage_v <= 12.0);
    }
}

#[test]
fn table2_on_the_paper_linear_model() {
    // Near the origin Table 2 agrees with the symmetric table (its Neg/Zero/Pos row and column
    // through Zero are Small/Mid/High); it differs only in the two off-diagonal corners.
    let mut flc = Flc::new(&FlcConfig::paper_default(), 0.0).unwrap();
    for tilt0_rad in [0.1, 0.3, 1.0] {
        let run = simulate(&mut flc, &EQ5_A, &EQ5_B, tilt0_rad, 0.0);
        println!(
            "Table 2 on eq. 5 from {tilt0_rad} rad: diverged {}, peak |V| {:.2}, final {:?}",
            run.diverged, run.peak_voltage_v, run.last
        );
        assert!(
            !run.diverged && run.tail_tilt_rad < 0.002,
            "{tilt0_rad}: {:?}",
            run.last
        );
    }
}

#[test]
fn table2_on_the_table1_model_with_the_tuned_scales() {
    let mut config = FlcConfig {
        rules: RulePreset::Table2,
        ..FlcConfig::symmetric(3.0, 0.2, 19.6)
    };
    config.position_loop = PositionLoopConfig {
        kp_rad_per_m: -0.1,
        kd_rad_s_per_m: -0.27,
        max_tilt_reference_rad: 0.0,
    };
    let mut flc = Flc::new(&config, 12.0).unwrap();
    let run = simulate(&mut flc, &TABLE1_A, &TABLE1_B, 0.1, 12.0);
    assert!(!run.diverged && run.tail_tilt_rad < 0.002, "{:?}", run.last);
    println!(
        "Table 2 on the Table-1 model: diverged {}, peak |V| {:.2}, final {:?}",
        run.diverged, run.peak_voltage_v, run.last
    );
}

// ---------------------------------------------------------------- timing (run with --ignored --release)

#[test]
#[ignore]
fn timing_per_update() {
    for inference in [Inference::Table, Inference::Exact] {
        let config = FlcConfig {
            inference,
            ..FlcConfig::symmetric(2.5, 0.18, 19.6)
        };
        let mut flc = Flc::new(&config, 12.0).unwrap();
        let states: Vec<State> = (0..10_000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                tilted(0.3 * (7.0 * t).sin(), 3.0 * (5.0 * t).cos())
            })
            .collect();
        let repeats = if inference == Inference::Table {
            1000
        } else {
            100
        };
        let start = std::time::Instant::now();
        let mut acc = 0.0;
        for _ in 0..repeats {
            for state in &states {
                acc += flc.update(std::hint::black_box(state), 1e-3).voltage_v;
            }
        }
        let ns = start.elapsed().as_nanos() as f64 / (repeats * states.len()) as f64;
        println!("{inference:?}: {ns:.1} ns/update (checksum {acc:.3})");
    }
}

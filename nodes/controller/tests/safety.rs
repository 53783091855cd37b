//! The safety cutoff is a tested error path: fall, rate and position limits, non-finite state.

use controller::safety::{SafetyConfig, SafetyCutoff, SafetyGate};
use params::Validate;
use plant_sim::State;

#[test]
fn upright_and_small_tilts_pass() {
    let c = SafetyConfig::default();
    assert_eq!(c.fall_tilt_limit_rad, 0.8);
    assert_eq!(c.check(&State::UPRIGHT), Ok(()));
    assert_eq!(
        c.check(&State {
            tilt_rad: -0.79,
            tilt_rate_rad_s: 50.0,
            position_m: 100.0,
            ..State::UPRIGHT
        }),
        Ok(())
    );
}

#[test]
fn fall_limit_trips_both_ways() {
    let c = SafetyConfig::default();
    for tilt in [0.81, -0.81, 3.0] {
        let err = c
            .check(&State {
                tilt_rad: tilt,
                ..State::UPRIGHT
            })
            .unwrap_err();
        assert_eq!(
            err,
            SafetyCutoff::Fallen {
                tilt_rad: tilt,
                limit_rad: 0.8
            }
        );
        assert!(err.to_string().contains("fallen"), "{err}");
    }
}

#[test]
fn non_finite_state_is_a_cutoff_before_any_limit() {
    let c = SafetyConfig::default();
    let err = c
        .check(&State {
            tilt_rad: f64::NAN,
            ..State::UPRIGHT
        })
        .unwrap_err();
    assert_eq!(err, SafetyCutoff::NonFiniteState { field: "tilt_rad" });
    let err = c
        .check(&State {
            velocity_m_s: f64::INFINITY,
            tilt_rad: 2.0,
            ..State::UPRIGHT
        })
        .unwrap_err();
    assert_eq!(
        err,
        SafetyCutoff::NonFiniteState {
            field: "velocity_m_s"
        }
    );
}

#[test]
fn optional_limits() {
    let c = SafetyConfig {
        tilt_rate_limit_rad_s: 10.0,
        position_limit_m: 2.0,
        ..SafetyConfig::default()
    };
    assert!(matches!(
        c.check(&State {
            tilt_rate_rad_s: -11.0,
            ..State::UPRIGHT
        }),
        Err(SafetyCutoff::TiltRate { .. })
    ));
    assert!(matches!(
        c.check(&State {
            position_m: 2.5,
            ..State::UPRIGHT
        }),
        Err(SafetyCutoff::Position { .. })
    ));
    assert_eq!(
        c.check(&State {
            position_m: 1.9,
            tilt_rate_rad_s: 9.0,
            ..State::UPRIGHT
        }),
        Ok(())
    );
}

#[test]
fn the_gate_latches_a_fall_until_the_tilt_is_back_inside_half_the_limit() {
    let mut gate = SafetyGate::new(SafetyConfig::default());
    let limit = SafetyConfig::default().fall_tilt_limit_rad;
    let tilted = |tilt_rad: f64| State {
        tilt_rad,
        ..State::UPRIGHT
    };
    assert_eq!(gate.check(&State::UPRIGHT), Ok(()));
    let first = gate.check(&tilted(limit + 0.2)).unwrap_err();
    assert!(matches!(first, SafetyCutoff::Fallen { .. }));
    // back inside the limit, not inside half of it: still the first cutoff
    assert_eq!(gate.check(&tilted(0.6 * limit)), Err(first));
    assert_eq!(gate.latched(), Some(first));
    assert_eq!(gate.check(&tilted(0.4 * limit)), Ok(()));
    assert_eq!(gate.latched(), None);
    // a non-finite sample is refused alone, not latched
    assert!(gate.check(&tilted(f64::NAN)).is_err());
    assert_eq!(gate.check(&tilted(0.1)), Ok(()));
}

#[test]
fn validation_names_the_key() {
    for bad in [0.0, -0.1, 2.0, f64::NAN] {
        let c = SafetyConfig {
            fall_tilt_limit_rad: bad,
            ..SafetyConfig::default()
        };
        assert_eq!(c.validate().unwrap_err().key, "fall_tilt_limit_rad");
    }
    let c = SafetyConfig {
        position_limit_m: -1.0,
        ..SafetyConfig::default()
    };
    assert_eq!(c.validate().unwrap_err().key, "position_limit_m");
    assert!(SafetyConfig::default().validate().is_ok());
}

#[test]
fn deserialises_with_defaults() {
    let mut set = params::ParameterSet::new();
    set.load_str(
        "controller:\n  ros__parameters:\n    safety: {position_limit_m: 3.0}\n",
        "s.yaml",
    )
    .unwrap();
    let c: SafetyConfig = set.read("controller", "safety").unwrap();
    assert_eq!(
        c,
        SafetyConfig {
            position_limit_m: 3.0,
            ..SafetyConfig::default()
        }
    );
}

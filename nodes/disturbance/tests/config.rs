//! The disturbance node's parameters: parsing through `params`, and errors that name the key.

use disturbance::{DisturbanceConfig, Injection, ProfileKind};
use params::{ParameterSet, Validate};

fn read(yaml_body: &str) -> Result<DisturbanceConfig, String> {
    let mut set = ParameterSet::new();
    let text = format!("disturbance:\n  ros__parameters:\n{yaml_body}");
    set.load_str(&text, "disturbance.yaml")
        .map_err(|e| e.to_string())?;
    set.read::<DisturbanceConfig>("disturbance", "")
        .map_err(|e| e.to_string())
}

fn key_of(config: DisturbanceConfig) -> String {
    config.validate().unwrap_err().key
}

#[test]
fn reads_every_profile_from_ros_parameters() {
    let pulse = read("    profile: pulse\n    injection: pitch-torque\n    amplitude: 0.3\n    start_s: 1.0\n    duration_s: 0.2\n").unwrap();
    assert_eq!(pulse.profile, ProfileKind::Pulse);
    assert_eq!(pulse.injection, Injection::PitchTorque);
    read("    profile: step\n    injection: voltage\n    amplitude: 1.0\n").unwrap();
    read("    profile: ramp\n    injection: position-offset\n    slope_per_s: 0.01\n    end_s: 3.0\n    hold: false\n").unwrap();
    read("    profile: pulse-train\n    amplitude: 1.0\n    width_s: 0.1\n    period_s: 1.0\n    count: 4\n").unwrap();
    read("    profile: random-pushes\n    seed: 5\n    end_s: 30.0\n    mean_interval_s: 2.0\n    width_s: 0.1\n    amplitude_min: -1.0\n    amplitude_max: 1.0\n    random_sign: true\n").unwrap();
    assert_eq!(read("    {}\n").unwrap().profile, ProfileKind::None);
}

#[test]
fn unknown_keys_and_values_are_named() {
    let e = read("    profile: pulse\n    amplitud: 1.0\n").unwrap_err();
    assert!(e.contains("'disturbance.amplitud': unknown key"), "{e}");
    let e = read("    profile: impulse\n").unwrap_err();
    assert!(
        e.contains("'disturbance.profile': unknown value 'impulse'"),
        "{e}"
    );
    let e = read("    injection: force\n").unwrap_err();
    assert!(
        e.contains("'disturbance.injection'") && e.contains("body-force"),
        "{e}"
    );
}

#[test]
fn missing_and_unused_keys_are_named() {
    let e = read("    profile: pulse\n    amplitude: 1.0\n").unwrap_err();
    assert!(
        e.contains("'disturbance.duration_s': missing (required by profile 'pulse')"),
        "{e}"
    );
    let e = read("    profile: step\n    amplitude: 1.0\n    duration_s: 0.2\n").unwrap_err();
    assert!(
        e.contains("'disturbance.duration_s': not used by profile 'step'"),
        "{e}"
    );
    let e = read("    amplitude: 1.0\n").unwrap_err();
    assert!(
        e.contains("'disturbance.amplitude': not used by profile 'none'"),
        "{e}"
    );
}

#[test]
fn validation_names_the_offending_key() {
    let pulse = DisturbanceConfig {
        profile: ProfileKind::Pulse,
        amplitude: Some(1.0),
        duration_s: Some(0.2),
        ..Default::default()
    };
    assert!(pulse.validate().is_ok());
    assert_eq!(
        key_of(DisturbanceConfig {
            duration_s: Some(0.0),
            ..pulse.clone()
        }),
        "duration_s"
    );
    assert_eq!(
        key_of(DisturbanceConfig {
            duration_s: Some(-0.2),
            ..pulse.clone()
        }),
        "duration_s"
    );
    assert_eq!(
        key_of(DisturbanceConfig {
            amplitude: Some(f64::NAN),
            ..pulse.clone()
        }),
        "amplitude"
    );
    assert_eq!(
        key_of(DisturbanceConfig {
            start_s: Some(f64::INFINITY),
            ..pulse.clone()
        }),
        "start_s"
    );

    let train = DisturbanceConfig {
        profile: ProfileKind::PulseTrain,
        amplitude: Some(1.0),
        width_s: Some(0.1),
        period_s: Some(0.5),
        count: Some(3),
        ..Default::default()
    };
    assert!(train.validate().is_ok());
    assert_eq!(
        key_of(DisturbanceConfig {
            width_s: Some(0.6),
            ..train.clone()
        }),
        "width_s"
    );
    assert_eq!(
        key_of(DisturbanceConfig {
            count: Some(0),
            ..train.clone()
        }),
        "count"
    );
    assert_eq!(
        key_of(DisturbanceConfig {
            period_s: Some(0.0),
            ..train.clone()
        }),
        "period_s"
    );

    let ramp = DisturbanceConfig {
        profile: ProfileKind::Ramp,
        slope_per_s: Some(1.0),
        start_s: Some(2.0),
        ..Default::default()
    };
    assert!(ramp.validate().is_ok());
    assert_eq!(
        key_of(DisturbanceConfig {
            end_s: Some(1.0),
            ..ramp.clone()
        }),
        "end_s"
    );
    assert_eq!(
        key_of(DisturbanceConfig {
            hold: Some(true),
            ..ramp.clone()
        }),
        "hold"
    );

    let pushes = DisturbanceConfig {
        profile: ProfileKind::RandomPushes,
        end_s: Some(10.0),
        mean_interval_s: Some(1.0),
        width_s: Some(0.1),
        amplitude_min: Some(0.5),
        amplitude_max: Some(1.0),
        ..Default::default()
    };
    assert!(pushes.validate().is_ok());
    assert_eq!(
        key_of(DisturbanceConfig {
            mean_interval_s: Some(0.1),
            ..pushes.clone()
        }),
        "mean_interval_s"
    );
    assert_eq!(
        key_of(DisturbanceConfig {
            amplitude_max: Some(0.4),
            ..pushes.clone()
        }),
        "amplitude_max"
    );
    assert_eq!(
        key_of(DisturbanceConfig {
            end_s: None,
            ..pushes.clone()
        }),
        "end_s"
    );
    assert_eq!(
        key_of(DisturbanceConfig {
            end_s: Some(1e9),
            ..pushes.clone()
        }),
        "mean_interval_s"
    );
}

#[test]
fn validation_error_through_params_names_the_file_and_full_key() {
    let e = read("    profile: pulse\n    amplitude: 1.0\n    duration_s: -1.0\n").unwrap_err();
    assert_eq!(
        e,
        "disturbance.yaml: parameter 'disturbance.duration_s': must be > 0 (got -1)"
    );
}

#[test]
fn amplitudes_beyond_the_injection_points_range_are_refused() {
    let e = read("    profile: pulse\n    amplitude: 1.0e300\n    duration_s: 0.2\n").unwrap_err();
    assert_eq!(
        e,
        "disturbance.yaml: parameter 'disturbance.amplitude': must be within [-10000, 10000] N at injection 'body-force' (got 1e300)"
    );
    for (body, key) in [
        (
            "profile: step\n    injection: voltage\n    amplitude: -1001",
            "amplitude",
        ),
        (
            "profile: ramp\n    injection: pitch-torque\n    slope_per_s: 2.0e3",
            "slope_per_s",
        ),
        (
            "profile: random-pushes\n    end_s: 10\n    mean_interval_s: 1\n    width_s: 0.1\n    amplitude_min: 0\n    amplitude_max: 1.0e7",
            "amplitude_max",
        ),
    ] {
        let e = read(&format!("    {body}\n")).unwrap_err();
        assert!(
            e.contains(&format!("'disturbance.{key}': must be within")),
            "{body}: {e}"
        );
    }
    // the edge itself is allowed
    read("    profile: step\n    injection: position-offset\n    amplitude: -1000\n").unwrap();
    assert_eq!(
        disturbance::max_magnitude(disturbance::Injection::BodyForce),
        1e4
    );
}

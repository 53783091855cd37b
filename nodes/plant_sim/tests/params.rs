//! Plant parameters: Table 1, defaults, parameter-file reading and validation messages.

use params::{ParameterSet, Validate};
use plant_sim::params::{PlantConfig, PlantModel, RobotParams, build_plant};

fn read(yaml: &str) -> Result<PlantConfig, String> {
    let mut set = ParameterSet::new();
    set.load_str(yaml, "plant.yaml")
        .map_err(|e| e.to_string())?;
    set.read::<PlantConfig>("plant_sim", "")
        .map_err(|e| e.to_string())
}

#[test]
fn derived_masses_match_the_notes() {
    let r = RobotParams::table1();
    assert!((r.alpha() - 2.1).abs() < 1e-12);
    assert!((r.beta() - 0.007028).abs() < 1e-12);
    assert!(r.validate().is_ok());
}

#[test]
fn empty_section_gives_the_defaults() {
    let c = read("plant_sim:\n  ros__parameters: {}\n").expect("defaults");
    assert_eq!(c, PlantConfig::default());
    assert_eq!(c.model, PlantModel::Nonlinear);
    assert_eq!(c.integration_step_s, 0.001);
    assert_eq!(c.robot, RobotParams::table1());
    assert_eq!(c.voltage_limit(), None);
}

#[test]
fn nested_keys_and_kebab_case_model() {
    let c = read(
        "plant_sim:\n  ros__parameters:\n    model: paper-linear\n    voltage_saturation: true\n    voltage_limit_v: 6.0\n    initial_state: {tilt_rad: 0.1}\n    robot: {pendulum_mass_kg: 2.0}\n",
    )
    .expect("valid");
    assert_eq!(c.model, PlantModel::PaperLinear);
    assert_eq!(c.model.name(), "paper-linear");
    assert_eq!(c.voltage_limit(), Some(6.0));
    assert_eq!(c.initial_state.to_state().tilt_rad, 0.1);
    assert_eq!(c.robot.pendulum_mass_kg, 2.0);
    assert_eq!(c.robot.wheel_mass_kg, 0.2, "other robot keys keep Table 1");
    assert_eq!(build_plant(&c).expect("valid").name(), "paper-linear");
}

#[test]
fn bad_values_name_their_keys() {
    let cases = [
        (
            "robot: {pendulum_mass_kg: -1.5}",
            "plant_sim.robot.pendulum_mass_kg",
            "must be within [0.001, 1000] (got -1.5)",
        ),
        (
            "robot: {wheel_radius_m: 0}",
            "plant_sim.robot.wheel_radius_m",
            "must be within [0.001, 10] (got 0)",
        ),
        (
            "robot: {pendulum_inertia_kg_m2: 0.0}",
            "plant_sim.robot.pendulum_inertia_kg_m2",
            "must be within [1e-9, 1000] (got 0)",
        ),
        (
            "integration_step_s: 0.02",
            "plant_sim.integration_step_s",
            "must be within [1e-6, 0.01] (got 0.02)",
        ),
        (
            "integration_step_s: 0",
            "plant_sim.integration_step_s",
            "must be within [1e-6, 0.01] (got 0)",
        ),
        (
            "viscous_friction_n_s_per_m: -0.1",
            "plant_sim.viscous_friction_n_s_per_m",
            "must be within [0, 1000] (got -0.1)",
        ),
        (
            "voltage_limit_v: 0",
            "plant_sim.voltage_limit_v",
            "must be within (0, 1000] (got 0)",
        ),
        // ranges beyond which the values make no physical or numerical sense (issue 15)
        (
            "integration_step_s: 1.0e-9",
            "plant_sim.integration_step_s",
            "must be within [1e-6, 0.01] (got 1e-9)",
        ),
        (
            "initial_state: {tilt_rad: 1.0e308}",
            "plant_sim.initial_state.tilt_rad",
            "must be within (−π, π] = (-3.141592653589793, 3.141592653589793] (got 1e308)",
        ),
        (
            "initial_state: {tilt_rad: -3.141592653589793}",
            "plant_sim.initial_state.tilt_rad",
            "(got -3.141592653589793)",
        ),
        (
            "initial_state: {velocity_m_s: 1.0e6}",
            "plant_sim.initial_state.velocity_m_s",
            "must be within [-100, 100] (got 1000000)",
        ),
        (
            "robot: {pendulum_mass_kg: 1.0e300}",
            "plant_sim.robot.pendulum_mass_kg",
            "must be within [0.001, 1000]",
        ),
        (
            "robot: {gravity_m_s2: 1.0e-300}",
            "plant_sim.robot.gravity_m_s2",
            "must be within [0.1, 100]",
        ),
        (
            "voltage_limit_v: 1.0e9",
            "plant_sim.voltage_limit_v",
            "must be within (0, 1000] (got 1000000000)",
        ),
        ("model: linear", "plant_sim.model", "paper-linear"),
        (
            "robot: {pendulum_mass: 1}",
            "plant_sim.robot.pendulum_mass",
            "unknown key",
        ),
        (
            "initial_state: {tilt: 1}",
            "plant_sim.initial_state.tilt",
            "unknown key",
        ),
        (
            "integration_step: 0.001",
            "plant_sim.integration_step",
            "unknown key",
        ),
    ];
    for (body, key, problem) in cases {
        let e = read(&format!("plant_sim:\n  ros__parameters:\n    {body}\n")).unwrap_err();
        assert!(
            e.contains(&format!("'{key}'")) && e.contains(problem),
            "{body}: {e}"
        );
    }
}

#[test]
fn range_edges_are_accepted() {
    for body in [
        "initial_state: {tilt_rad: 3.141592653589793}",
        "integration_step_s: 0.000001",
        "integration_step_s: 0.01",
        "voltage_limit_v: 1000",
        "robot: {pendulum_mass_kg: 0.001, wheel_mass_kg: 1000}",
        "robot: {wheel_inertia_kg_m2: 1.0e-9, gravity_m_s2: 0.1}",
    ] {
        read(&format!("plant_sim:\n  ros__parameters:\n    {body}\n"))
            .unwrap_or_else(|e| panic!("{body}: {e}"));
    }
}

#[test]
fn motorless_robot_is_allowed() {
    let c =
        read("plant_sim:\n  ros__parameters:\n    robot: {motor_torque_constant_n_m_per_a: 0}\n")
            .expect("Km = 0 is a valid experiment");
    assert_eq!(c.robot.motor_torque_constant_n_m_per_a, 0.0);
}

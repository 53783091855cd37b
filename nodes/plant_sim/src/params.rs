//! Parameters of the plant: the robot's physical constants (Table 1) and the `plant_sim` node's
//! configuration, both read from ROS 2 parameter files and validated.
//!
//! Every field carries its SI unit in its name. Missing keys take their defaults (Table 1 for the
//! robot), unknown keys are rejected, and [`Validate`] rejects values that make no physical sense
//! with the key relative to the section (e.g. `robot.pendulum_mass_kg`), the value and the
//! allowed range, in one line.
//!
//! The ranges (both ends included unless marked):
//!
//! | key | range | why |
//! |---|---|---|
//! | `integration_step_s` | [`MIN_INTEGRATION_STEP_S`] (1 µs) … [`MAX_INTEGRATION_STEP_S`] (10 ms) | below 1 µs RK4 gains nothing on poles of 14–100 rad/s and costs a million steps per simulated second; above 10 ms it stops resolving them |
//! | `voltage_limit_v` | (0, 1000] V | 0 is a motor that cannot move; no balancing robot's driver gives kilovolts |
//! | `viscous_friction_n_s_per_m` | [0, 1000] N·s/m | |
//! | `input_delay_s` | [0, [`MAX_INPUT_DELAY_S`]] s | |
//! | `initial_state.tilt_rad` | (−π, π] rad | an angle: every lean has one value there |
//! | `initial_state.position_m` | [−1000, 1000] m | |
//! | `initial_state.velocity_m_s`, `initial_state.tilt_rate_rad_s` | [−100, 100] m/s, rad/s | 360 km/h; 16 turns a second |
//! | `robot.*_mass_kg` | [0.001, 1000] kg | |
//! | `robot.wheel_radius_m`, `robot.pendulum_length_m` | [0.001, 10] m | |
//! | `robot.*_inertia_kg_m2` | [1e-9, 1000] kg·m² | |
//! | `robot.armature_resistance_ohm` | [0.001, 10000] Ω | |
//! | `robot.gravity_m_s2` | [0.1, 100] m/s² | the Moon is 1.6, Jupiter 24.8 |
//! | `robot.motor_torque_constant_n_m_per_a`, `robot.back_emf_constant_v_s_per_rad` | [0, 100] | 0 is a meaningful experiment (no motor, no back-EMF) |
//!
//! Table 1's values sit well inside every range (by at least a factor of 100 each way for the
//! masses, lengths and inertias), and within them α, β and the dynamics stay finite.

use crate::nonlinear::NonlinearPlant;
use crate::paper_linear::PaperLinearPlant;
use crate::{Plant, State};
use params::{ParamError, Validate, require_finite, require_in_range};
use serde::{Deserialize, Serialize};

/// Physical constants of the robot, as in the paper's Table 1 (symbols in brackets).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotParams {
    /// Motor torque constant `Km`, N·m/A.
    pub motor_torque_constant_n_m_per_a: f64,
    /// Motor back-EMF constant `Ke`, V·s/rad.
    pub back_emf_constant_v_s_per_rad: f64,
    /// Mass of the body (the "pendulum") `Mp`, kg.
    pub pendulum_mass_kg: f64,
    /// Mass of one wheel `Mw`, kg.
    pub wheel_mass_kg: f64,
    /// Motor armature resistance `Ra`, Ω.
    pub armature_resistance_ohm: f64,
    /// Wheel radius `r`, m.
    pub wheel_radius_m: f64,
    /// Distance from the wheel axle to the body's centre of mass `L`, m.
    pub pendulum_length_m: f64,
    /// Gravitational acceleration `g`, m/s².
    pub gravity_m_s2: f64,
    /// Moment of inertia of one wheel about its axle `Iw`, kg·m².
    pub wheel_inertia_kg_m2: f64,
    /// Moment of inertia of the body about its centre of mass `Ip`, kg·m².
    pub pendulum_inertia_kg_m2: f64,
}

impl RobotParams {
    /// The values of the paper's Table 1.
    pub const fn table1() -> RobotParams {
        RobotParams {
            motor_torque_constant_n_m_per_a: 0.3674,
            back_emf_constant_v_s_per_rad: 0.7661,
            pendulum_mass_kg: 1.5,
            wheel_mass_kg: 0.2,
            armature_resistance_ohm: 14.0,
            wheel_radius_m: 0.06,
            pendulum_length_m: 0.05,
            gravity_m_s2: 9.81,
            wheel_inertia_kg_m2: 0.00036,
            pendulum_inertia_kg_m2: 0.003278,
        }
    }

    /// `α = 2·Mw + 2·Iw/r² + Mp`, kg: the mass the axle's translation sees (both wheels, their
    /// rolling inertia reflected through the radius, and the body).
    pub fn alpha(&self) -> f64 {
        let r = self.wheel_radius_m;
        2.0 * self.wheel_mass_kg + 2.0 * self.wheel_inertia_kg_m2 / (r * r) + self.pendulum_mass_kg
    }

    /// `β = Mp·L² + Ip`, kg·m²: the body's moment of inertia about the wheel axle.
    pub fn beta(&self) -> f64 {
        let l = self.pendulum_length_m;
        self.pendulum_mass_kg * l * l + self.pendulum_inertia_kg_m2
    }
}

impl Default for RobotParams {
    fn default() -> Self {
        RobotParams::table1()
    }
}

impl Validate for RobotParams {
    fn validate(&self) -> Result<(), ParamError> {
        // Km = 0 or Ke = 0 are meaningful experiments (no motor, no back-EMF); the rest must be
        // > 0. Ranges: the module's table.
        for (key, value, low, high) in [
            (
                "motor_torque_constant_n_m_per_a",
                self.motor_torque_constant_n_m_per_a,
                0.0,
                100.0,
            ),
            (
                "back_emf_constant_v_s_per_rad",
                self.back_emf_constant_v_s_per_rad,
                0.0,
                100.0,
            ),
            ("pendulum_mass_kg", self.pendulum_mass_kg, 1e-3, 1e3),
            ("wheel_mass_kg", self.wheel_mass_kg, 1e-3, 1e3),
            (
                "armature_resistance_ohm",
                self.armature_resistance_ohm,
                1e-3,
                1e4,
            ),
            ("wheel_radius_m", self.wheel_radius_m, 1e-3, 10.0),
            ("pendulum_length_m", self.pendulum_length_m, 1e-3, 10.0),
            ("gravity_m_s2", self.gravity_m_s2, 0.1, 100.0),
            ("wheel_inertia_kg_m2", self.wheel_inertia_kg_m2, 1e-9, 1e3),
            (
                "pendulum_inertia_kg_m2",
                self.pendulum_inertia_kg_m2,
                1e-9,
                1e3,
            ),
        ] {
            require_in_range(key, value, low, high)?;
        }
        Ok(())
    }
}

/// Which plant model the simulator integrates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlantModel {
    /// The paper's eq. 1–2 in their consistent form, from [`RobotParams`].
    #[default]
    Nonlinear,
    /// The paper's eq. 5 as published.
    PaperLinear,
}

impl PlantModel {
    /// The parameter-file spelling: `nonlinear` or `paper-linear`.
    pub fn name(self) -> &'static str {
        match self {
            PlantModel::Nonlinear => "nonlinear",
            PlantModel::PaperLinear => "paper-linear",
        }
    }
}

/// The state the simulation starts from, in the project convention (see [`crate::conventions`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitialState {
    pub position_m: f64,
    pub velocity_m_s: f64,
    /// Forward lean from upright, rad.
    pub tilt_rad: f64,
    pub tilt_rate_rad_s: f64,
}

impl InitialState {
    pub fn to_state(&self) -> State {
        State {
            position_m: self.position_m,
            velocity_m_s: self.velocity_m_s,
            tilt_rad: self.tilt_rad,
            tilt_rate_rad_s: self.tilt_rate_rad_s,
        }
    }
}

impl Validate for InitialState {
    fn validate(&self) -> Result<(), ParamError> {
        require_in_range("position_m", self.position_m, -1e3, 1e3)?;
        require_in_range("velocity_m_s", self.velocity_m_s, -100.0, 100.0)?;
        require_finite("tilt_rad", self.tilt_rad)?;
        if !(self.tilt_rad > -std::f64::consts::PI && self.tilt_rad <= std::f64::consts::PI) {
            return Err(ParamError::new(
                "tilt_rad",
                format!(
                    "must be within (−π, π] = (-3.141592653589793, 3.141592653589793] (got {})",
                    params::number(self.tilt_rad)
                ),
            ));
        }
        require_in_range("tilt_rate_rad_s", self.tilt_rate_rad_s, -100.0, 100.0)
    }
}

/// Largest accepted input delay, s: far beyond what any balancing loop here survives (their
/// delay margins are tens of milliseconds), and it bounds the queue of pending commands.
pub const MAX_INPUT_DELAY_S: f64 = 1.0;

/// Largest accepted integration step: beyond it RK4 stops resolving the fastest pole (~14 rad/s
/// for Table 1, ~100 rad/s under the stiffer closed loops) to the accuracy the tests rely on.
pub const MAX_INTEGRATION_STEP_S: f64 = 0.01;

/// Smallest accepted integration step (and so the floor of any step the simulator takes): below
/// it RK4's error on these poles (∝ h⁴) is far under f64's resolution of the state, and a
/// simulated second costs more than a million steps.
pub const MIN_INTEGRATION_STEP_S: f64 = 1e-6;

/// Parameters of the `plant_sim` node.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantConfig {
    pub model: PlantModel,
    /// Fixed RK4 step, s; in `[1e-6, 0.01]`.
    pub integration_step_s: f64,
    /// Clip the motor voltage to `±voltage_limit_v` before it reaches the plant.
    pub voltage_saturation: bool,
    /// Magnitude of the voltage limit, V (used when `voltage_saturation` is true).
    pub voltage_limit_v: f64,
    /// Viscous wheel-ground/bearing friction `b`: a force `−b·ẋ` on the axle's translation, N·s/m.
    pub viscous_friction_n_s_per_m: f64,
    /// Pure delay between a voltage command and the motor, s (transport, driver and computing
    /// latency): the voltage asked for at `t` reaches the motor at `t + input_delay_s`, 0 V
    /// before the first command arrives. 0 (the default) = none. A delay of whole control
    /// periods is the usual reading ("N periods of control delay"); any value in
    /// `[0, MAX_INPUT_DELAY_S]` works. Pushes and torques are not delayed.
    pub input_delay_s: f64,
    pub initial_state: InitialState,
    pub robot: RobotParams,
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            model: PlantModel::Nonlinear,
            integration_step_s: 0.001,
            voltage_saturation: false,
            voltage_limit_v: 12.0,
            viscous_friction_n_s_per_m: 0.0,
            input_delay_s: 0.0,
            initial_state: InitialState::default(),
            robot: RobotParams::table1(),
        }
    }
}

impl PlantConfig {
    /// The voltage limit when saturation is on.
    pub fn voltage_limit(&self) -> Option<f64> {
        self.voltage_saturation.then_some(self.voltage_limit_v)
    }

    /// Validates the configuration and builds the selected plant model.
    pub fn build_plant(&self) -> Result<Box<dyn Plant>, ParamError> {
        self.validate()?;
        let b = self.viscous_friction_n_s_per_m;
        Ok(match self.model {
            PlantModel::Nonlinear => {
                Box::new(NonlinearPlant::new(&self.robot).with_viscous_friction(b))
            }
            PlantModel::PaperLinear => Box::new(
                PaperLinearPlant::with_disturbance_params(&self.robot).with_viscous_friction(b),
            ),
        })
    }
}

/// Validates `config` and builds its plant (same as [`PlantConfig::build_plant`]).
pub fn build_plant(config: &PlantConfig) -> Result<Box<dyn Plant>, ParamError> {
    config.build_plant()
}

impl Validate for PlantConfig {
    fn validate(&self) -> Result<(), ParamError> {
        require_in_range(
            "integration_step_s",
            self.integration_step_s,
            MIN_INTEGRATION_STEP_S,
            MAX_INTEGRATION_STEP_S,
        )?;
        require_finite("voltage_limit_v", self.voltage_limit_v)?;
        if !(self.voltage_limit_v > 0.0 && self.voltage_limit_v <= 1e3) {
            return Err(ParamError::new(
                "voltage_limit_v",
                format!(
                    "must be within (0, 1000] (got {})",
                    params::number(self.voltage_limit_v)
                ),
            ));
        }
        require_in_range(
            "viscous_friction_n_s_per_m",
            self.viscous_friction_n_s_per_m,
            0.0,
            1e3,
        )?;
        params::require_in_range("input_delay_s", self.input_delay_s, 0.0, MAX_INPUT_DELAY_S)?;
        self.initial_state
            .validate()
            .map_err(|e| e.within("initial_state"))?;
        self.robot.validate().map_err(|e| e.within("robot"))
    }
}

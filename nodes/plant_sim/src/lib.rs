//! Plant models of a two-wheeled self-balancing robot, integrated with fixed-step RK4.
//!
//! Two models sit behind the [`Plant`] trait:
//! - [`nonlinear::NonlinearPlant`]: the paper's eq. 1–2 in their dimensionally consistent form,
//!   parameters from Table 1 ([`params::RobotParams`]);
//! - [`paper_linear::PaperLinearPlant`]: the paper's linear model, eq. 5, exactly as published.
//!
//! Every state, input and matrix in this crate uses the sign convention of [`conventions`].
//! [`simulator::Simulator`] wraps a plant with its integration step, voltage saturation and the
//! rejection of non-finite voltages; [`linearize`] turns any plant into `A`, `B` at upright.

pub mod conventions;
pub mod linearize;
pub mod nonlinear;
pub mod paper_linear;
pub mod params;
pub mod rk4;
pub mod simulator;
pub mod trajectory;

use nalgebra::Vector4;

/// Robot state in the project's sign convention (see [`conventions`]), SI units.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct State {
    /// Wheel-axle position along the ground, metres, positive forward.
    pub position_m: f64,
    /// Wheel-axle velocity, m/s, positive forward.
    pub velocity_m_s: f64,
    /// Body tilt from upright, radians, positive = leaning forward (REP-103 pitch).
    pub tilt_rad: f64,
    /// Body tilt rate, rad/s.
    pub tilt_rate_rad_s: f64,
}

impl State {
    /// The upright equilibrium at the origin.
    pub const UPRIGHT: State = State {
        position_m: 0.0,
        velocity_m_s: 0.0,
        tilt_rad: 0.0,
        tilt_rate_rad_s: 0.0,
    };

    /// `[x, ẋ, θ, θ̇]`, the order used by every matrix in the project.
    pub fn to_vector(&self) -> Vector4<f64> {
        Vector4::new(
            self.position_m,
            self.velocity_m_s,
            self.tilt_rad,
            self.tilt_rate_rad_s,
        )
    }

    /// Inverse of [`State::to_vector`].
    pub fn from_vector(v: &Vector4<f64>) -> State {
        State {
            position_m: v[0],
            velocity_m_s: v[1],
            tilt_rad: v[2],
            tilt_rate_rad_s: v[3],
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.to_vector().iter().all(|c| c.is_finite())
    }
}

/// Inputs acting on the plant, held constant over one step (zero-order hold).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlantInput {
    /// Voltage applied to both motors, volts; positive drives the robot forward.
    pub voltage_v: f64,
    /// External horizontal force on the body's centre of mass, newtons, positive forward.
    pub body_force_n: f64,
    /// External torque on the body about the wheel axle, N·m, positive tips the body forward.
    pub pitch_torque_n_m: f64,
}

/// A continuous-time plant model `ṡ = f(s, u)` in the project's sign convention.
pub trait Plant: Send {
    /// Short identifier, e.g. `nonlinear` or `paper-linear`.
    fn name(&self) -> &'static str;
    /// Time derivative of the state: `[ẋ, ẍ, θ̇, θ̈]`.
    fn derivative(&self, state: &Vector4<f64>, input: &PlantInput) -> Vector4<f64>;
}

//! The paper's nonlinear model (eq. 1–2) in its dimensionally consistent form, with external inputs.
//!
//! # Equations, in the project convention
//! With `θ` the forward lean from upright (`θ = π − θₚ`, see [`crate::conventions`]),
//! `α = 2·Mw + 2·Iw/r² + Mp` and `β = Mp·L² + Ip` ([`RobotParams::alpha`], [`RobotParams::beta`]):
//!
//! ```text
//! (1)  α·ẍ + Mp·L·cos θ·θ̈ = Mp·L·θ̇²·sin θ + 2·Km/(Ra·r)·V − 2·Km·Ke/(Ra·r²)·ẋ − b·ẋ + F
//! (2)  Mp·L·cos θ·ẍ + β·θ̈ = Mp·g·L·sin θ  + 2·Km/Ra·V     − 2·Km·Ke/(Ra·r)·ẋ  + F·L·cos θ + τ
//! ```
//!
//! These are the paper's eq. 1 and 2 after the substitution `θₚ = π − θ` (`sin θₚ = sin θ`,
//! `cos θₚ = −cos θ`, `θ̈ₚ = −θ̈`; eq. 2 is multiplied by −1), with its two printing defects
//! corrected (see `docs/model.md`):
//! - the voltage term of eq. 2 is `2·Km/(Ra·β)·V` (the printed `1/r` is dimensionally wrong);
//! - the centripetal term of eq. 1 is `(Mp·L/α)·θ̇²·sin θ` (the printed text lacks `1/α`).
//!
//! Both follow from the Lagrangian with the body's centre of mass at `(x + L·sin θ, L·cos θ)`:
//! `T = ½·α·ẋ² + Mp·L·cos θ·ẋ·θ̇ + ½·β·θ̇²`, `V = Mp·g·L·cos θ`, see [`NonlinearPlant::energy_j`].
//!
//! # External inputs
//! - `F` ([`PlantInput::body_force_n`]): a horizontal force at the centre of mass. Its point of
//!   application moves by `δx + L·cos θ·δθ` under a virtual displacement, so its generalized
//!   forces are `F` on `x` and `F·L·cos θ` on `θ`.
//! - `τ` ([`PlantInput::pitch_torque_n_m`]): a torque on the body about the axle, generalized
//!   force on `θ` only.
//! - `b` (viscous friction): a force `−b·ẋ` on `x` only (it acts at the wheels).
//!
//! Eq. 1–2 are implicit in `ẍ` and `θ̈`; the 2×2 mass matrix `[[α, Mp·L·cos θ], [Mp·L·cos θ, β]]`
//! has determinant `α·β − (Mp·L·cos θ)² ≥ α·β − (Mp·L)² > 0`, so it is solved exactly by
//! Cramer's rule at every evaluation.

use crate::params::RobotParams;
use crate::{Plant, PlantInput};
use nalgebra::Vector4;

/// Eq. 1–2 (consistent form) with coefficients precomputed from [`RobotParams`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NonlinearPlant {
    robot: RobotParams,
    alpha: f64,
    beta: f64,
    /// `Mp·L`, kg·m
    mp_l: f64,
    /// `Mp·g·L`, N·m
    mp_g_l: f64,
    /// `L`, m
    length_m: f64,
    /// generalized force on `x` per volt, `2·Km/(Ra·r)`
    x_per_volt: f64,
    /// damping on `x` per m/s: back-EMF `2·Km·Ke/(Ra·r²)` plus the viscous friction `b`
    x_damping: f64,
    /// generalized force on `θ` per volt, `2·Km/Ra`
    tilt_per_volt: f64,
    /// back-EMF reaction on `θ` per m/s, `2·Km·Ke/(Ra·r)`
    tilt_back_emf: f64,
    viscous_friction_n_s_per_m: f64,
}

impl NonlinearPlant {
    /// The model for `robot`, without friction. `robot` is assumed valid (see
    /// [`params::Validate`]); positive masses and inertias keep the mass matrix invertible.
    pub fn new(robot: &RobotParams) -> NonlinearPlant {
        let km = robot.motor_torque_constant_n_m_per_a;
        let ke = robot.back_emf_constant_v_s_per_rad;
        let ra = robot.armature_resistance_ohm;
        let r = robot.wheel_radius_m;
        let l = robot.pendulum_length_m;
        let mp = robot.pendulum_mass_kg;
        NonlinearPlant {
            robot: *robot,
            alpha: robot.alpha(),
            beta: robot.beta(),
            mp_l: mp * l,
            mp_g_l: mp * robot.gravity_m_s2 * l,
            length_m: l,
            x_per_volt: 2.0 * km / (ra * r),
            x_damping: 2.0 * km * ke / (ra * r * r),
            tilt_per_volt: 2.0 * km / ra,
            tilt_back_emf: 2.0 * km * ke / (ra * r),
            viscous_friction_n_s_per_m: 0.0,
        }
    }

    /// The Table 1 robot.
    pub fn table1() -> NonlinearPlant {
        NonlinearPlant::new(&RobotParams::table1())
    }

    /// The same plant with a viscous friction force `−b·ẋ` on the axle, `b` in N·s/m.
    pub fn with_viscous_friction(mut self, b_n_s_per_m: f64) -> NonlinearPlant {
        self.x_damping += b_n_s_per_m - self.viscous_friction_n_s_per_m;
        self.viscous_friction_n_s_per_m = b_n_s_per_m;
        self
    }

    pub fn robot(&self) -> &RobotParams {
        &self.robot
    }

    /// Total mechanical energy, J, from the Lagrangian (zero potential at axle height):
    /// `½·α·ẋ² + Mp·L·cos θ·ẋ·θ̇ + ½·β·θ̇² + Mp·g·L·cos θ`. In the paper's angle this is
    /// `½·α·ẋ² + Mp·L·ẋ·θ̇ₚ·cos θₚ + ½·β·θ̇ₚ² − Mp·g·L·cos θₚ`. Conserved when `Km = 0`, `b = 0`
    /// and no external input acts.
    pub fn energy_j(&self, state: &Vector4<f64>) -> f64 {
        let (xd, th, thd) = (state[1], state[2], state[3]);
        let c = th.cos();
        0.5 * self.alpha * xd * xd
            + self.mp_l * c * xd * thd
            + 0.5 * self.beta * thd * thd
            + self.mp_g_l * c
    }
}

impl Plant for NonlinearPlant {
    fn name(&self) -> &'static str {
        "nonlinear"
    }

    #[inline]
    fn derivative(&self, state: &Vector4<f64>, input: &PlantInput) -> Vector4<f64> {
        let (xd, th, thd) = (state[1], state[2], state[3]);
        let (s, c) = th.sin_cos();
        let v = input.voltage_v;
        let f = input.body_force_n;
        let q_x = self.mp_l * thd * thd * s + self.x_per_volt * v - self.x_damping * xd + f;
        let q_th = self.mp_g_l * s + self.tilt_per_volt * v - self.tilt_back_emf * xd
            + f * self.length_m * c
            + input.pitch_torque_n_m;
        let m12 = self.mp_l * c;
        let inv_det = 1.0 / (self.alpha * self.beta - m12 * m12);
        let xdd = (self.beta * q_x - m12 * q_th) * inv_det;
        let thdd = (self.alpha * q_th - m12 * q_x) * inv_det;
        Vector4::new(xd, xdd, thd, thdd)
    }
}

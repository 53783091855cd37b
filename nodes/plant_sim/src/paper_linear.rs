//! The paper's linear model, eq. 5, with its published matrices, mapped onto the project convention.
//!
//! Eq. 5 reads `ṡ₅ = A₅·s₅ + B₅·V₅` with
//!
//! ```text
//! A₅ = [[0, 1, 0, 0], [0, −2.63, 2.95, 0], [0, 0, 0, 1], [0, 30.47, 82.64, 0]]
//! B₅ = [0, −3.09, 0, 101.76]ᵀ
//! ```
//!
//! and yields eq. 6, `θ₅/V₅ = (101.8·s + 173.5)/(s³ + 2.63·s² − 82.64·s − 307.3)`. The matrices
//! are stored as printed; at the boundary the plant maps `x = x₅`, `θ = −θ₅`, `V = −V₅` (see
//! [`crate::conventions`]), i.e. it integrates `A = T·A₅·T`, `B = −T·B₅` with
//! `T = diag(1, 1, −1, −1)`. `θ/V` keeps eq. 6's coefficients because `θ` and `V` both flip.
//!
//! # Inputs eq. 5 does not model
//! Eq. 5 gives no masses, so it cannot say how a body push `F`, a pitch torque `τ` or a friction
//! force act. *Assumption:* they enter through the input columns of the nonlinear model
//! linearized at upright ([`crate::nonlinear`]) for a [`RobotParams`] (Table 1 by default):
//! with the upright mass matrix `M = [[α, Mp·L], [Mp·L, β]]`, a generalized force `Q = (Qₓ, Q_θ)`
//! adds `M⁻¹·Q` to `(ẍ, θ̈)`, where `F` gives `Q = (F, F·L)`, `τ` gives `Q = (0, τ)`, and the
//! viscous friction gives `Q = (−b·ẋ, 0)`.

use crate::params::RobotParams;
use crate::{Plant, PlantInput};
use nalgebra::{Matrix4, Vector2, Vector4};

/// `A₅` exactly as printed in eq. 5 (the paper's coordinates).
pub const A5: [[f64; 4]; 4] = [
    [0.0, 1.0, 0.0, 0.0],
    [0.0, -2.63, 2.95, 0.0],
    [0.0, 0.0, 0.0, 1.0],
    [0.0, 30.47, 82.64, 0.0],
];

/// `B₅` exactly as printed in eq. 5 (the paper's coordinates).
pub const B5: [f64; 4] = [0.0, -3.09, 0.0, 101.76];

/// Eq. 5 in the project convention, plus the disturbance columns described in the module doc.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PaperLinearPlant {
    a: Matrix4<f64>,
    b: Vector4<f64>,
    /// `(ẍ, θ̈)` per newton of body push at the centre of mass
    per_body_force: Vector2<f64>,
    /// `(ẍ, θ̈)` per N·m of pitch torque
    per_pitch_torque: Vector2<f64>,
    /// `(ẍ, θ̈)` per newton of generalized force on `x` (friction)
    per_axle_force: Vector2<f64>,
    viscous_friction_n_s_per_m: f64,
}

impl Default for PaperLinearPlant {
    fn default() -> Self {
        PaperLinearPlant::new()
    }
}

impl PaperLinearPlant {
    /// Eq. 5 with disturbance columns from Table 1.
    pub fn new() -> PaperLinearPlant {
        PaperLinearPlant::with_disturbance_params(&RobotParams::table1())
    }

    /// Eq. 5 with disturbance columns from `robot` (which does not change `A` or `B`).
    pub fn with_disturbance_params(robot: &RobotParams) -> PaperLinearPlant {
        let t = Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, -1.0, -1.0));
        let a5 = Matrix4::from_fn(|i, j| A5[i][j]);
        let b5 = Vector4::from_column_slice(&B5);
        let mp_l = robot.pendulum_mass_kg * robot.pendulum_length_m;
        let (alpha, beta) = (robot.alpha(), robot.beta());
        let det = alpha * beta - mp_l * mp_l;
        // columns of M⁻¹ = [[β, −Mp·L], [−Mp·L, α]] / det
        let per_axle_force = Vector2::new(beta, -mp_l) / det;
        let per_pitch_torque = Vector2::new(-mp_l, alpha) / det;
        let per_body_force = per_axle_force + per_pitch_torque * robot.pendulum_length_m;
        PaperLinearPlant {
            a: t * a5 * t,
            b: -(t * b5),
            per_body_force,
            per_pitch_torque,
            per_axle_force,
            viscous_friction_n_s_per_m: 0.0,
        }
    }

    /// The same plant with a viscous friction force `−b·ẋ` on the axle, `b` in N·s/m.
    pub fn with_viscous_friction(mut self, b_n_s_per_m: f64) -> PaperLinearPlant {
        self.viscous_friction_n_s_per_m = b_n_s_per_m;
        self
    }

    /// `A` in the project convention (`T·A₅·T`), without friction.
    pub fn a(&self) -> Matrix4<f64> {
        self.a
    }

    /// `B` in the project convention (`−T·B₅`).
    pub fn b(&self) -> Vector4<f64> {
        self.b
    }

    /// `∂ṡ/∂F`: the state derivative per newton of body push (project convention).
    pub fn body_force_column(&self) -> Vector4<f64> {
        Vector4::new(0.0, self.per_body_force[0], 0.0, self.per_body_force[1])
    }

    /// `∂ṡ/∂τ`: the state derivative per N·m of pitch torque (project convention).
    pub fn pitch_torque_column(&self) -> Vector4<f64> {
        Vector4::new(0.0, self.per_pitch_torque[0], 0.0, self.per_pitch_torque[1])
    }
}

impl Plant for PaperLinearPlant {
    fn name(&self) -> &'static str {
        "paper-linear"
    }

    #[inline]
    fn derivative(&self, state: &Vector4<f64>, input: &PlantInput) -> Vector4<f64> {
        let friction_n = -self.viscous_friction_n_s_per_m * state[1];
        let extra = self.per_body_force * input.body_force_n
            + self.per_pitch_torque * input.pitch_torque_n_m
            + self.per_axle_force * friction_n;
        let mut d = self.a * state + self.b * input.voltage_v;
        d[1] += extra[0];
        d[3] += extra[1];
        d
    }
}

//! Linear-quadratic regulator — the paper's eq. 8–25.
//!
//! Full-state feedback `V = −K·(s − s_ref)` with `s = [x, ẋ, θ, θ̇]` and `s_ref = [x_ref, 0, 0, 0]`
//! (`x_ref = 0` unless [`Lqr::set_position_reference`] moves it), eq. 9 / eq. 24. `K` is either
//! given directly (`mode: gain`) or computed (`mode: weights`) as `K = R⁻¹BᵀP` from the
//! stabilising solution `P` of the CARE `AᵀP + PA − PBR⁻¹BᵀP + Q = 0` (eq. 23, 25) on the plant's
//! linear model, with `Q = diag(q_diagonal)`. With `discrete: true` the gain is instead the
//! discrete LQR gain `K = (R + B_dᵀPB_d)⁻¹B_dᵀPA_d` of the DARE on the ZOH discretisation at the
//! control period, which is the exact optimum for a sampled controller.
//!
//! Sign convention (see `plant_sim::conventions`): every `K` is written for the project's state
//! and voltage. Table 3's row `(0.10, 0.38, 15.0, 1.00)` read as a gain for eq. 5 becomes
//! `K = (−0.10, −0.38, 15.0, 1.00)` here (the position gains flip, because in eq. 5 the voltage
//! drives against `x`); read as diagonal weights it needs no change (`Q` is invariant under the
//! mapping). The paper does not say which reading it meant; both are supported.

use crate::registry::{BuildContext, ControllerSpec};
use crate::riccati::{self, RiccatiError};
use crate::{ControlOutput, Controller, saturate};
use nalgebra::{Complex, DMatrix, Matrix4, RowVector4};
use params::{ParamError, Validate};
use plant_sim::State;
use plant_sim::linearize::LinearModel;
use serde::Deserialize;

/// Where the LQR gain comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LqrMode {
    /// Use `gain` as `K` directly.
    Gain,
    /// Solve the Riccati equation for `Q = diag(q_diagonal)`, `R = r`.
    #[default]
    Weights,
}

/// LQR parameters.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LqrConfig {
    /// `gain` or `weights`.
    #[serde(default)]
    pub mode: LqrMode,
    /// `K` in the project convention, `[V/m, V·s/m, V/rad, V·s/rad]` (gain mode).
    #[serde(default)]
    pub gain: [f64; 4],
    /// Diagonal of the state weight `Q` for `[x, ẋ, θ, θ̇]` (weights mode).
    #[serde(default)]
    pub q_diagonal: [f64; 4],
    /// Input weight `R`, 1/V² (weights mode).
    #[serde(default = "default_r")]
    pub r: f64,
    /// Design the discrete-time LQR at the control period instead of the continuous one.
    #[serde(default)]
    pub discrete: bool,
}

fn default_r() -> f64 {
    1.0
}

impl LqrConfig {
    /// Table 3's row read as weights: `Q = diag(0.10, 0.38, 15, 1)`, `R = 1`.
    pub const PAPER_WEIGHTS: LqrConfig = LqrConfig {
        mode: LqrMode::Weights,
        gain: [0.0; 4],
        q_diagonal: [0.10, 0.38, 15.0, 1.00],
        r: 1.0,
        discrete: false,
    };
    /// Table 3's row read as the gain of eq. 5, mapped to the project convention.
    pub const PAPER_GAIN: LqrConfig = LqrConfig {
        mode: LqrMode::Gain,
        gain: [-0.10, -0.38, 15.0, 1.00],
        q_diagonal: [0.0; 4],
        r: 1.0,
        discrete: false,
    };

    /// `Q = diag(q_diagonal)`.
    pub fn q_matrix(&self) -> Matrix4<f64> {
        Matrix4::from_diagonal(&self.q_diagonal.into())
    }
}

impl Validate for LqrConfig {
    fn validate(&self) -> Result<(), ParamError> {
        for (i, g) in self.gain.iter().enumerate() {
            params::require_finite(&format!("gain[{i}]"), *g)?;
        }
        for (i, q) in self.q_diagonal.iter().enumerate() {
            params::require_non_negative(&format!("q_diagonal[{i}]"), *q)?;
        }
        params::require_positive("r", self.r)
    }
}

/// A solved LQR design in the project convention.
#[derive(Clone, Debug, PartialEq)]
pub struct LqrSolution {
    /// `K` with `V = −K·s`.
    pub k: [f64; 4],
    /// The Riccati solution.
    pub p: Matrix4<f64>,
    /// Frobenius norm of the Riccati residual at `P`.
    pub residual: f64,
    /// The residual relative to the size of the equation's terms.
    pub relative_residual: f64,
}

/// Continuous LQR on `model`: `K = R⁻¹BᵀP` with `P` from the CARE (eq. 25).
pub fn solve_gain(
    model: &LinearModel,
    q: &Matrix4<f64>,
    r: f64,
) -> Result<LqrSolution, RiccatiError> {
    let (a, b) = dynamic(model);
    let solution = riccati::solve_care(&a, &b, &dyn4(q), &DMatrix::from_element(1, 1, r))?;
    Ok(into_solution(solution))
}

/// Discrete LQR for a controller sampling every `period_s` with a zero-order hold.
pub fn solve_discrete_gain(
    model: &LinearModel,
    q: &Matrix4<f64>,
    r: f64,
    period_s: f64,
) -> Result<LqrSolution, RiccatiError> {
    let (a, b) = dynamic(model);
    let (ad, bd) = riccati::discretize_zoh(&a, &b, period_s);
    let solution = riccati::solve_dare(&ad, &bd, &dyn4(q), &DMatrix::from_element(1, 1, r))?;
    Ok(into_solution(solution))
}

/// Eigenvalues of the continuous closed loop `A − B·K`.
pub fn closed_loop_eigenvalues(model: &LinearModel, k: &[f64; 4]) -> Vec<Complex<f64>> {
    let closed = model.a - model.b * RowVector4::from_row_slice(k);
    closed.complex_eigenvalues().iter().copied().collect()
}

fn dynamic(model: &LinearModel) -> (DMatrix<f64>, DMatrix<f64>) {
    (
        DMatrix::from_column_slice(4, 4, model.a.as_slice()),
        DMatrix::from_column_slice(4, 1, model.b.as_slice()),
    )
}

fn dyn4(m: &Matrix4<f64>) -> DMatrix<f64> {
    DMatrix::from_column_slice(4, 4, m.as_slice())
}

fn into_solution(s: riccati::RiccatiSolution) -> LqrSolution {
    LqrSolution {
        k: [s.k[(0, 0)], s.k[(0, 1)], s.k[(0, 2)], s.k[(0, 3)]],
        p: Matrix4::from_column_slice(s.p.as_slice()),
        residual: s.residual,
        relative_residual: s.relative_residual,
    }
}

impl ControllerSpec for LqrConfig {
    const NAME: &'static str = "lqr";
    const TITLE: &'static str = "LQR";
    const SUMMARY: &'static str =
        "state feedback V = −K·x, K given or solved from Q, R (continuous or discrete Riccati)";

    fn build(&self, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>, ParamError> {
        let lqr = Lqr::new(self, ctx.model, ctx.control_period_s, ctx.voltage_limit_v)?;
        Ok(Box::new(lqr))
    }
}

/// The LQR controller: `V = −K·(s − s_ref)`.
#[derive(Clone, Debug)]
pub struct Lqr {
    gain: RowVector4<f64>,
    voltage_limit_v: f64,
    position_reference_m: f64,
}

impl Lqr {
    /// Builds the controller; in weights mode solves for `K` on `model` (the DARE at
    /// `control_period_s` when `config.discrete`). Errors name the offending key.
    pub fn new(
        config: &LqrConfig,
        model: &LinearModel,
        control_period_s: f64,
        voltage_limit_v: f64,
    ) -> Result<Lqr, ParamError> {
        config.validate()?;
        params::require_non_negative("voltage_limit_v", voltage_limit_v)?;
        let gain = match config.mode {
            LqrMode::Gain => config.gain,
            LqrMode::Weights => {
                let q = config.q_matrix();
                let solved = if config.discrete {
                    params::require_positive("control_period_s", control_period_s)?;
                    solve_discrete_gain(model, &q, config.r, control_period_s)
                } else {
                    solve_gain(model, &q, config.r)
                };
                solved
                    .map_err(|e| {
                        ParamError::new("q_diagonal", format!("no LQR gain for these weights: {e}"))
                    })?
                    .k
            }
        };
        Ok(Lqr::from_gain(gain, voltage_limit_v))
    }

    /// A controller with a fixed gain `K`.
    pub fn from_gain(gain: [f64; 4], voltage_limit_v: f64) -> Lqr {
        Lqr {
            gain: RowVector4::from_row_slice(&gain),
            voltage_limit_v,
            position_reference_m: 0.0,
        }
    }

    /// The gain in use, `[K_x, K_ẋ, K_θ, K_θ̇]`.
    pub fn gain(&self) -> [f64; 4] {
        [self.gain[0], self.gain[1], self.gain[2], self.gain[3]]
    }

    /// Position to regulate to, metres (0 by default).
    pub fn set_position_reference(&mut self, position_m: f64) {
        self.position_reference_m = position_m;
    }
}

impl Controller for Lqr {
    fn name(&self) -> &'static str {
        "lqr"
    }

    fn update(&mut self, state: &State, _period_s: f64) -> ControlOutput {
        let mut error = state.to_vector();
        error[0] -= self.position_reference_m;
        saturate(-(self.gain * error)[0], self.voltage_limit_v)
    }

    fn reset(&mut self) {}
}

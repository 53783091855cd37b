//! Linear model predictive control with the voltage limit as a hard constraint.
//!
//! Each control period the controller plans the next `horizon` inputs on the LQR's design model
//! (the plant linearised at upright), discretised with a zero-order hold at
//! `prediction_step_s`, minimising
//!
//! `J = Σₖ₌₀ᴺ⁻¹ (xₖᵀ Q xₖ + uₖᵀ R uₖ) + x_Nᵀ P x_N` subject to `|uₖ| ≤ voltage_limit_v`,
//!
//! with `P` the solution of the discrete Riccati equation (DARE) for the same `Q`, `R`: beyond
//! the horizon the cost is the unconstrained LQR's, so a short horizon still plans for the
//! whole future. It applies the first input and plans again at the next period (receding
//! horizon).
//!
//! # How it is solved
//! The states are eliminated (the condensed form), leaving a dense QP in the `N` inputs:
//! `min ½ Uᵀ H U + (F x₀)ᵀ U` with box constraints. Its unconstrained minimiser is linear in the
//! state, `U* = −G x₀` with `G = H⁻¹F` computed once; when every input of `U*` is within the
//! limit it *is* the constrained optimum, and the controller applies it without a solver — it
//! then equals the discrete LQR law `−K_d x₀` exactly (the terminal cost makes the two the same
//! problem). Only when the plan would saturate does it solve the QP, with
//! [Clarabel](https://github.com/oxfordcontrol/Clarabel.rs), whose problem data (factorisation
//! pattern included) is set up once and only the linear term is updated each period.
//!
//! Why Clarabel: it is pure Rust, so building balancebot still needs nothing but cargo (OSQP,
//! the usual choice for embedded MPC, builds its C sources with CMake), and it is maintained by
//! the group that also maintains OSQP. An interior-point method cannot be warm-started, which
//! OSQP could; the measurements in BENCHMARKS.md ("MPC solve time") show the solve well within
//! the 1 kHz budget without it.
//!
//! # When the solver does not deliver
//! If the QP is not solved (an error, no convergence within `solver_max_iterations`, or a set
//! `solver_time_limit_s` exceeded), the period falls back to the LQR law `−K_d x₀` clipped to
//! the limit, and counts it; the count is in the controller's diagnostics (`mpc_fallbacks` on
//! `controller/status`).

use crate::lqr::{self, LqrSolution};
use crate::registry::{BuildContext, ControllerSpec};
use crate::riccati;
use crate::{ControlOutput, Controller, Diagnostics, saturate};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector, Matrix4, RowVector4};
use params::{ParamError, Validate};
use plant_sim::State;
use plant_sim::linearize::LinearModel;
use serde::Deserialize;
use std::time::Instant;

/// MPC parameters.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcConfig {
    /// Prediction horizon N, steps.
    pub horizon: usize,
    /// Step of the prediction model, s (a multiple of the control period is usual; the plan's
    /// first input is applied for one control period, then the plan is made again).
    pub prediction_step_s: f64,
    /// Diagonal of the state weight `Q` for `[x, ẋ, θ, θ̇]`.
    pub q_diagonal: [f64; 4],
    /// Input weight `R`, 1/V².
    pub r: f64,
    /// Longest a QP solve may take before the period falls back to the LQR law, s; 0 (the
    /// default) = no time limit. A time limit makes the output depend on the machine's speed,
    /// so simulations (in-process and lockstep, which must repeat bit for bit) leave it at 0
    /// and rely on `solver_max_iterations`; a robot's realtime loop sets one below its period.
    #[serde(default)]
    pub solver_time_limit_s: f64,
    /// Most interior-point iterations per solve.
    #[serde(default = "default_max_iterations")]
    pub solver_max_iterations: u32,
}

fn default_max_iterations() -> u32 {
    50
}

/// The longest horizon accepted: the dense QP grows as N².
pub const MAX_HORIZON: usize = 200;

impl Validate for MpcConfig {
    fn validate(&self) -> Result<(), ParamError> {
        if !(1..=MAX_HORIZON).contains(&self.horizon) {
            return Err(ParamError::new(
                "horizon",
                format!(
                    "must be between 1 and {MAX_HORIZON} steps (got {})",
                    self.horizon
                ),
            ));
        }
        params::require_positive("prediction_step_s", self.prediction_step_s)?;
        for (i, q) in self.q_diagonal.iter().enumerate() {
            params::require_non_negative(&format!("q_diagonal[{i}]"), *q)?;
        }
        params::require_positive("r", self.r)?;
        params::require_non_negative("solver_time_limit_s", self.solver_time_limit_s)?;
        if self.solver_max_iterations == 0 {
            return Err(ParamError::new(
                "solver_max_iterations",
                "must be at least 1",
            ));
        }
        Ok(())
    }
}

impl ControllerSpec for MpcConfig {
    const NAME: &'static str = "mpc";
    const TITLE: &'static str = "MPC";
    const SUMMARY: &'static str = "linear MPC on the design model: DARE terminal cost, |V| ≤ limit as a hard constraint (Clarabel), LQR fallback";

    fn build(&self, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>, ParamError> {
        Ok(Box::new(Mpc::new(self, ctx.model, ctx.voltage_limit_v)?))
    }
}

/// The condensed QP of one configuration: everything but the current state.
struct Condensed {
    /// `H` (N×N), the Hessian of `½UᵀHU`.
    hessian: DMatrix<f64>,
    /// `F` (N×4): the linear term is `F·x₀`.
    linear: DMatrix<f64>,
    /// `G = H⁻¹F` (N×4): the unconstrained plan is `−G·x₀`.
    unconstrained: DMatrix<f64>,
}

fn condense(
    ad: &DMatrix<f64>,
    bd: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: f64,
    terminal: &DMatrix<f64>,
    horizon: usize,
) -> Option<Condensed> {
    let n = ad.nrows();
    // x_{k+1} = Sx[k] x0 + Σ_{j≤k} Su[k][j] u_j, k = 0..N-1 (for x_1..x_N)
    let mut sx = DMatrix::<f64>::zeros(n * horizon, n);
    let mut su = DMatrix::<f64>::zeros(n * horizon, horizon);
    let mut power = DMatrix::<f64>::identity(n, n);
    let mut impulse = Vec::with_capacity(horizon); // A^k B
    for k in 0..horizon {
        impulse.push(&power * bd);
        power = ad * &power;
        sx.view_mut((n * k, 0), (n, n)).copy_from(&power);
    }
    for k in 0..horizon {
        for j in 0..=k {
            su.view_mut((n * k, j), (n, 1)).copy_from(&impulse[k - j]);
        }
    }
    let mut weights = DMatrix::<f64>::zeros(n * horizon, n * horizon);
    for k in 0..horizon {
        let w = if k + 1 == horizon { terminal } else { q };
        weights.view_mut((n * k, n * k), (n, n)).copy_from(w);
    }
    let su_t_w = su.transpose() * &weights;
    let hessian = 2.0 * (&su_t_w * &su + DMatrix::<f64>::identity(horizon, horizon) * r);
    let linear = 2.0 * (&su_t_w * &sx);
    let unconstrained = hessian.clone().cholesky()?.solve(&linear);
    Some(Condensed {
        hessian,
        linear,
        unconstrained,
    })
}

/// Counters of the QP path, for the diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MpcStats {
    /// Periods whose unconstrained plan was within the limit (no solve).
    pub unconstrained: u64,
    /// Periods that solved the QP.
    pub solves: u64,
    /// Periods that fell back to the LQR law (solver failed or too slow).
    pub fallbacks: u64,
    /// Duration of the last QP solve, s.
    pub last_solve_s: f64,
    /// Interior-point iterations of the last solve.
    pub last_iterations: u32,
}

/// The MPC controller.
pub struct Mpc {
    config: MpcConfig,
    voltage_limit_v: f64,
    condensed: Condensed,
    /// `K_d` of the DARE at the prediction step: the law when the limit is not reached, and
    /// the fallback.
    lqr_gain: RowVector4<f64>,
    /// The QP, set up once; `None` without a voltage limit (nothing to constrain).
    solver: Option<DefaultSolver<f64>>,
    /// `F·x₀` of the current period.
    q_vector: Vec<f64>,
    stats: MpcStats,
    last_constrained: bool,
}

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc")
            .field("config", &self.config)
            .field("voltage_limit_v", &self.voltage_limit_v)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl Mpc {
    /// Designs the controller on `model` for output limit `voltage_limit_v` (0 = none: it is
    /// then the discrete LQR).
    pub fn new(
        config: &MpcConfig,
        model: &LinearModel,
        voltage_limit_v: f64,
    ) -> Result<Mpc, ParamError> {
        config.validate()?;
        params::require_non_negative("voltage_limit_v", voltage_limit_v)?;
        let q = Matrix4::from_diagonal(&config.q_diagonal.into());
        let design: LqrSolution =
            lqr::solve_discrete_gain(model, &q, config.r, config.prediction_step_s).map_err(
                |e| ParamError::new("q_diagonal", format!("no terminal cost (DARE): {e}")),
            )?;
        let a = DMatrix::from_column_slice(4, 4, model.a.as_slice());
        let b = DMatrix::from_column_slice(4, 1, model.b.as_slice());
        let (ad, bd) = riccati::discretize_zoh(&a, &b, config.prediction_step_s);
        let terminal = DMatrix::from_column_slice(4, 4, design.p.as_slice());
        let q = DMatrix::from_column_slice(4, 4, q.as_slice());
        let condensed = condense(&ad, &bd, &q, config.r, &terminal, config.horizon).ok_or_else(|| {
            ParamError::new(
                "horizon",
                format!(
                    "the condensed QP is numerically singular over {} s (horizon × prediction_step_s): the unstable pole grows too much over it; shorten the horizon",
                    config.horizon as f64 * config.prediction_step_s
                ),
            )
        })?;
        let solver = if voltage_limit_v > 0.0 {
            Some(qp_solver(&condensed.hessian, config, voltage_limit_v)?)
        } else {
            None
        };
        Ok(Mpc {
            config: *config,
            voltage_limit_v,
            lqr_gain: RowVector4::from_row_slice(&design.k),
            condensed,
            solver,
            q_vector: vec![0.0; config.horizon],
            stats: MpcStats::default(),
            last_constrained: false,
        })
    }

    /// `K_d`: the law when the limit is not reached, and the fallback.
    pub fn lqr_gain(&self) -> [f64; 4] {
        [
            self.lqr_gain[0],
            self.lqr_gain[1],
            self.lqr_gain[2],
            self.lqr_gain[3],
        ]
    }

    pub fn stats(&self) -> MpcStats {
        self.stats
    }

    /// The QP of `state` as `(H, f)`: minimise `½UᵀHU + fᵀU` subject to `|Uₖ| ≤ limit`
    /// (for checks and benchmarks that solve it another way).
    pub fn qp(&self, state: &State) -> (DMatrix<f64>, DVector<f64>) {
        (
            self.condensed.hessian.clone(),
            &self.condensed.linear * state_vector(state),
        )
    }

    /// The unconstrained plan `U* = −G·x₀` for `state`.
    pub fn unconstrained_plan(&self, state: &State) -> DVector<f64> {
        -(&self.condensed.unconstrained * state_vector(state))
    }

    /// The input of this period: the unconstrained optimum when the whole plan is within the
    /// limit, else the QP's first input (or the clipped LQR law when the QP is not solved).
    fn first_input(&mut self, state: &State) -> f64 {
        let x = state_vector(state);
        let plan = -(&self.condensed.unconstrained * &x);
        let limit = self.voltage_limit_v;
        let within = limit <= 0.0 || plan.iter().all(|u| u.abs() <= limit);
        self.last_constrained = !within;
        if within {
            self.stats.unconstrained += 1;
            return plan[0];
        }
        let k = &self.lqr_gain;
        let fallback = -(k[0] * state.position_m
            + k[1] * state.velocity_m_s
            + k[2] * state.tilt_rad
            + k[3] * state.tilt_rate_rad_s);
        let Some(solver) = self.solver.as_mut() else {
            return fallback;
        };
        let linear = &self.condensed.linear * &x;
        self.q_vector.copy_from_slice(linear.as_slice());
        let started = Instant::now();
        let solved = solver.update_q(&self.q_vector).is_ok() && {
            solver.solve();
            matches!(
                solver.solution.status,
                SolverStatus::Solved | SolverStatus::AlmostSolved
            )
        };
        self.stats.last_solve_s = started.elapsed().as_secs_f64();
        self.stats.last_iterations = solver.solution.iterations;
        let limit_s = self.config.solver_time_limit_s;
        let in_time = limit_s == 0.0 || self.stats.last_solve_s <= limit_s;
        match solver.solution.x.first() {
            Some(&u) if solved && in_time && u.is_finite() => {
                self.stats.solves += 1;
                u
            }
            _ => {
                self.stats.fallbacks += 1;
                fallback
            }
        }
    }
}

fn state_vector(state: &State) -> DVector<f64> {
    DVector::from_column_slice(&[
        state.position_m,
        state.velocity_m_s,
        state.tilt_rad,
        state.tilt_rate_rad_s,
    ])
}

/// Clarabel set up for `min ½UᵀHU + qᵀU, −limit ≤ U ≤ limit` (q updated per period).
fn qp_solver(
    hessian: &DMatrix<f64>,
    config: &MpcConfig,
    limit_v: f64,
) -> Result<DefaultSolver<f64>, ParamError> {
    let n = hessian.nrows();
    // Clarabel takes P's upper triangle, column by column
    let mut col_ptr = vec![0usize];
    let mut row_index = Vec::new();
    let mut values = Vec::new();
    for j in 0..n {
        for i in 0..=j {
            row_index.push(i);
            values.push(hessian[(i, j)]);
        }
        col_ptr.push(row_index.len());
    }
    let p = CscMatrix::new(n, n, col_ptr, row_index, values);
    // [I; −I] U + s = [limit; limit], s ≥ 0
    let mut col_ptr = vec![0usize];
    let mut row_index = Vec::new();
    let mut values = Vec::new();
    for j in 0..n {
        row_index.extend([j, n + j]);
        values.extend([1.0, -1.0]);
        col_ptr.push(row_index.len());
    }
    let a = CscMatrix::new(2 * n, n, col_ptr, row_index, values);
    let b = vec![limit_v; 2 * n];
    let cones: [SupportedConeT<f64>; 1] = [NonnegativeConeT(2 * n)];
    let settings = DefaultSettings {
        verbose: false,
        max_iter: config.solver_max_iterations,
        time_limit: if config.solver_time_limit_s > 0.0 {
            config.solver_time_limit_s
        } else {
            f64::INFINITY
        },
        // a voltage to 1e-7 V is more than a motor driver resolves: looser than the defaults
        // (1e-8), fewer iterations
        tol_gap_abs: 1e-7,
        tol_gap_rel: 1e-7,
        tol_feas: 1e-7,
        iterative_refinement_enable: false,
        equilibrate_enable: false,
        // so that the linear term can be updated in place every period
        presolve_enable: false,
        input_sparse_dropzeros: false,
        ..DefaultSettings::default()
    };
    DefaultSolver::new(&p, &vec![0.0; n], &a, &b, &cones, settings)
        .map_err(|e| ParamError::new("horizon", format!("setting up the QP solver: {e}")))
}

impl Controller for Mpc {
    fn name(&self) -> &'static str {
        MpcConfig::NAME
    }

    fn update(&mut self, state: &State, _period_s: f64) -> ControlOutput {
        let u = self.first_input(state);
        let mut output = saturate(u, self.voltage_limit_v);
        // the planned input is within the limit by construction; `saturated` says the limit
        // shaped the plan
        output.saturated |= self.last_constrained;
        output
    }

    fn reset(&mut self) {
        self.last_constrained = false;
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics {
            values: vec![
                ("mpc_unconstrained", self.stats.unconstrained as f64),
                ("mpc_solves", self.stats.solves as f64),
                ("mpc_fallbacks", self.stats.fallbacks as f64),
                ("mpc_last_solve_s", self.stats.last_solve_s),
                ("mpc_last_iterations", f64::from(self.stats.last_iterations)),
            ],
            ..Diagnostics::default()
        }
    }
}

//! Each controller's law around upright as a linear system from the plant state to the voltage,
//! in continuous time (for the loop transfer function) and as the code runs it, sampled at the
//! control period (for the exact delay margin of the sampled loop).
//!
//! - **PD, LQR, SMC**: linear laws, written from their equations (`pd.rs`, `lqr.rs`, `smc.rs`)
//!   in the regime where no limit acts: no saturation, the SMC inside its boundary layer
//!   (`S/(|S| + δ) ≈ S/δ`), no clamp of the tilt reference or of `∫e`. PD without `ki` and LQR
//!   are static gains; PD with `ki` has its integrator, SMC its voltage and `∫e` states.
//! - **FLC**: its *local slope around zero*, not a linearisation: the rule surface's partial
//!   slopes along each input at zero (min-implication makes the surface non-differentiable in
//!   most other directions there), measured on the controller as built (its lookup table, when
//!   it uses one, is linear within the cell at zero).
//! - **MPC**: its unconstrained law, which is the discrete LQR at its prediction step (the
//!   terminal cost makes the two one problem, `mpc.rs`); it applies whenever the plan stays
//!   within the voltage limit.
//! - **Any other registered controller**: its static gain probed by central differences, when
//!   it is memoryless (the same state gives the same voltage whatever came before); one with
//!   internal state is refused.

use crate::margins::lti::LoopSystem;
use controller::config::ControllerConfig;
use controller::flc::FlcConfig;
use controller::lqr::{Lqr, LqrConfig};
use controller::mpc::{Mpc, MpcConfig};
use controller::pd::PdConfig;
use controller::smc::SmcConfig;
use controller::{Controller, Strategy};
use nalgebra::{DMatrix, DVector, RowDVector, RowVector4, Vector4};
use plant_sim::State;
use plant_sim::linearize::LinearModel;
use serde::Serialize;

/// `ż = a·z + b·s`, `u = c·z + d·s` (continuous), or `z' = a·z + b·s`, `u = c·z + d·s` per
/// period (sampled), with `s = [x, ẋ, θ, θ̇]` and `u` the voltage.
#[derive(Clone, Debug, PartialEq)]
pub struct StateSpaceLaw {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: RowVector4<f64>,
}

impl StateSpaceLaw {
    /// `u = −k·s`.
    pub fn static_gain(k: &[f64; 4]) -> StateSpaceLaw {
        StateSpaceLaw {
            a: DMatrix::zeros(0, 0),
            b: DMatrix::zeros(0, 4),
            c: DMatrix::zeros(1, 0),
            d: -RowVector4::from_row_slice(k),
        }
    }

    /// Number of controller states.
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// `K` of `u = −K·s` for a static law.
    pub fn static_k(&self) -> Option<[f64; 4]> {
        (self.order() == 0).then(|| [-self.d[0], -self.d[1], -self.d[2], -self.d[3]])
    }

    /// A linear map `(z, s) ↦ (next, u)` written as a function, as matrices (exact: each
    /// column is the map of a unit vector).
    fn from_map(
        order: usize,
        map: impl Fn(&DVector<f64>, &Vector4<f64>) -> (DVector<f64>, f64),
    ) -> StateSpaceLaw {
        let mut a = DMatrix::zeros(order, order);
        let mut c = DMatrix::zeros(1, order);
        for j in 0..order {
            let mut z = DVector::zeros(order);
            z[j] = 1.0;
            let (next, u) = map(&z, &Vector4::zeros());
            a.set_column(j, &next);
            c[(0, j)] = u;
        }
        let mut b = DMatrix::zeros(order, 4);
        let mut d = RowVector4::zeros();
        for j in 0..4 {
            let mut s = Vector4::zeros();
            s[j] = 1.0;
            let (next, u) = map(&DVector::zeros(order), &s);
            b.set_column(j, &next);
            d[j] = u;
        }
        StateSpaceLaw { a, b, c, d }
    }
}

/// How a controller's linear law was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Basis {
    /// The law itself, where no limit acts.
    LinearLaw,
    /// The fuzzy surface's local slope around zero.
    LocalSlope,
    /// The MPC's unconstrained law (the discrete LQR at its prediction step).
    Unconstrained,
    /// A memoryless law's gain, probed by central differences.
    Probed,
}

impl Basis {
    /// One sentence for reports.
    pub fn describe(self) -> &'static str {
        match self {
            Basis::LinearLaw => "its linear law (no limit acting)",
            Basis::LocalSlope => {
                "its local slope around zero (the rule surface's partial slopes at zero; a local reading, not a linearisation)"
            }
            Basis::Unconstrained => {
                "its unconstrained law, the discrete LQR at its prediction step (what it applies while the plan is within the limit)"
            }
            Basis::Probed => "its static gain, probed by central differences",
        }
    }
}

/// A controller's law around upright.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearLaw {
    pub strategy: Strategy,
    pub basis: Basis,
    pub continuous: StateSpaceLaw,
    /// As the code runs it at `period_s`.
    pub sampled: StateSpaceLaw,
    pub period_s: f64,
}

/// The law of `strategy` as configured, designed on `model`.
pub fn linear_law(
    config: &ControllerConfig,
    strategy: Strategy,
    model: &LinearModel,
) -> Result<LinearLaw, String> {
    let period_s = config.control_period_s;
    let fail = |e: params::ParamError| format!("controller.{strategy}: {e}");
    let law = |basis, continuous: StateSpaceLaw, sampled: StateSpaceLaw| LinearLaw {
        strategy,
        basis,
        continuous,
        sampled,
        period_s,
    };
    if strategy == Strategy::PD {
        let (continuous, sampled) = pd_law(config.builtin::<PdConfig>(), period_s);
        return Ok(law(Basis::LinearLaw, continuous, sampled));
    }
    if strategy == Strategy::LQR {
        let lqr = Lqr::new(
            config.builtin::<LqrConfig>(),
            model,
            period_s,
            config.voltage_limit_v,
        )
        .map_err(fail)?;
        let k = StateSpaceLaw::static_gain(&lqr.gain());
        return Ok(law(Basis::LinearLaw, k.clone(), k));
    }
    if strategy == Strategy::SMC {
        let (continuous, sampled) = smc_law(config.builtin::<SmcConfig>(), model, period_s);
        return Ok(law(Basis::LinearLaw, continuous, sampled));
    }
    if strategy == Strategy::MPC {
        let mpc =
            Mpc::new(config.builtin::<MpcConfig>(), model, config.voltage_limit_v).map_err(fail)?;
        let k = StateSpaceLaw::static_gain(&mpc.lqr_gain());
        return Ok(law(Basis::Unconstrained, k.clone(), k));
    }
    let mut controller = config.build(strategy, model).map_err(fail)?;
    if strategy == Strategy::FLC {
        // steps far inside the lookup cell at zero, in normalised units
        let flc = config.builtin::<FlcConfig>();
        let h = 1e-6;
        let pl = flc.position_loop;
        let steps = [
            h / (flc.error_scale_per_rad * pl.kp_rad_per_m.abs().max(1e-3)),
            h / (flc.error_scale_per_rad * pl.kd_rad_s_per_m.abs().max(1e-3)),
            h / flc.error_scale_per_rad,
            h / flc.error_rate_scale_per_rad_s,
        ];
        let k = probe(controller.as_mut(), steps)?;
        let k = StateSpaceLaw::static_gain(&k);
        return Ok(law(Basis::LocalSlope, k.clone(), k));
    }
    let k = probe(controller.as_mut(), [1e-6; 4]).map_err(|e| format!("{strategy}: {e}"))?;
    let k = StateSpaceLaw::static_gain(&k);
    Ok(law(Basis::Probed, k.clone(), k))
}

fn state(s: &Vector4<f64>) -> State {
    State::from_vector(s)
}

/// `K` of a memoryless `u = −K·s` around zero, by central differences with these steps.
fn probe(controller: &mut dyn Controller, steps: [f64; 4]) -> Result<[f64; 4], String> {
    let mut at = |s: &Vector4<f64>| {
        controller.reset();
        controller.update(&state(s), 1.0).voltage_v
    };
    let mut k = [0.0; 4];
    for (j, h) in steps.iter().enumerate() {
        let mut up = Vector4::zeros();
        up[j] = *h;
        k[j] = -(at(&up) - at(&-up)) / (2.0 * h);
    }
    // memoryless: the same state after another gives the same voltage
    let probe_state = Vector4::new(steps[0], -steps[1], steps[2], -steps[3]);
    let fresh = at(&probe_state);
    let after = controller.update(&state(&(probe_state * 3.0)), 1.0);
    let again = controller.update(&state(&probe_state), 1.0).voltage_v;
    let _ = after;
    if (fresh - again).abs() > 1e-12 * fresh.abs().max(1e-12) || !k.iter().all(|v| v.is_finite()) {
        return Err(
            "has internal state (its voltage depends on earlier states): only memoryless laws can be probed"
                .into(),
        );
    }
    Ok(k)
}

/// The error `e = θ_ref − θ = c_e·s` with the position loop's `θ_ref = −(kp·x + kd·ẋ)`.
fn error_row(kp_rad_per_m: f64, kd_rad_s_per_m: f64) -> RowVector4<f64> {
    RowVector4::new(-kp_rad_per_m, -kd_rad_s_per_m, -1.0, 0.0)
}

/// PD (`pd.rs`): `u = kp·e − kd·θ̇ + ki·∫e`; sampled, `∫e` is updated before it is used.
fn pd_law(c: &PdConfig, period_s: f64) -> (StateSpaceLaw, StateSpaceLaw) {
    let ce = error_row(c.position_loop.kp_rad_per_m, c.position_loop.kd_rad_s_per_m);
    let pd = ce * c.kp + RowVector4::new(0.0, 0.0, 0.0, -c.kd);
    if c.ki == 0.0 {
        let law = StateSpaceLaw {
            d: pd,
            ..StateSpaceLaw::static_gain(&[0.0; 4])
        };
        return (law.clone(), law);
    }
    let continuous = StateSpaceLaw::from_map(1, |z, s| {
        let e = (ce * s)[0];
        (DVector::from_element(1, e), (pd * s)[0] + c.ki * z[0])
    });
    let sampled = StateSpaceLaw::from_map(1, |z, s| {
        let integral = z[0] + period_s * (ce * s)[0];
        (
            DVector::from_element(1, integral),
            (pd * s)[0] + c.ki * integral,
        )
    });
    (continuous, sampled)
}

/// SMC (`smc.rs`) inside its boundary layer: states `z = [V, ∫e]`, output `V`.
fn smc_law(c: &SmcConfig, model: &LinearModel, period_s: f64) -> (StateSpaceLaw, StateSpaceLaw) {
    let ce = error_row(c.position_loop.kp_rad_per_m, c.position_loop.kd_rad_s_per_m);
    let a4 = model.a.row(3).into_owned();
    let b4 = model.b[3];
    let k1_b4 = c.k1 * b4;
    // V̇ for the voltage V, the integral ξ and the state s
    let rate = move |v: f64, integral: f64, s: &Vector4<f64>| {
        let e = (ce * s)[0];
        let e_dot = -s[3];
        let e_ddot = -((a4 * s)[0] + b4 * v);
        let s_dot = model.a * s + model.b * v;
        let e_dddot_free = -(a4 * s_dot)[0];
        let surface = c.k1 * e_ddot + c.k2 * e_dot + c.k3 * e + c.k4 * integral;
        let equivalent = (c.k1 * e_dddot_free + c.k2 * e_ddot + c.k3 * e_dot + c.k4 * e) / k1_b4;
        let reaching = c.reaching_rate_per_s * surface / k1_b4;
        let switching = k1_b4.signum() * c.switching_gain * surface / c.boundary_layer;
        equivalent + reaching + switching
    };
    let continuous = StateSpaceLaw::from_map(2, |z, s| {
        let next = DVector::from_column_slice(&[rate(z[0], z[1], s), (ce * s)[0]]);
        (next, z[0])
    });
    let sampled = StateSpaceLaw::from_map(2, |z, s| {
        let integral = z[1] + period_s * (ce * s)[0];
        let v = z[0] + period_s * rate(z[0], integral, s);
        (DVector::from_column_slice(&[v, integral]), v)
    });
    (continuous, sampled)
}

impl LinearLaw {
    /// The loop broken at the plant input, continuous time: `L = −(voltage out)/(voltage in)`
    /// through plant and controller, states `[plant s, controller z]`.
    pub fn loop_system(&self, model: &LinearModel) -> LoopSystem {
        let law = &self.continuous;
        let nz = law.order();
        let n = 4 + nz;
        let mut a = DMatrix::zeros(n, n);
        for i in 0..4 {
            for j in 0..4 {
                a[(i, j)] = model.a[(i, j)];
            }
        }
        a.view_mut((4, 0), (nz, 4)).copy_from(&law.b);
        a.view_mut((4, 4), (nz, nz)).copy_from(&law.a);
        let mut b = DVector::zeros(n);
        for i in 0..4 {
            b[i] = model.b[i];
        }
        let mut c = RowDVector::zeros(n);
        for j in 0..4 {
            c[j] = -law.d[j];
        }
        for j in 0..nz {
            c[4 + j] = -law.c[(0, j)];
        }
        LoopSystem { a, b, c }
    }

    /// The sampled closed loop with `delay_periods` control periods between command and
    /// motor (the plant held over each period, as `plant_sim.input_delay_s` does): the matrix
    /// of `[s, z, u₋₁ … u₋ₙ]ₖ₊₁ = M·[…]ₖ`.
    pub fn sampled_closed_loop(&self, model: &LinearModel, delay_periods: usize) -> DMatrix<f64> {
        let a = DMatrix::from_column_slice(4, 4, model.a.as_slice());
        let b = DMatrix::from_column_slice(4, 1, model.b.as_slice());
        let (phi, gamma) = controller::riccati::discretize_zoh(&a, &b, self.period_s);
        let law = &self.sampled;
        let nz = law.order();
        let n = 4 + nz + delay_periods;
        // u = [d, c, 0…]·X
        let mut u = RowDVector::zeros(n);
        for j in 0..4 {
            u[j] = law.d[j];
        }
        for j in 0..nz {
            u[4 + j] = law.c[(0, j)];
        }
        let mut m = DMatrix::zeros(n, n);
        m.view_mut((0, 0), (4, 4)).copy_from(&phi);
        if delay_periods == 0 {
            let gu = &gamma * &u;
            for i in 0..4 {
                for j in 0..n {
                    m[(i, j)] += gu[(i, j)];
                }
            }
        } else {
            m.view_mut((0, n - 1), (4, 1)).copy_from(&gamma);
        }
        m.view_mut((4, 0), (nz, 4)).copy_from(&law.b);
        m.view_mut((4, 4), (nz, nz)).copy_from(&law.a);
        if delay_periods > 0 {
            m.row_mut(4 + nz).copy_from(&u);
            for i in 1..delay_periods {
                m[(4 + nz + i, 4 + nz + i - 1)] = 1.0;
            }
        }
        m
    }

    /// The spectral radius of [`Self::sampled_closed_loop`].
    pub fn sampled_spectral_radius(&self, model: &LinearModel, delay_periods: usize) -> f64 {
        crate::margins::lti::eigenvalues(&self.sampled_closed_loop(model, delay_periods))
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max)
    }

    /// The largest whole number of control periods of input delay for which the sampled loop
    /// is stable, scanning up from 0 (`None`: unstable without delay; `Some(limit)`: stable up
    /// to `limit`, the end of the scan).
    pub fn sampled_delay_margin_periods(&self, model: &LinearModel, limit: usize) -> Option<usize> {
        let mut stable_up_to = None;
        for periods in 0..=limit {
            if self.sampled_spectral_radius(model, periods) < 1.0 {
                stable_up_to = Some(periods);
            } else {
                break;
            }
        }
        stable_up_to
    }
}

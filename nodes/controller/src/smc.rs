//! Sliding-mode tilt controller — the paper's eq. 26–29, made applicable by a dynamic extension.
//!
//! Sliding surface (eq. 26), with the tilt error `e = θ_ref − θ`:
//! `S = K1·ë + K2·ė + K3·e + K4·∫e dt`.
//!
//! **Why a dynamic extension.** `θ` has relative degree 2 from the voltage (`θ̈ = A₄·s + B₄·V`,
//! `A₄` the fourth row of `A`), so `ë = −(A₄·s + B₄·V)` contains `V` itself: `S` has relative
//! degree 0 and the reaching condition on `Ṡ` (eq. 27–29) cannot be imposed through `V`. We
//! therefore make `V` a controller state and apply eq. 28–29 to its rate `V̇`:
//!
//! - `ë` is computed from the linear model: `ë = −(A₄·s + B₄·V)` (there is no θ̈ measurement);
//! - `Ṡ = K1·e⃛ + K2·ë + K3·ė + K4·e` with `e⃛ = −(A₄·ṡ + B₄·V̇)` and `ṡ = A·s + B·V`;
//! - `V̇ = V̇_C + V̇_D` (eq. 28): the equivalent control `V̇_C` makes `Ṡ = 0` on the model (eq. 27),
//!   `V̇_C = (−K1·A₄·ṡ + K2·ë + K3·ė + K4·e) / (K1·B₄)`; the boundary-layer switching term (eq. 29)
//!   `V̇_D = sgn(K1·B₄)·K_D·S/(|S| + δ)` gives `Ṡ = −|K1·B₄|·K_D·S/(|S| + δ)`, a reaching law that
//!   drives `S` to zero;
//! - optionally (`reaching_rate_per_s` = `k > 0`), `V̇_C` also carries a proportional reaching
//!   term `k·S/(K1·B₄)`, which adds `−k·S` to `Ṡ`: the constant-plus-proportional reaching law
//!   `Ṡ = −k·S − ε·sat(S)` of Gao and Hung (1993). Eq. 28 leaves `U_C = F(x, r, e)` open; this
//!   term matters when `δ` is as small as Table 3's 0.02, which caps `K_D` (below) so low that
//!   the switching term alone needs seconds to bring a disturbed `S` back to the surface;
//! - `V` is integrated (forward Euler at the control period) and is the output.
//!
//! The voltage is continuous (no chattering), and once on the surface the error obeys
//! `K1·ë + K2·ė + K3·e + K4·∫e = 0`, Hurwitz for positive `K1..K4` with `K2·K3 > K1·K4` (Table 3:
//! `3.2 s³ + 220 s² + 20 s + 1.2`, roots ≈ −68.7, −0.045 ± 0.058j: the tilt error decays slowly,
//! with a ≈ 22 s time constant, once the fast root has acted).
//!
//! `K_D` (`switching_gain`, V/s) is not in Table 3. It sets the reaching speed
//! `|Ṡ| = |K1·B₄|·K_D` outside the boundary layer and the rate `|K1·B₄|·K_D/δ` inside it; the
//! latter, plus `k`, must stay below `1/period` for the Euler step to be stable, which
//! [`Smc::new`] checks.
//! `θ_ref` and its derivatives: the reference from the optional outer position loop is treated
//! as constant between periods (its derivatives are not fed into `ė`, `ë`).
//!
//! Sign convention (see `plant_sim::conventions`): `θ > 0` leans forward, `V > 0` drives forward;
//! the surface and the law are written in those coordinates, and the sign of `V̇_D` is taken from
//! the model's `B₄`, so the same gains work on both of the paper's models.
//!
//! Initial condition of the extension: `V(0)` is free. With `start_on_surface` (the default) the
//! first update puts `V` where `S = 0`, so there is no reaching phase from a large `S(0)` (with
//! `V = 0` the model-based `ë` makes `|S(0)|` large for any initial tilt, and during the reaching
//! phase the tilt drifts towards `S/K3`). Without it, `V` starts at 0.
//!
//! Anti-windup: `V` never integrates beyond `±voltage_limit_v`, and `∫e` is frozen while the
//! output is saturated and clamped to `±integral_limit_rad_s`.

use crate::position_loop::PositionLoopConfig;
use crate::registry::{BuildContext, ControllerSpec};
use crate::{ControlOutput, Controller, Diagnostics, saturate};
use nalgebra::{RowVector4, Vector4};
use params::{ParamError, Validate};
use plant_sim::State;
use plant_sim::linearize::LinearModel;
use serde::Deserialize;

/// SMC parameters (Table 3: `k1 = 3.2`, `k2 = 220`, `k3 = 20`, `k4 = 1.2`, `δ = 0.02`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmcConfig {
    /// Weight of `ë` in the sliding surface, s².
    pub k1: f64,
    /// Weight of `ė`, s.
    pub k2: f64,
    /// Weight of `e`.
    pub k3: f64,
    /// Weight of `∫e`, 1/s.
    pub k4: f64,
    /// Boundary-layer width `δ` of eq. 29, in units of `S`.
    pub boundary_layer: f64,
    /// Switching gain `K_D` of eq. 29 applied to `V̇`, V/s (not in Table 3).
    pub switching_gain: f64,
    /// Proportional reaching rate `k` of `Ṡ = −k·S − …`, 1/s (0, the default, = eq. 29 alone).
    #[serde(default)]
    pub reaching_rate_per_s: f64,
    /// Clamp on `|∫e|`, rad·s (0 = no clamp).
    #[serde(default = "default_integral_limit")]
    pub integral_limit_rad_s: f64,
    /// Start `V` on the sliding surface: the first update (after construction or reset) sets
    /// `V` so that `S = 0`, skipping the reaching phase from `V = 0` (default true).
    #[serde(default = "default_start_on_surface")]
    pub start_on_surface: bool,
    /// Outer position loop producing the tilt reference; off by default.
    #[serde(default)]
    pub position_loop: PositionLoopConfig,
}

fn default_start_on_surface() -> bool {
    true
}

fn default_integral_limit() -> f64 {
    1.0
}

impl SmcConfig {
    /// Table 3 of the paper, with the switching gain chosen for eq. 5 at 1 kHz.
    pub const PAPER: SmcConfig = SmcConfig {
        k1: 3.2,
        k2: 220.0,
        k3: 20.0,
        k4: 1.2,
        boundary_layer: 0.02,
        switching_gain: 0.05,
        reaching_rate_per_s: 0.0,
        integral_limit_rad_s: 1.0,
        start_on_surface: true,
        position_loop: PositionLoopConfig {
            kp_rad_per_m: 0.0,
            kd_rad_s_per_m: 0.0,
            max_tilt_reference_rad: 0.0,
        },
    };
}

impl Validate for SmcConfig {
    fn validate(&self) -> Result<(), ParamError> {
        params::require_positive("k1", self.k1)?;
        params::require_non_negative("k2", self.k2)?;
        params::require_non_negative("k3", self.k3)?;
        params::require_non_negative("k4", self.k4)?;
        params::require_positive("boundary_layer", self.boundary_layer)?;
        params::require_non_negative("switching_gain", self.switching_gain)?;
        params::require_non_negative("reaching_rate_per_s", self.reaching_rate_per_s)?;
        params::require_non_negative("integral_limit_rad_s", self.integral_limit_rad_s)?;
        self.position_loop
            .validate()
            .map_err(|e| e.within("position_loop"))
    }
}

impl ControllerSpec for SmcConfig {
    const NAME: &'static str = "smc";
    const TITLE: &'static str = "SMC";
    const SUMMARY: &'static str = "sliding-mode control on the paper's eq. 26 surface (dynamic extension: the law acts on dV/dt)";

    fn build(&self, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>, ParamError> {
        let smc = Smc::new(self, ctx.model, ctx.control_period_s, ctx.voltage_limit_v)?;
        Ok(Box::new(smc))
    }
}

/// The sliding-mode controller.
#[derive(Clone, Debug)]
pub struct Smc {
    config: SmcConfig,
    a: nalgebra::Matrix4<f64>,
    b: Vector4<f64>,
    a4: RowVector4<f64>,
    b4: f64,
    voltage_limit_v: f64,
    position_reference_m: f64,
    /// Controller state: the voltage being applied, V.
    voltage_v: f64,
    /// `∫e dt`, rad·s.
    integral_rad_s: f64,
    last_surface: Option<f64>,
    last_tilt_reference_rad: Option<f64>,
    /// No update since construction or reset.
    fresh: bool,
}

impl Smc {
    /// Builds the controller on the plant's linear `model`, for a controller running every
    /// `control_period_s` with output limit `voltage_limit_v` (0 = none).
    pub fn new(
        config: &SmcConfig,
        model: &LinearModel,
        control_period_s: f64,
        voltage_limit_v: f64,
    ) -> Result<Smc, ParamError> {
        config.validate()?;
        params::require_positive("control_period_s", control_period_s)?;
        params::require_non_negative("voltage_limit_v", voltage_limit_v)?;
        let b4 = model.b[3];
        if !b4.is_finite() || b4.abs() <= 1e-12 || !model.a.iter().all(|v| v.is_finite()) {
            return Err(ParamError::new(
                "model",
                "the SMC needs a linear model whose voltage reaches the tilt acceleration (B₄ ≠ 0)",
            ));
        }
        let layer_rate_per_s = (config.k1 * b4).abs() * config.switching_gain
            / config.boundary_layer
            + config.reaching_rate_per_s;
        if layer_rate_per_s * control_period_s >= 1.0 {
            return Err(ParamError::new(
                "switching_gain",
                format!(
                    "too large for the control period: |k1·B₄|·switching_gain/boundary_layer + reaching_rate_per_s = {layer_rate_per_s:.1}/s \
                     must stay below 1/control_period_s = {:.1}/s (B₄ = {b4})",
                    1.0 / control_period_s
                ),
            ));
        }
        Ok(Smc {
            config: *config,
            a: model.a,
            b: model.b,
            a4: model.a.row(3).into_owned(),
            b4,
            voltage_limit_v,
            position_reference_m: 0.0,
            voltage_v: 0.0,
            integral_rad_s: 0.0,
            last_surface: None,
            last_tilt_reference_rad: None,
            fresh: true,
        })
    }

    /// Position the outer loop regulates to, metres (0 by default).
    pub fn set_position_reference(&mut self, position_m: f64) {
        self.position_reference_m = position_m;
    }

    pub fn config(&self) -> &SmcConfig {
        &self.config
    }
}

impl Controller for Smc {
    fn name(&self) -> &'static str {
        "smc"
    }

    fn update(&mut self, state: &State, period_s: f64) -> ControlOutput {
        let c = &self.config;
        let dt = period_s.max(0.0);
        let loop_cfg = &c.position_loop;
        let reference = loop_cfg.tilt_reference_for(state, self.position_reference_m);
        self.last_tilt_reference_rad = reference.or(self.last_tilt_reference_rad);
        let tilt_reference_rad = reference.unwrap_or(0.0);
        let s = state.to_vector();
        if self.fresh && c.start_on_surface {
            // S = 0 ⇔ K1·B₄·V = K2·ė + K3·e + K4·∫e − K1·A₄·s
            let e = tilt_reference_rad - state.tilt_rad;
            let on_surface_v =
                (c.k2 * -state.tilt_rate_rad_s + c.k3 * e + c.k4 * self.integral_rad_s
                    - c.k1 * (self.a4 * s)[0])
                    / (c.k1 * self.b4);
            if on_surface_v.is_finite() {
                self.voltage_v = saturate(on_surface_v, self.voltage_limit_v).voltage_v;
            }
        }
        self.fresh = false;
        let v = self.voltage_v;

        let e = tilt_reference_rad - state.tilt_rad;
        let e_dot = -state.tilt_rate_rad_s;
        let e_ddot = -((self.a4 * s)[0] + self.b4 * v);
        let s_dot = self.a * s + self.b * v;
        // e⃛ without its V̇ term
        let e_dddot_free = -(self.a4 * s_dot)[0];

        let saturated_before = self.voltage_limit_v > 0.0 && v.abs() >= self.voltage_limit_v;
        if !saturated_before {
            let mut integral = self.integral_rad_s + e * dt;
            if c.integral_limit_rad_s > 0.0 {
                integral = integral.clamp(-c.integral_limit_rad_s, c.integral_limit_rad_s);
            }
            if integral.is_finite() {
                self.integral_rad_s = integral;
            }
        }

        let surface = c.k1 * e_ddot + c.k2 * e_dot + c.k3 * e + c.k4 * self.integral_rad_s;
        let k1_b4 = c.k1 * self.b4;
        let v_dot_equivalent =
            (c.k1 * e_dddot_free + c.k2 * e_ddot + c.k3 * e_dot + c.k4 * e) / k1_b4;
        let v_dot_reaching = c.reaching_rate_per_s * surface / k1_b4;
        let v_dot_switching =
            k1_b4.signum() * c.switching_gain * surface / (surface.abs() + c.boundary_layer);
        let next = v + (v_dot_equivalent + v_dot_reaching + v_dot_switching) * dt;
        self.last_surface = Some(surface);

        let out = saturate(next, self.voltage_limit_v);
        // the state keeps the clipped value: V never winds up beyond the limit
        if out.voltage_v.is_finite() {
            self.voltage_v = out.voltage_v;
        }
        ControlOutput {
            voltage_v: self.voltage_v,
            saturated: out.saturated,
        }
    }

    fn reset(&mut self) {
        self.voltage_v = 0.0;
        self.integral_rad_s = 0.0;
        self.last_surface = None;
        self.last_tilt_reference_rad = None;
        self.fresh = true;
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics {
            sliding_surface: self.last_surface,
            tilt_reference_rad: self.last_tilt_reference_rad,
            ..Diagnostics::default()
        }
    }
}

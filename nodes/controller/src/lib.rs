//! The four balancing controllers of the paper — PD, LQR, sliding-mode (SMC) and fuzzy (FLC) —
//! as pure maths behind one [`Controller`] trait, with no I/O.
//!
//! Every controller reads a [`plant_sim::State`] in the project's sign convention
//! (see [`plant_sim::conventions`]) and returns a motor voltage, positive driving forward.
//! Each is one file with its `*Config`, registered in [`registry`]; adding one of your own is
//! described there. [`config::ControllerConfig`] holds every gain, weight and limit of every
//! registered controller; [`config::ControllerConfig::build`] turns it into a boxed controller
//! for a [`Strategy`].

pub mod config;
pub mod flc;
pub mod lqr;
pub mod mpc;
pub mod pd;
pub mod position_loop;
pub mod registry;
pub mod riccati;
pub mod safety;
pub mod smc;
pub mod supervisor;
pub mod switching;

use plant_sim::State;
pub use registry::Strategy;

/// What a controller returns each control period.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControlOutput {
    /// Commanded motor voltage after the controller's own output limit, volts.
    pub voltage_v: f64,
    /// True when the output limit clipped the unconstrained control law this period.
    pub saturated: bool,
}

/// Diagnostics of the last update, computed on demand (not on the hot path).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Diagnostics {
    /// Sliding-surface value S (SMC only).
    pub sliding_surface: Option<f64>,
    /// Rule firing strengths in rule-table order, row-major (FLC only).
    pub fuzzy_activations: Option<Vec<f64>>,
    /// Tilt reference produced by the outer position loop, radians (when one is enabled).
    pub tilt_reference_rad: Option<f64>,
    /// Anything else a controller reports (name, value), e.g. the MPC's solver counters; the
    /// controller node puts them on `controller/status`.
    pub values: Vec<(&'static str, f64)>,
}

/// A balancing control law. Implementations are deterministic: the same sequence of calls gives
/// bit-identical outputs.
pub trait Controller: Send {
    /// Strategy name: `pd`, `lqr`, `smc` or `flc`.
    fn name(&self) -> &'static str;
    /// One control period: read the state estimate, return the voltage to apply until the next
    /// call. `period_s` is the time since the previous call (the control period).
    fn update(&mut self, state: &State, period_s: f64) -> ControlOutput;
    /// Forget all internal state (integrators, filters, previous samples).
    fn reset(&mut self);
    /// Diagnostics of the last update.
    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::default()
    }
}

/// Clips `voltage_v` to `±limit_v` (`limit_v == 0` means no limit) and reports whether it did.
pub fn saturate(voltage_v: f64, limit_v: f64) -> ControlOutput {
    if limit_v > 0.0 && voltage_v.abs() > limit_v {
        ControlOutput {
            voltage_v: limit_v.copysign(voltage_v),
            saturated: true,
        }
    } else {
        ControlOutput {
            voltage_v,
            saturated: false,
        }
    }
}

//! Run-time strategy switching with bumpless transfer: holds the active controller, builds the
//! others from the configuration when asked, and keeps the command continuous at a switch.
//!
//! # Bumpless transfer
//! At a switch (a new strategy, new gains, or a restart after a safety cutoff) the new
//! controller `n` takes over with an additive offset `c = u_prev − n_0`, where `u_prev` is the
//! last command and `n_0` the new controller's first output, and the offset decays as
//! `c·a^k` with `a = exp(−T/τ)` (`T` the control period, `τ` = `bumpless_time_constant_s`):
//!
//! `u_k = n_k + c·a^k`, clipped to `±voltage_limit_v`.
//!
//! So `u_0 = u_prev` exactly: the command does not move in the switching period. After it,
//! `u_k − u_{k−1} = (n_k − n_{k−1}) − c·a^{k−1}·(1 − a)`: the transfer adds at most
//! `|c|·(1 − a) ≤ |c|·T/τ` to the new law's own per-period step, and `|c| ≤ 2·voltage_limit_v`
//! (both commands are within the limit). With T = 1 ms, τ = 0.1 s and a 12 V limit that is
//! ≤ 0.239 V per period, against a jump of up to 24 V without the transfer. The clip can only
//! shrink a step (it is 1-Lipschitz). [`transfer_step_bound_v`] computes the bound.
//!
//! Without a switch the output is the active controller's output, bit for bit (no offset is
//! added, not even `+0.0`), so a lockstep run reproduces the in-process runner exactly.

use crate::Strategy;
use crate::config::ControllerConfig;
use crate::{ControlOutput, Controller, Diagnostics, saturate};
use params::{ParamError, Validate};
use plant_sim::State;
use plant_sim::linearize::LinearModel;

/// Below this the transfer offset is dropped (V): far under any DAC's resolution.
const NEGLIGIBLE_OFFSET_V: f64 = 1e-9;

/// The largest extra per-period voltage step the transfer adds after a switch whose jump was
/// `jump_v` (`|u_prev − n_0|`), for control period `period_s` and time constant `tau_s`.
pub fn transfer_step_bound_v(jump_v: f64, period_s: f64, tau_s: f64) -> f64 {
    if tau_s > 0.0 {
        jump_v.abs() * (1.0 - (-period_s / tau_s).exp())
    } else {
        jump_v.abs()
    }
}

/// Validates `candidate` and builds every strategy from it, so that a later switch to any of
/// them cannot fail (e.g. an LQR weight set whose Riccati equation has no solution).
pub fn check_candidate(
    candidate: &ControllerConfig,
    model: &LinearModel,
) -> Result<(), ParamError> {
    candidate.validate()?;
    for strategy in candidate.strategies() {
        candidate.build(strategy, model)?;
    }
    Ok(())
}

/// A transfer that started at a switch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transfer {
    /// `u_prev − n_0` at the switch, V.
    pub jump_v: f64,
    /// The offset added next period, V.
    pub offset_v: f64,
}

/// The active controller and the bumpless transfer between controllers.
pub struct SwitchingController {
    config: ControllerConfig,
    model: LinearModel,
    active: Box<dyn Controller>,
    bumpless_time_constant_s: f64,
    /// Set at a switch: the next update computes the offset from `last_output`.
    transfer_armed: bool,
    transfer: Option<Transfer>,
    last_output: ControlOutput,
}

impl SwitchingController {
    /// Builds `config.strategy` on `model` (after checking that every strategy builds).
    pub fn new(
        config: ControllerConfig,
        model: LinearModel,
        bumpless_time_constant_s: f64,
    ) -> Result<SwitchingController, ParamError> {
        check_candidate(&config, &model)?;
        let active = config.build(config.strategy, &model)?;
        Ok(SwitchingController {
            config,
            model,
            active,
            bumpless_time_constant_s,
            transfer_armed: false,
            transfer: None,
            last_output: ControlOutput::default(),
        })
    }

    /// Builds `strategy` alone (the others are checked when a switch asks for them): for a
    /// run that does not plan to switch, such as the in-process runner's.
    pub fn for_strategy(
        mut config: ControllerConfig,
        strategy: Strategy,
        model: LinearModel,
        bumpless_time_constant_s: f64,
    ) -> Result<SwitchingController, ParamError> {
        config.validate()?;
        config.strategy = strategy;
        let active = config.build(strategy, &model)?;
        Ok(SwitchingController {
            config,
            model,
            active,
            bumpless_time_constant_s,
            transfer_armed: false,
            transfer: None,
            last_output: ControlOutput::default(),
        })
    }

    pub fn strategy(&self) -> Strategy {
        self.config.strategy
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    pub fn model(&self) -> &LinearModel {
        &self.model
    }

    /// The last command returned by [`Self::update`] (or set by [`Self::restart_from`]).
    pub fn last_output(&self) -> ControlOutput {
        self.last_output
    }

    /// The transfer in progress, if any.
    pub fn transfer(&self) -> Option<Transfer> {
        self.transfer
    }

    pub fn diagnostics(&self) -> Diagnostics {
        self.active.diagnostics()
    }

    /// Switches to `strategy`, freshly built from the configuration; bumpless from the last
    /// command. Switching to the active strategy does nothing.
    pub fn switch_to(&mut self, strategy: Strategy) -> Result<(), ParamError> {
        if strategy == self.config.strategy {
            return Ok(());
        }
        let mut candidate = self.config.clone();
        candidate.strategy = strategy;
        self.reconfigure(candidate)
    }

    /// Applies a new configuration. A change of the safety limits alone keeps the controller;
    /// any other change rebuilds the (possibly new) active strategy through
    /// [`ControllerConfig::build`] (so a new `lqr.q_diagonal`/`lqr.r` re-solves the gain) and hands
    /// over bumplessly. An invalid configuration changes nothing.
    pub fn reconfigure(&mut self, candidate: ControllerConfig) -> Result<(), ParamError> {
        if candidate == self.config {
            return Ok(());
        }
        let mut safety_only = self.config.clone();
        safety_only.safety = candidate.safety;
        if safety_only == candidate {
            self.config = candidate;
            return Ok(());
        }
        check_candidate(&candidate, &self.model)?;
        self.active = candidate.build(candidate.strategy, &self.model)?;
        self.config = candidate;
        self.transfer_armed = true;
        Ok(())
    }

    /// After a safety cutoff held `voltage_v` (zero): forgets the controller's internal state
    /// and hands over bumplessly from `voltage_v`.
    pub fn restart_from(&mut self, voltage_v: f64) {
        self.active.reset();
        self.last_output = ControlOutput {
            voltage_v,
            saturated: false,
        };
        self.transfer = None;
        self.transfer_armed = true;
    }

    /// Back to the state [`Self::new`] leaves it in, keeping the built law: the law reset
    /// ([`Controller::reset`], which forgets all internal state), no transfer armed or in
    /// progress, no last output. A batch of runs builds a controller once (an FLC's lookup
    /// surface takes milliseconds) and starts every run from here.
    pub fn restart(&mut self) {
        self.active.reset();
        self.transfer_armed = false;
        self.transfer = None;
        self.last_output = ControlOutput::default();
    }

    /// One control period.
    pub fn update(&mut self, state: &State, period_s: f64) -> ControlOutput {
        let raw = self.active.update(state, period_s);
        if std::mem::take(&mut self.transfer_armed) {
            let jump_v = self.last_output.voltage_v - raw.voltage_v;
            self.transfer =
                (self.bumpless_time_constant_s > 0.0 && jump_v.is_finite()).then_some(Transfer {
                    jump_v,
                    offset_v: jump_v,
                });
        }
        let output = match self.transfer {
            None => raw,
            Some(transfer) => {
                let clipped = saturate(
                    raw.voltage_v + transfer.offset_v,
                    self.config.voltage_limit_v,
                );
                let decay = (-period_s / self.bumpless_time_constant_s).exp();
                let next_offset_v = transfer.offset_v * decay;
                self.transfer = (next_offset_v.abs() > NEGLIGIBLE_OFFSET_V
                    && next_offset_v.is_finite())
                .then_some(Transfer {
                    offset_v: next_offset_v,
                    ..transfer
                });
                ControlOutput {
                    voltage_v: clipped.voltage_v,
                    saturated: raw.saturated || clipped.saturated,
                }
            }
        };
        self.last_output = output;
        output
    }
}

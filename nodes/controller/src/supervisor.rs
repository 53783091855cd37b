//! One control period with everything around the control law: the safety gate, bumpless
//! switching, the position-reference offset, rejection of non-finite outputs, and what a node
//! reports of it. Pure, so the controller node and the in-process runner run the same code: a
//! lockstep run over DDS and a run in this process agree bit for bit, falls and cutoffs
//! included.
//!
//! - A cutoff (the safety gate, or a hold the caller asks for, e.g. a realtime node's stale
//!   state) commands exactly 0 V; when it ends, the law restarts bumplessly from that 0 V.
//! - A log line is produced when the cause of a cutoff changes, not when its numbers do (a
//!   stale state's age or a fall's tilt differ every period).
//! - Without a cutoff or a switch the output is the active controller's, bit for bit.

use crate::config::ControllerConfig;
use crate::safety::{SafetyCutoff, SafetyGate};
use crate::switching::SwitchingController;
use crate::{ControlOutput, Controller, Diagnostics, Strategy};
use params::ParamError;
use plant_sim::State;
use std::mem::Discriminant;

/// A cutoff the caller asks for this period, e.g. a realtime node's stale state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Hold {
    /// Its kind: a new kind is logged, the same kind with other numbers is not.
    pub kind: &'static str,
    /// The reason, for the log and the status.
    pub reason: String,
}

/// Why the output is held at zero.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Cause {
    Hold(&'static str),
    Safety(Discriminant<SafetyCutoff>),
}

/// The control loop's state: the switching controller behind the safety gate.
pub struct Supervisor {
    switching: SwitchingController,
    gate: SafetyGate,
    /// The cause of the cutoff holding the output at zero, if one does.
    cut_off: Option<Cause>,
    cutoff_reason: String,
    last_output: ControlOutput,
    rejected_inputs: u32,
    last_rejection: String,
    /// Lines to log, drained by the caller.
    log_lines: Vec<String>,
}

impl Supervisor {
    pub fn new(switching: SwitchingController) -> Supervisor {
        let gate = SafetyGate::new(switching.config().safety);
        Supervisor {
            switching,
            gate,
            cut_off: None,
            cutoff_reason: String::new(),
            last_output: ControlOutput::default(),
            rejected_inputs: 0,
            last_rejection: String::new(),
            log_lines: Vec::new(),
        }
    }

    /// `config.strategy` on `model`, every other strategy checked to build, with the bumpless
    /// transfer's time constant `bumpless_time_constant_s`.
    pub fn build(
        config: ControllerConfig,
        model: plant_sim::linearize::LinearModel,
        bumpless_time_constant_s: f64,
    ) -> Result<Supervisor, ParamError> {
        SwitchingController::new(config, model, bumpless_time_constant_s).map(Supervisor::new)
    }

    /// Back to the state [`Self::new`] leaves it in, keeping the built law
    /// ([`SwitchingController::restart`]): the safety latch released, no cutoff, counters and
    /// log lines cleared. A run started from here is the run of a freshly built supervisor
    /// (tested for every built-in controller by the robustness lab against fresh runs).
    pub fn restart(&mut self) {
        self.switching.restart();
        self.gate = SafetyGate::new(self.switching.config().safety);
        self.cut_off = None;
        self.cutoff_reason.clear();
        self.last_output = ControlOutput::default();
        self.rejected_inputs = 0;
        self.last_rejection.clear();
        self.log_lines.clear();
    }

    pub fn switching(&self) -> &SwitchingController {
        &self.switching
    }

    pub fn strategy(&self) -> Strategy {
        self.switching.strategy()
    }

    pub fn is_active(&self) -> bool {
        self.cut_off.is_none()
    }

    /// Why the output is held at zero (empty while active).
    pub fn cutoff_reason(&self) -> &str {
        &self.cutoff_reason
    }

    pub fn last_output(&self) -> ControlOutput {
        self.last_output
    }

    pub fn rejected_inputs(&self) -> u32 {
        self.rejected_inputs
    }

    pub fn last_rejection(&self) -> &str {
        &self.last_rejection
    }

    pub fn diagnostics(&self) -> Diagnostics {
        self.switching.diagnostics()
    }

    /// Counts and remembers a refused input (bad sample, bad parameter set); the loop goes on.
    pub fn reject(&mut self, why: impl Into<String>) {
        let why = why.into();
        self.rejected_inputs = self.rejected_inputs.saturating_add(1);
        self.log_lines.push(format!("rejected: {why}"));
        self.last_rejection = why;
    }

    /// The log lines produced since the last call.
    pub fn take_log_lines(&mut self) -> Vec<String> {
        std::mem::take(&mut self.log_lines)
    }

    /// Applies a validated configuration (strategy, gains, limits), bumplessly.
    pub fn reconfigure(&mut self, config: ControllerConfig) -> Result<(), ParamError> {
        let before = self.switching.strategy();
        self.switching.reconfigure(config)?;
        self.gate.set_config(self.switching.config().safety);
        if self.switching.strategy() != before {
            self.log_lines.push(format!(
                "strategy {} → {} (bumpless)",
                before.name(),
                self.switching.strategy().name()
            ));
        }
        Ok(())
    }

    /// One control period on `state` (as measured, before the position offset) with the
    /// disturbance's position-reference offset `position_offset_m`; `hold` commands zero for
    /// this period (the caller's own cutoff).
    pub fn step(
        &mut self,
        state: &State,
        position_offset_m: f64,
        period_s: f64,
        hold: Option<Hold>,
    ) -> ControlOutput {
        let cutoff = match hold {
            Some(hold) => Some((Cause::Hold(hold.kind), hold.reason)),
            None => match self.gate.check(state) {
                Ok(()) => None,
                Err(cutoff) => {
                    if !state.is_finite() {
                        self.reject(format!("state not finite: {state:?}"));
                    }
                    Some((
                        Cause::Safety(std::mem::discriminant(&cutoff)),
                        cutoff.to_string(),
                    ))
                }
            },
        };
        let output = match cutoff {
            Some((cause, reason)) => {
                if self.cut_off != Some(cause) {
                    self.log_lines.push(format!("commanding 0 V: {reason}"));
                }
                self.cut_off = Some(cause);
                self.cutoff_reason = reason;
                ControlOutput::default()
            }
            None => {
                if self.cut_off.take().is_some() {
                    self.log_lines.push(format!(
                        "control resumes after: {}",
                        std::mem::take(&mut self.cutoff_reason)
                    ));
                    self.switching.restart_from(self.last_output.voltage_v);
                }
                // As the in-process runner: a position-reference offset shifts the position the
                // controller sees the other way (the controllers regulate to x = 0).
                let mut measured = *state;
                measured.position_m -= position_offset_m;
                let output = self.switching.update(&measured, period_s);
                if output.voltage_v.is_finite() {
                    output
                } else {
                    self.reject(format!(
                        "{} returned a non-finite voltage for {measured:?}",
                        self.strategy().name()
                    ));
                    self.switching.restart_from(0.0);
                    ControlOutput::default()
                }
            }
        };
        self.last_output = output;
        output
    }
}

/// The in-process runner drives a supervisor as a plain controller (no hold: it has no clock).
impl Controller for Supervisor {
    fn name(&self) -> &'static str {
        self.strategy().name()
    }

    fn update(&mut self, state: &State, period_s: f64) -> ControlOutput {
        self.step(state, 0.0, period_s, None)
    }

    fn reset(&mut self) {
        self.switching.restart_from(0.0);
    }

    fn diagnostics(&self) -> Diagnostics {
        Supervisor::diagnostics(self)
    }
}

//! One control period of the node, without I/O: safety gate, position offset, switching
//! controller, rejection bookkeeping and the status message.

use crate::safety_gate::SafetyGate;
use crate::switching::SwitchingController;
use balancebot_msgs::ControllerStatus;
use balancebot_msgs::std_msgs::Header;
use controller::ControlOutput;
use controller::config::{ControllerConfig, Strategy};
use params::ParamError;
use plant_sim::State;
use rosnode::throttle::shape;
use std::time::{Duration, Instant};

/// What made the loop command zero this period.
#[derive(Clone, Debug, PartialEq)]
pub enum Hold {
    /// Realtime: the newest state is too old (or there is none).
    Stale(String),
}

/// The node's control loop state.
pub struct ControlLoop {
    switching: SwitchingController,
    gate: SafetyGate,
    /// The previous period commanded zero for safety: the next active one restarts bumplessly.
    cut_off: bool,
    cutoff_reason: String,
    last_output: ControlOutput,
    last_compute_time: Duration,
    rejected_inputs: u32,
    last_rejection: String,
    /// Lines to log, drained by the node after each call.
    log_lines: Vec<String>,
}

impl ControlLoop {
    pub fn new(switching: SwitchingController) -> ControlLoop {
        let gate = SafetyGate::new(switching.config().safety);
        ControlLoop {
            switching,
            gate,
            cut_off: false,
            cutoff_reason: String::new(),
            last_output: ControlOutput::default(),
            last_compute_time: Duration::ZERO,
            rejected_inputs: 0,
            last_rejection: String::new(),
            log_lines: Vec::new(),
        }
    }

    pub fn switching(&self) -> &SwitchingController {
        &self.switching
    }

    pub fn strategy(&self) -> Strategy {
        self.switching.strategy()
    }

    pub fn is_active(&self) -> bool {
        !self.cut_off
    }

    pub fn cutoff_reason(&self) -> &str {
        &self.cutoff_reason
    }

    pub fn rejected_inputs(&self) -> u32 {
        self.rejected_inputs
    }

    pub fn last_rejection(&self) -> &str {
        &self.last_rejection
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
    /// disturbance's position-reference offset `position_offset_m`.
    pub fn step(
        &mut self,
        state: &State,
        position_offset_m: f64,
        period_s: f64,
        hold: Option<Hold>,
    ) -> ControlOutput {
        let cutoff = match hold {
            Some(Hold::Stale(reason)) => Some(reason),
            None => match self.gate.check(state) {
                Ok(()) => None,
                Err(cutoff) => {
                    if !state.is_finite() {
                        self.reject(format!("state not finite: {state:?}"));
                    }
                    Some(cutoff.to_string())
                }
            },
        };
        let output = match cutoff {
            Some(reason) => {
                // Logged when the cause changes, not its numbers: a stale state's age (or a
                // fall's tilt) differs every period and would otherwise log a line a period.
                if !self.cut_off || shape(&reason) != shape(&self.cutoff_reason) {
                    self.log_lines.push(format!("commanding 0 V: {reason}"));
                }
                self.cut_off = true;
                self.cutoff_reason = reason;
                self.last_compute_time = Duration::ZERO;
                ControlOutput::default()
            }
            None => {
                if std::mem::take(&mut self.cut_off) {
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
                let started = Instant::now();
                let output = self.switching.update(&measured, period_s);
                self.last_compute_time = started.elapsed();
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

    /// The status after the last step; `loop_period_s` is the measured step period.
    pub fn status(&self, header: Header, loop_period_s: f64) -> ControllerStatus {
        let diagnostics = self.switching.diagnostics();
        ControllerStatus {
            header,
            strategy: self.strategy().name().to_string(),
            active: !self.cut_off,
            cutoff_reason: self.cutoff_reason.clone(),
            saturated: self.last_output.saturated,
            voltage: self.last_output.voltage_v,
            sliding_surface: diagnostics.sliding_surface.unwrap_or(f64::NAN),
            fuzzy_activations: diagnostics.fuzzy_activations.unwrap_or_default(),
            tilt_reference: diagnostics.tilt_reference_rad.unwrap_or(0.0),
            loop_period: loop_period_s,
            compute_time: self.last_compute_time.as_secs_f64(),
            rejected_inputs: self.rejected_inputs,
            last_rejection: self.last_rejection.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_config::RunConfig;
    use crate::safety_gate::stale_reason;

    fn control_loop() -> ControlLoop {
        let mut set = params::ParameterSet::new();
        set.load_str(
            include_str!("../../../config/presets/nonlinear-12v.yaml"),
            "preset",
        )
        .unwrap();
        let config: ControllerConfig = set.read_excluding("controller", "", &["run"]).unwrap();
        let model = RunConfig::default().design_model().unwrap();
        ControlLoop::new(SwitchingController::new(config, model, 0.1).unwrap())
    }

    fn tilted(tilt_rad: f64) -> State {
        State {
            tilt_rad,
            ..State::UPRIGHT
        }
    }

    #[test]
    fn stale_state_commands_zero_and_says_why() {
        let mut control = control_loop();
        let ms = Duration::from_millis;
        assert!(stale_reason(Some(ms(4)), 5, 0.001).is_none());
        let reason = stale_reason(Some(ms(6)), 5, 0.001).unwrap();
        assert!(reason.contains("stale"), "{reason}");
        assert!(stale_reason(None, 5, 0.001).unwrap().contains("no state"));
        let output = control.step(&tilted(0.05), 0.0, 0.001, Some(Hold::Stale(reason.clone())));
        assert_eq!(output, ControlOutput::default());
        let status = control.status(Header::default(), 0.001);
        assert!(!status.active);
        assert_eq!(status.cutoff_reason, reason);
        // Fresh state again: active, and bumpless from the 0 V held.
        let output = control.step(&tilted(0.05), 0.0, 0.001, None);
        assert_eq!(output.voltage_v, 0.0);
        assert!(control.is_active());
        assert!(control.step(&tilted(0.05), 0.0, 0.001, None).voltage_v != 0.0);
    }

    #[test]
    fn a_state_that_keeps_ageing_logs_its_cutoff_once() {
        let mut control = control_loop();
        for age_ms in 30..3_030u64 {
            let reason = stale_reason(Some(Duration::from_millis(age_ms)), 20, 0.001).unwrap();
            control.step(&tilted(0.0), 0.0, 0.001, Some(Hold::Stale(reason)));
        }
        let lines = control.take_log_lines();
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(
            lines[0].starts_with("commanding 0 V: stale state"),
            "{lines:?}"
        );
        // A different cause is news.
        control.step(
            &tilted(0.0),
            0.0,
            0.001,
            Some(Hold::Stale("no state received yet".into())),
        );
        assert_eq!(control.take_log_lines().len(), 1);
    }

    #[test]
    fn a_fall_latches_until_the_tilt_is_back_inside_half_the_limit() {
        let mut control = control_loop();
        let limit = control.switching().config().safety.fall_tilt_limit_rad;
        assert!(control.step(&tilted(0.1), 0.0, 0.001, None).voltage_v != 0.0);
        assert_eq!(
            control.step(&tilted(limit + 0.01), 0.0, 0.001, None),
            ControlOutput::default()
        );
        assert!(control.cutoff_reason().contains("fallen"));
        // Back inside the limit but not inside half of it: still latched.
        assert_eq!(
            control.step(&tilted(0.6 * limit), 0.0, 0.001, None),
            ControlOutput::default()
        );
        assert!(!control.status(Header::default(), 0.0).active);
        control.step(&tilted(0.4 * limit), 0.0, 0.001, None);
        assert!(control.is_active());
        assert_eq!(control.rejected_inputs(), 0);
    }

    #[test]
    fn a_non_finite_state_is_rejected_and_commands_zero_for_that_sample() {
        let mut control = control_loop();
        control.step(&tilted(0.05), 0.0, 0.001, None);
        let output = control.step(&tilted(f64::NAN), 0.0, 0.001, None);
        assert_eq!(output, ControlOutput::default());
        let status = control.status(Header::default(), 0.0);
        assert!(!status.active);
        assert!(status.cutoff_reason.contains("not finite"));
        assert_eq!(status.rejected_inputs, 1);
        assert!(status.last_rejection.contains("not finite"));
        assert!(
            control
                .take_log_lines()
                .iter()
                .any(|l| l.starts_with("rejected"))
        );
        control.step(&tilted(0.05), 0.0, 0.001, None);
        assert!(control.is_active());
    }

    #[test]
    fn the_position_offset_shifts_the_position_the_controller_sees() {
        let mut shifted = control_loop();
        let mut reference = control_loop();
        let state = State {
            position_m: 0.3,
            ..tilted(0.02)
        };
        let seen = State {
            position_m: 0.3 - 0.2,
            ..state
        };
        let a = shifted.step(&state, 0.2, 0.001, None);
        let b = reference.step(&seen, 0.0, 0.001, None);
        assert_eq!(a.voltage_v.to_bits(), b.voltage_v.to_bits());
    }
}

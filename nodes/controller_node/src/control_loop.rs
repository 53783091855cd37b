//! The node's control period: [`controller::supervisor::Supervisor`] (safety gate, bumpless
//! switching, position offset, rejections — the same code as the in-process runner) plus what
//! only a node has: a realtime clock that decides when the newest state is too old
//! ([`stale_hold`]), the measured compute time, and the status message.

use balancebot_msgs::ControllerStatus;
use balancebot_msgs::std_msgs::Header;
use controller::ControlOutput;
use controller::supervisor::{Hold, Supervisor};
use plant_sim::State;
use std::time::{Duration, Instant};

/// Why the newest state is too old to control with, if it is: `age` is how long ago it was
/// received (`None`: never), the limit `stale_state_periods` control periods.
pub fn stale_hold(age: Option<Duration>, stale_state_periods: u32, period_s: f64) -> Option<Hold> {
    let limit_s = f64::from(stale_state_periods) * period_s;
    match age {
        None => Some(Hold {
            kind: "no state",
            reason: "no state received yet".to_string(),
        }),
        Some(age) if age.as_secs_f64() > limit_s => Some(Hold {
            kind: "stale state",
            reason: format!(
                "stale state: newest is {:.1} ms old (limit {stale_state_periods} periods = {:.1} ms)",
                age.as_secs_f64() * 1e3,
                limit_s * 1e3
            ),
        }),
        Some(_) => None,
    }
}

/// The supervisor, timed, and its status.
pub struct ControlLoop {
    supervisor: Supervisor,
    last_compute_time: Duration,
}

impl std::ops::Deref for ControlLoop {
    type Target = Supervisor;
    fn deref(&self) -> &Supervisor {
        &self.supervisor
    }
}

impl std::ops::DerefMut for ControlLoop {
    fn deref_mut(&mut self) -> &mut Supervisor {
        &mut self.supervisor
    }
}

impl ControlLoop {
    pub fn new(supervisor: Supervisor) -> ControlLoop {
        ControlLoop {
            supervisor,
            last_compute_time: Duration::ZERO,
        }
    }

    /// [`Supervisor::step`], timed (a held period computes nothing).
    pub fn step(
        &mut self,
        state: &State,
        position_offset_m: f64,
        period_s: f64,
        hold: Option<Hold>,
    ) -> ControlOutput {
        let held = hold.is_some();
        let started = Instant::now();
        let output = self
            .supervisor
            .step(state, position_offset_m, period_s, hold);
        self.last_compute_time = if held {
            Duration::ZERO
        } else {
            started.elapsed()
        };
        output
    }

    /// The status after the last step; `loop_period_s` is the measured step period.
    pub fn status(&self, header: Header, loop_period_s: f64) -> ControllerStatus {
        let s = &self.supervisor;
        let diagnostics = s.diagnostics();
        let output = s.last_output();
        ControllerStatus {
            header,
            strategy: s.strategy().name().to_string(),
            active: s.is_active(),
            cutoff_reason: s.cutoff_reason().to_string(),
            saturated: output.saturated,
            voltage: output.voltage_v,
            sliding_surface: diagnostics.sliding_surface.unwrap_or(f64::NAN),
            fuzzy_activations: diagnostics.fuzzy_activations.unwrap_or_default(),
            tilt_reference: diagnostics.tilt_reference_rad.unwrap_or(0.0),
            loop_period: loop_period_s,
            compute_time: self.last_compute_time.as_secs_f64(),
            rejected_inputs: s.rejected_inputs(),
            last_rejection: s.last_rejection().to_string(),
            diagnostic_names: diagnostics
                .values
                .iter()
                .map(|(n, _)| n.to_string())
                .collect(),
            diagnostic_values: diagnostics.values.iter().map(|(_, v)| *v).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_config::RunConfig;
    use controller::config::ControllerConfig;

    fn control_loop() -> ControlLoop {
        let mut set = params::ParameterSet::new();
        set.load_str(crate::node::BUILTIN_PARAMETERS, "preset")
            .unwrap();
        let config = ControllerConfig::read(&set, "controller", &["run"]).unwrap();
        let model = RunConfig::default().design_model().unwrap();
        ControlLoop::new(Supervisor::build(config, model, 0.1).unwrap())
    }

    fn stale_reason(age: Option<Duration>, periods: u32, period_s: f64) -> Option<String> {
        stale_hold(age, periods, period_s).map(|h| h.reason)
    }

    fn held(reason: &str) -> Option<Hold> {
        let kind = if reason.starts_with("stale") {
            "stale state"
        } else {
            "no state"
        };
        Some(Hold {
            kind,
            reason: reason.to_string(),
        })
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
        let output = control.step(&tilted(0.05), 0.0, 0.001, held(&reason));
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
    fn the_status_carries_the_controllers_own_diagnostics() {
        let mut control = control_loop();
        let mut config = control.switching().config().clone();
        config.strategy = controller::Strategy::MPC;
        control.reconfigure(config).unwrap();
        control.step(&tilted(0.3), 0.0, 0.001, None);
        let status = control.status(Header::default(), 0.001);
        assert_eq!(status.strategy, "mpc");
        let solves = status
            .diagnostic_names
            .iter()
            .position(|n| n == "mpc_solves")
            .expect("mpc_solves reported");
        assert_eq!(status.diagnostic_values[solves], 1.0, "{status:?}");
        assert!(status.diagnostic_names.iter().any(|n| n == "mpc_fallbacks"));
        // the paper's four report none
        let plain = control_loop();
        assert!(
            plain
                .status(Header::default(), 0.001)
                .diagnostic_names
                .is_empty()
        );
    }

    #[test]
    fn a_state_that_keeps_ageing_logs_its_cutoff_once() {
        let mut control = control_loop();
        for age_ms in 30..3_030u64 {
            let reason = stale_reason(Some(Duration::from_millis(age_ms)), 20, 0.001).unwrap();
            control.step(&tilted(0.0), 0.0, 0.001, held(&reason));
        }
        let lines = control.take_log_lines();
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(
            lines[0].starts_with("commanding 0 V: stale state"),
            "{lines:?}"
        );
        // A different cause is news.
        control.step(&tilted(0.0), 0.0, 0.001, held("no state received yet"));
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

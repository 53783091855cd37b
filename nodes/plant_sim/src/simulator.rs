//! A plant with its clock: fixed-step RK4 substeps, voltage saturation, rejection of bad inputs.
//!
//! [`Simulator::advance`] moves the plant forward by a requested duration (typically one control
//! period) with the input held. The duration is split into `n = ceil(duration/step − 1e-9)` equal
//! substeps no longer than the configured step, so every call lands exactly on its duration.
//! A non-finite voltage, force or torque is never integrated: that input is replaced by zero and
//! the [`StepReport`] says so. Same inputs give bit-identical states (no clocks).
//!
//! With an input delay ([`Simulator::with_input_delay`], `plant_sim.input_delay_s`) the voltage
//! given to `advance` at time `t` reaches the motor at `t + delay`; until then the motor gets
//! the voltages asked for earlier (0 V before the first). An interval in which a delayed
//! command takes effect is integrated in pieces, split where it does (a delay of whole calls'
//! durations never splits one). The voltage limit applies to the voltage as it reaches the
//! motor; pushes and torques act at once.

use crate::params::PlantConfig;
use crate::rk4::rk4_integrate;
use crate::{Plant, PlantInput, State};
use params::ParamError;
use std::collections::VecDeque;
use std::fmt;

/// What [`Simulator::advance`] did with its input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    /// The input that was integrated, after rejection, delay and saturation (with an input
    /// delay that takes effect within the interval: the input at its start).
    pub applied_input: PlantInput,
    /// `applied_input.voltage_v`, for convenience.
    pub applied_voltage_v: f64,
    /// The voltage reaching the motor exceeded the limit and was clipped.
    pub saturated: bool,
    /// Some input component was NaN or infinite and was replaced by zero.
    pub rejected_non_finite_input: bool,
    /// The integration produced a non-finite state (the plant diverged numerically); the state
    /// was left at its last finite value and the clock still advanced.
    pub non_finite_state: bool,
    /// Number of RK4 substeps taken.
    pub substeps: usize,
    /// Length of each substep, s.
    pub substep_s: f64,
}

/// A rejected [`Simulator::set_state`] or constructor argument.
#[derive(Clone, Debug, PartialEq)]
pub struct SimError(pub String);

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SimError {}

/// A plant, its state and its clock.
pub struct Simulator {
    plant: Box<dyn Plant>,
    state: State,
    time_s: f64,
    integration_step_s: f64,
    voltage_limit_v: Option<f64>,
    input_delay_s: f64,
    /// Commands on their way to the motor: (time they take effect, voltage), in time order.
    pending: VecDeque<(f64, f64)>,
    /// The voltage reaching the motor now, before the limit (with an input delay).
    motor_voltage_v: f64,
}

impl fmt::Debug for Simulator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Simulator")
            .field("plant", &self.plant.name())
            .field("state", &self.state)
            .field("time_s", &self.time_s)
            .field("integration_step_s", &self.integration_step_s)
            .field("voltage_limit_v", &self.voltage_limit_v)
            .field("input_delay_s", &self.input_delay_s)
            .finish()
    }
}

impl Simulator {
    /// A simulator at time 0. `integration_step_s` must be finite and > 0, the limit (if any)
    /// finite and > 0, and `initial` finite.
    pub fn new(
        plant: Box<dyn Plant>,
        initial: State,
        integration_step_s: f64,
        voltage_limit_v: Option<f64>,
    ) -> Result<Simulator, SimError> {
        if !(integration_step_s.is_finite() && integration_step_s > 0.0) {
            return Err(SimError(format!(
                "integration step must be finite and > 0 (got {integration_step_s})"
            )));
        }
        if let Some(limit) = voltage_limit_v
            && !(limit.is_finite() && limit > 0.0)
        {
            return Err(SimError(format!(
                "voltage limit must be finite and > 0 (got {limit})"
            )));
        }
        let mut sim = Simulator {
            plant,
            state: State::UPRIGHT,
            time_s: 0.0,
            integration_step_s,
            voltage_limit_v,
            input_delay_s: 0.0,
            pending: VecDeque::new(),
            motor_voltage_v: 0.0,
        };
        sim.set_state(initial)?;
        Ok(sim)
    }

    /// The same simulator with a pure delay of `delay_s` between a voltage given to
    /// [`Simulator::advance`] and the motor (see the module documentation). `delay_s` must be
    /// finite and ≥ 0; 0 = none.
    pub fn with_input_delay(mut self, delay_s: f64) -> Result<Simulator, SimError> {
        if !(delay_s.is_finite() && delay_s >= 0.0) {
            return Err(SimError(format!(
                "input delay must be finite and ≥ 0 (got {delay_s})"
            )));
        }
        self.input_delay_s = delay_s;
        self.clear_input_delay();
        Ok(self)
    }

    /// The input delay, s.
    pub fn input_delay_s(&self) -> f64 {
        self.input_delay_s
    }

    /// Forgets the commands still on their way to the motor (the motor then gets 0 V until
    /// the next command arrives), e.g. to restart a scenario.
    pub fn clear_input_delay(&mut self) {
        self.pending.clear();
        self.motor_voltage_v = 0.0;
    }

    /// The simulator `config` describes: its plant, step, limit and initial state.
    pub fn from_config(config: &PlantConfig) -> Result<Simulator, ParamError> {
        let plant = config.build_plant()?;
        // build_plant validated everything new() checks, so this cannot fail in practice
        Simulator::new(
            plant,
            config.initial_state.to_state(),
            config.integration_step_s,
            config.voltage_limit(),
        )
        .and_then(|sim| sim.with_input_delay(config.input_delay_s))
        .map_err(|e| ParamError::new("", e.0))
    }

    /// Advances by `duration_s` with `input` held. A non-finite or non-positive duration takes
    /// no step (and leaves the clock alone).
    pub fn advance(&mut self, input: PlantInput, duration_s: f64) -> StepReport {
        if self.input_delay_s > 0.0 {
            return self.advance_delayed(input, duration_s);
        }
        let (applied, rejected, saturated) = self.condition(input);
        let mut report = StepReport {
            applied_input: applied,
            applied_voltage_v: applied.voltage_v,
            saturated,
            rejected_non_finite_input: rejected,
            non_finite_state: false,
            substeps: 0,
            substep_s: 0.0,
        };
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return report;
        }
        // the 1e-9 keeps a duration that is a multiple of the step (up to rounding) at that count
        let n = (duration_s / self.integration_step_s - 1e-9)
            .ceil()
            .max(1.0) as usize;
        let h = duration_s / n as f64;
        let next = rk4_integrate(self.plant.as_ref(), &self.state.to_vector(), &applied, h, n);
        let next = State::from_vector(&next);
        if next.is_finite() {
            self.state = next;
        } else {
            report.non_finite_state = true;
        }
        self.time_s += duration_s;
        report.substeps = n;
        report.substep_s = h;
        report
    }

    /// [`Simulator::advance`] with an input delay: queues the command, then integrates the
    /// interval in pieces, each with the voltage reaching the motor over it.
    fn advance_delayed(&mut self, input: PlantInput, duration_s: f64) -> StepReport {
        let (conditioned, rejected, _) = self.condition(PlantInput {
            voltage_v: input.voltage_v,
            ..input
        });
        let mut report = StepReport {
            applied_input: conditioned,
            applied_voltage_v: 0.0,
            saturated: false,
            rejected_non_finite_input: rejected,
            non_finite_state: false,
            substeps: 0,
            substep_s: 0.0,
        };
        // the unclipped voltage joins the queue: the limit acts where it reaches the motor
        let voltage_v = if input.voltage_v.is_finite() {
            input.voltage_v
        } else {
            0.0
        };
        let start_s = self.time_s;
        // a command takes effect at a piece's start when within rounding of it: time is a
        // sum of durations, so `k·period + delay` lands on the grid only up to that
        let tolerance = |t: f64| 1e-9 * t.abs().max(1.0);
        let effect_s = start_s + self.input_delay_s;
        // (only after the clock was set back can a queued command be due later than this one)
        while self.pending.back().is_some_and(|&(t, _)| t > effect_s) {
            self.pending.pop_back();
        }
        self.pending.push_back((effect_s, voltage_v));
        let valid = duration_s.is_finite() && duration_s > 0.0;
        let end_s = if valid { start_s + duration_s } else { start_s };
        let mut at_s = start_s;
        let mut first = true;
        loop {
            while let Some(&(effect_s, v)) = self.pending.front() {
                if effect_s <= at_s + tolerance(at_s) {
                    self.motor_voltage_v = v;
                    self.pending.pop_front();
                } else {
                    break;
                }
            }
            let piece_end_s = match self.pending.front() {
                Some(&(effect_s, _)) if effect_s < end_s - tolerance(end_s) => effect_s,
                _ => end_s,
            };
            let mut applied = conditioned;
            applied.voltage_v = self.motor_voltage_v;
            let mut saturated = false;
            if let Some(limit) = self.voltage_limit_v
                && applied.voltage_v.abs() > limit
            {
                saturated = true;
                applied.voltage_v = applied.voltage_v.clamp(-limit, limit);
            }
            if first {
                report.applied_input = applied;
                report.applied_voltage_v = applied.voltage_v;
                report.saturated = saturated;
                first = false;
            }
            // a piece that is the whole interval has exactly its duration (`end − start` may
            // differ from it in the last bit)
            let length_s = if at_s == start_s && piece_end_s == end_s {
                duration_s
            } else {
                piece_end_s - at_s
            };
            if !valid || length_s <= 0.0 {
                break;
            }
            let n = (length_s / self.integration_step_s - 1e-9).ceil().max(1.0) as usize;
            let h = length_s / n as f64;
            let next = rk4_integrate(self.plant.as_ref(), &self.state.to_vector(), &applied, h, n);
            let next = State::from_vector(&next);
            if next.is_finite() {
                self.state = next;
            } else {
                report.non_finite_state = true;
            }
            report.substeps += n;
            report.substep_s = h;
            at_s = piece_end_s;
            if piece_end_s >= end_s {
                break;
            }
        }
        if valid {
            // the clock as without a delay: the requested duration, added once
            self.time_s = start_s + duration_s;
        }
        report
    }

    /// Rejects non-finite components and applies the voltage limit.
    fn condition(&self, input: PlantInput) -> (PlantInput, bool, bool) {
        let mut rejected = false;
        let mut finite_or_zero = |v: f64| {
            if v.is_finite() {
                v
            } else {
                rejected = true;
                0.0
            }
        };
        let mut applied = PlantInput {
            voltage_v: finite_or_zero(input.voltage_v),
            body_force_n: finite_or_zero(input.body_force_n),
            pitch_torque_n_m: finite_or_zero(input.pitch_torque_n_m),
        };
        let mut saturated = false;
        if let Some(limit) = self.voltage_limit_v
            && applied.voltage_v.abs() > limit
        {
            saturated = true;
            applied.voltage_v = applied.voltage_v.clamp(-limit, limit);
        }
        (applied, rejected, saturated)
    }

    pub fn state(&self) -> State {
        self.state
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Replaces the state (the clock is unchanged); a non-finite state is refused.
    pub fn set_state(&mut self, state: State) -> Result<(), SimError> {
        if state.is_finite() {
            self.state = state;
            Ok(())
        } else {
            Err(SimError(format!("state must be finite (got {state:?})")))
        }
    }

    /// Sets the clock, e.g. to restart a scenario.
    pub fn set_time_s(&mut self, time_s: f64) {
        self.time_s = time_s;
    }

    pub fn plant(&self) -> &dyn Plant {
        self.plant.as_ref()
    }

    pub fn integration_step_s(&self) -> f64 {
        self.integration_step_s
    }

    pub fn voltage_limit_v(&self) -> Option<f64> {
        self.voltage_limit_v
    }
}

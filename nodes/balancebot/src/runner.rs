//! Deterministic in-process lockstep runner: plant, controller, disturbance and logger in one
//! loop, so the same inputs give bit-identical trajectories.
//!
//! Each control period `k` (time `t_k = k·period`):
//! 1. the controller reads the plant state at `t_k` (minus any position-offset disturbance),
//! 2. its voltage, plus any voltage disturbance, and the body force / pitch torque disturbance
//!    at `t_k` are held over `[t_k, t_k + period)` while the plant integrates (RK4 substeps),
//! 3. the logger records row `k`: `t_k`, the state at `t_k` and the voltage applied over the
//!    following interval.
//!
//! The last row holds the state at the end of the run and the command the controller would
//! apply next. Open-loop runs replace the controller by a table of `(t, voltage)` rows.

use controller::Controller;
use disturbance::{Disturbance, Injected};
use plant_sim::PlantInput;
use plant_sim::simulator::Simulator;
pub use plant_sim::trajectory::{CSV_HEADER, Sample, Trajectory, push_csv_row, read_csv_columns};

/// What receives a run's samples one by one ([`run_closed_loop_each`]); an error stops the run.
pub type Sink<'a> = dyn FnMut(&Sample) -> Result<(), String> + 'a;

/// Closed-loop lockstep run of `duration_s` at `period_s` per control update.
pub fn run_closed_loop(
    simulator: &mut Simulator,
    controller: &mut dyn Controller,
    disturbance: Option<&Disturbance>,
    period_s: f64,
    duration_s: f64,
) -> Trajectory {
    let periods = (duration_s / period_s).round() as usize;
    let mut samples = Vec::with_capacity(periods + 1);
    let kept: Result<(), String> = run_closed_loop_each(
        simulator,
        controller,
        disturbance,
        period_s,
        duration_s,
        &mut |sample| {
            samples.push(*sample);
            Ok(())
        },
    );
    debug_assert!(kept.is_ok());
    Trajectory { samples }
}

/// [`run_closed_loop`] with each sample handed to `sink` as it is made instead of kept: a run
/// in memory that does not grow with its length.
pub fn run_closed_loop_each(
    simulator: &mut Simulator,
    controller: &mut dyn Controller,
    disturbance: Option<&Disturbance>,
    period_s: f64,
    duration_s: f64,
    sink: &mut Sink<'_>,
) -> Result<(), String> {
    // Integer period count: accumulating `t += period` would drift off the grid.
    let periods = (duration_s / period_s).round() as usize;
    let start_s = simulator.time_s();
    for k in 0..=periods {
        let time_s = start_s + k as f64 * period_s;
        let state = simulator.state();
        let (value, injected) = sample_disturbance(disturbance, time_s);
        // A position-reference offset moves the point the controller regulates to; the
        // controllers regulate to x = 0, so it shifts the position they see the other way.
        let mut measured = state;
        measured.position_m -= injected.position_reference_offset_m;
        let output = controller.update(&measured, period_s);
        let input = injected.applied_to(PlantInput {
            voltage_v: output.voltage_v,
            ..PlantInput::default()
        });
        let mut sample = Sample {
            time_s,
            state,
            commanded_voltage_v: output.voltage_v,
            applied_voltage_v: input.voltage_v,
            disturbance: value,
            controller_saturated: output.saturated,
            plant_saturated: false,
            rejected_non_finite_input: false,
        };
        if k < periods {
            let report = simulator.advance(input, period_s);
            sample.applied_voltage_v = report.applied_voltage_v;
            sample.plant_saturated = report.saturated;
            sample.rejected_non_finite_input = report.rejected_non_finite_input;
        }
        sink(&sample)?;
    }
    Ok(())
}

/// Open-loop run: `inputs` are `(t, voltage)` rows with increasing `t`; the voltage of row `k`
/// is held until row `k + 1`. Returns one sample per row.
pub fn run_open_loop(
    simulator: &mut Simulator,
    inputs: &[(f64, f64)],
    disturbance: Option<&Disturbance>,
) -> Trajectory {
    let mut samples = Vec::with_capacity(inputs.len());
    let kept: Result<(), String> = run_open_loop_each(simulator, inputs, disturbance, &mut |s| {
        samples.push(*s);
        Ok(())
    });
    debug_assert!(kept.is_ok());
    Trajectory { samples }
}

/// [`run_open_loop`] with each sample handed to `sink` as it is made.
pub fn run_open_loop_each(
    simulator: &mut Simulator,
    inputs: &[(f64, f64)],
    disturbance: Option<&Disturbance>,
    sink: &mut Sink<'_>,
) -> Result<(), String> {
    for (k, &(time_s, voltage_v)) in inputs.iter().enumerate() {
        let state = simulator.state();
        let (value, injected) = sample_disturbance(disturbance, time_s);
        let input = injected.applied_to(PlantInput {
            voltage_v,
            ..PlantInput::default()
        });
        let mut sample = Sample {
            time_s,
            state,
            commanded_voltage_v: voltage_v,
            applied_voltage_v: input.voltage_v,
            disturbance: value,
            controller_saturated: false,
            plant_saturated: false,
            rejected_non_finite_input: false,
        };
        if let Some(&(next_s, _)) = inputs.get(k + 1) {
            let report = simulator.advance(input, next_s - time_s);
            sample.applied_voltage_v = report.applied_voltage_v;
            sample.plant_saturated = report.saturated;
            sample.rejected_non_finite_input = report.rejected_non_finite_input;
        }
        sink(&sample)?;
    }
    Ok(())
}

fn sample_disturbance(disturbance: Option<&Disturbance>, time_s: f64) -> (f64, Injected) {
    match disturbance {
        Some(d) => {
            let value = d.value(time_s);
            (value, d.injection.inject(value))
        }
        None => (0.0, Injected::default()),
    }
}

/// Reads an open-loop input table: CSV with a header naming columns `t` and `voltage`
/// (other columns ignored), times strictly increasing and finite.
pub fn parse_input_csv(text: &str, origin: &str) -> Result<Vec<(f64, f64)>, String> {
    let columns = read_csv_columns(text, origin, &["t", "voltage"])?;
    let rows: Vec<(f64, f64)> = columns[0]
        .iter()
        .copied()
        .zip(columns[1].iter().copied())
        .collect();
    if rows.is_empty() {
        return Err(format!("{origin}: no data rows"));
    }
    if let Some(k) = rows.windows(2).position(|w| w[1].0 <= w[0].0) {
        return Err(format!(
            "{origin}: `t` must increase (got {} after {} in data row {})",
            rows[k + 1].0,
            rows[k].0,
            k + 2
        ));
    }
    Ok(rows)
}

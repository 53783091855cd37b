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
use plant_sim::simulator::Simulator;
use plant_sim::{PlantInput, State};
use std::fmt::Write as _;

/// One logged control period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub time_s: f64,
    pub state: State,
    /// Voltage the controller (or the input table) asked for, volts.
    pub commanded_voltage_v: f64,
    /// Voltage the plant integrated over the following interval (after disturbance, saturation
    /// and non-finite rejection), volts.
    pub applied_voltage_v: f64,
    /// Disturbance profile value at this instant (in the unit of its injection point).
    pub disturbance: f64,
    /// The controller's own output limit clipped its law.
    pub controller_saturated: bool,
    /// The plant's motor limit clipped the voltage.
    pub plant_saturated: bool,
    /// A non-finite input reached the plant and was replaced by zero.
    pub rejected_non_finite_input: bool,
}

/// A logged run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    pub samples: Vec<Sample>,
}

impl Trajectory {
    pub fn times_s(&self) -> Vec<f64> {
        self.samples.iter().map(|s| s.time_s).collect()
    }
    pub fn positions_m(&self) -> Vec<f64> {
        self.samples.iter().map(|s| s.state.position_m).collect()
    }
    pub fn tilts_rad(&self) -> Vec<f64> {
        self.samples.iter().map(|s| s.state.tilt_rad).collect()
    }
    pub fn applied_voltages_v(&self) -> Vec<f64> {
        self.samples.iter().map(|s| s.applied_voltage_v).collect()
    }

    /// CSV with columns `t,x,x_dot,theta,theta_dot,voltage` (SI units, project convention;
    /// `voltage` is the applied voltage). Numbers are written in Rust's shortest round-trip
    /// form, so reading them back gives the same bits.
    pub fn to_csv(&self) -> String {
        let mut out = String::with_capacity(64 * (self.samples.len() + 1));
        out.push_str("t,x,x_dot,theta,theta_dot,voltage\n");
        for s in &self.samples {
            let st = &s.state;
            let _ = writeln!(
                out,
                "{},{},{},{},{},{}",
                s.time_s,
                st.position_m,
                st.velocity_m_s,
                st.tilt_rad,
                st.tilt_rate_rad_s,
                s.applied_voltage_v
            );
        }
        out
    }
}

impl Trajectory {
    /// Reads back what [`Trajectory::to_csv`] wrote (e.g. by a plant node): the voltage column
    /// becomes both the commanded and the applied voltage; the flags are not in the CSV.
    pub fn from_csv(text: &str, origin: &str) -> Result<Trajectory, String> {
        let columns = read_csv_columns(
            text,
            origin,
            &["t", "x", "x_dot", "theta", "theta_dot", "voltage"],
        )?;
        let samples = (0..columns[0].len())
            .map(|k| Sample {
                time_s: columns[0][k],
                state: State {
                    position_m: columns[1][k],
                    velocity_m_s: columns[2][k],
                    tilt_rad: columns[3][k],
                    tilt_rate_rad_s: columns[4][k],
                },
                commanded_voltage_v: columns[5][k],
                applied_voltage_v: columns[5][k],
                disturbance: 0.0,
                controller_saturated: false,
                plant_saturated: false,
                rejected_non_finite_input: false,
            })
            .collect();
        Ok(Trajectory { samples })
    }
}

/// Closed-loop lockstep run of `duration_s` at `period_s` per control update.
pub fn run_closed_loop(
    simulator: &mut Simulator,
    controller: &mut dyn Controller,
    disturbance: Option<&Disturbance>,
    period_s: f64,
    duration_s: f64,
) -> Trajectory {
    // Integer period count: accumulating `t += period` would drift off the grid.
    let periods = (duration_s / period_s).round() as usize;
    let start_s = simulator.time_s();
    let mut samples = Vec::with_capacity(periods + 1);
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
        samples.push(sample);
    }
    Trajectory { samples }
}

/// Open-loop run: `inputs` are `(t, voltage)` rows with increasing `t`; the voltage of row `k`
/// is held until row `k + 1`. Returns one sample per row.
pub fn run_open_loop(
    simulator: &mut Simulator,
    inputs: &[(f64, f64)],
    disturbance: Option<&Disturbance>,
) -> Trajectory {
    let mut samples = Vec::with_capacity(inputs.len());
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
        samples.push(sample);
    }
    Trajectory { samples }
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

/// Reads the named columns of a CSV text with a header row (other columns ignored). Every
/// value must be a finite number; errors name the file, the line and the column.
pub fn read_csv_columns(text: &str, origin: &str, names: &[&str]) -> Result<Vec<Vec<f64>>, String> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or_else(|| {
        format!(
            "{origin}: empty file, expected a header naming the columns {}",
            names.join(",")
        )
    })?;
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    let indices = names
        .iter()
        .map(|name| {
            columns.iter().position(|c| c == name).ok_or_else(|| {
                format!(
                    "{origin}: header has no column `{name}` (columns: {})",
                    columns.join(", ")
                )
            })
        })
        .collect::<Result<Vec<usize>, String>>()?;
    let mut values = vec![Vec::new(); names.len()];
    for (index, line) in lines {
        let line_no = index + 1;
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        for ((&col, name), out) in indices.iter().zip(names).zip(values.iter_mut()) {
            let text = fields
                .get(col)
                .ok_or_else(|| format!("{origin}:{line_no}: missing column `{name}`"))?;
            let value: f64 = text
                .parse()
                .map_err(|_| format!("{origin}:{line_no}: `{name}` is not a number: '{text}'"))?;
            if !value.is_finite() {
                return Err(format!(
                    "{origin}:{line_no}: `{name}` must be finite (got {text})"
                ));
            }
            out.push(value);
        }
    }
    Ok(values)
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

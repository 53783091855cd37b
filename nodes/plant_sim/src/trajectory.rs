//! A logged run: one [`Sample`] per control period, and its CSV
//! (`t,x,x_dot,theta,theta_dot,voltage`, SI units, the project's sign convention), which the
//! in-process runner, the plant_sim node and the hardware bridge all write and `balancebot`
//! reads back. Numbers are written in Rust's shortest round-trip form, so reading them back
//! gives the same bits.

use crate::State;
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
        out.push_str(CSV_HEADER);
        for s in &self.samples {
            push_csv_row(&mut out, s);
        }
        out
    }
}

/// The header line of [`Trajectory::to_csv`].
pub const CSV_HEADER: &str = "t,x,x_dot,theta,theta_dot,voltage\n";

/// Appends `sample` as a row of [`Trajectory::to_csv`] (for a writer that streams the rows).
pub fn push_csv_row(out: &mut String, s: &Sample) {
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

/// A piece of the input as an error message quotes it: control characters (a stray CR, a NUL)
/// escaped so that the message stays one line, and cut after 60 characters.
fn shown(text: &str) -> String {
    let mut out = String::new();
    for c in text.chars().take(60) {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    if text.chars().nth(60).is_some() {
        out.push('…');
    }
    out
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
                    shown(&columns.join(", "))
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
            let value: f64 = text.parse().map_err(|_| {
                format!(
                    "{origin}:{line_no}: `{name}` is not a number: '{}'",
                    shown(text)
                )
            })?;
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

//! `balancebot margins`: each controller's loop broken at the plant input, on the plant
//! linearised at upright (the model the controllers are designed on), with its gain, phase and
//! delay margins, the closed-loop poles, and Bode and Nyquist plots.
//!
//! How each controller's law is read is in [`law`] (PD, LQR, SMC as linear laws; FLC through its
//! local slope around zero; MPC through its unconstrained law); the margins are computed in
//! [`lti`]. Two readings of the delay margin are given: the continuous one (`PM/ω_c`, the
//! classical figure python-control's margins give) and the sampled loop's, in whole control
//! periods of `plant_sim.input_delay_s`, found from the eigenvalues of the loop as the code runs it
//! (zero-order hold, the law's own discrete update) — the one a simulation with that delay
//! obeys. The sampled figure sits about half a period below the continuous one (the hold acts
//! as half a period of delay).

pub mod law;
pub mod lti;
pub mod plots;

use crate::model;
use crate::setup::Setup;
use controller::Strategy;
use law::{Basis, LinearLaw};
use lti::{LoopSystem, Margins};
use nalgebra::Complex;
use plant_sim::linearize::LinearModel;
use serde::Serialize;
use std::fmt::Write as _;

/// A complex number for JSON.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Pole {
    pub re: f64,
    pub im: f64,
}

impl From<Complex<f64>> for Pole {
    fn from(c: Complex<f64>) -> Pole {
        Pole { re: c.re, im: c.im }
    }
}

/// `L(jω)` at one frequency.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ResponsePoint {
    pub omega_rad_s: f64,
    pub re: f64,
    pub im: f64,
}

/// The sampled loop's delay margin.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SampledDelay {
    pub control_period_s: f64,
    /// The most whole control periods of input delay the sampled loop survives (`None`:
    /// unstable without delay).
    pub delay_margin_periods: Option<usize>,
    /// The same in seconds.
    pub delay_margin_s: Option<f64>,
    /// Spectral radius of the sampled closed loop with no delay, with the margin's delay
    /// and with one period more (< 1 is stable).
    pub spectral_radius: [f64; 3],
}

/// The analysis of one controller.
#[derive(Clone, Debug, Serialize)]
pub struct ControllerMargins {
    pub controller: &'static str,
    pub title: &'static str,
    pub basis: Basis,
    /// How the linear law was obtained, one sentence.
    pub basis_text: &'static str,
    /// `K` of `V = −K·[x, ẋ, θ, θ̇]` for a static law; `None` for one with states.
    pub k: Option<[f64; 4]>,
    /// Controller states of the linear law (0 for a static gain).
    pub controller_order: usize,
    /// The loop `L(s) = c·(sI − A)⁻¹·b`, row-major (plant states first).
    pub loop_a: Vec<Vec<f64>>,
    pub loop_b: Vec<f64>,
    pub loop_c: Vec<f64>,
    pub margins: Margins,
    /// Poles of the continuous closed loop, rad/s.
    pub closed_loop_poles: Vec<Pole>,
    pub sampled: SampledDelay,
    /// `L(jω)` on a logarithmic grid (the plots' data).
    pub frequency_response: Vec<ResponsePoint>,
}

/// What `balancebot margins` reports.
#[derive(Clone, Debug, Serialize)]
pub struct MarginsReport {
    pub plant: &'static str,
    pub preset: String,
    pub control_period_s: f64,
    /// `A`, `B` of the linearised plant, row-major.
    pub plant_a: [[f64; 4]; 4],
    pub plant_b: [f64; 4],
    pub controllers: Vec<ControllerMargins>,
}

/// Points of the frequency grid.
pub const GRID_POINTS: usize = 400;

/// The sampled loop is scanned up to this many periods past the continuous delay margin.
const SCAN_SLACK_PERIODS: usize = 20;

/// The analysis of one law on `model`.
pub fn analyse_law(law: &LinearLaw, model: &LinearModel) -> ControllerMargins {
    let system = law.loop_system(model);
    let margins = system.margins();
    let closed_loop_poles = sorted_poles(system.closed_loop_poles());
    let period = law.period_s;
    let scan = margins
        .delay_margin_s
        .map(|d| {
            if d.is_finite() {
                ((d / period).ceil() as usize).saturating_add(SCAN_SLACK_PERIODS)
            } else {
                SCAN_SLACK_PERIODS
            }
        })
        .unwrap_or(0)
        .min(5000);
    let periods = law.sampled_delay_margin_periods(model, scan);
    let radius = |n: usize| law.sampled_spectral_radius(model, n);
    let sampled = SampledDelay {
        control_period_s: period,
        delay_margin_periods: periods,
        delay_margin_s: periods.map(|n| n as f64 * period),
        spectral_radius: match periods {
            Some(n) => [radius(0), radius(n), radius(n + 1)],
            None => [radius(0), radius(0), radius(1)],
        },
    };
    let (from, to) = frequency_range(&system);
    let frequency_response = lti::log_space(from, to, GRID_POINTS)
        .into_iter()
        .map(|omega| {
            let l = system.response(omega);
            ResponsePoint {
                omega_rad_s: omega,
                re: l.re,
                im: l.im,
            }
        })
        .collect();
    let rows = |m: &nalgebra::DMatrix<f64>| -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
            .collect()
    };
    ControllerMargins {
        controller: law.strategy.name(),
        title: law.strategy.title(),
        basis: law.basis,
        basis_text: law.basis.describe(),
        k: law.continuous.static_k(),
        controller_order: law.continuous.order(),
        loop_a: rows(&system.a),
        loop_b: system.b.iter().copied().collect(),
        loop_c: system.c.iter().copied().collect(),
        margins,
        closed_loop_poles,
        sampled,
        frequency_response,
    }
}

fn sorted_poles(mut poles: Vec<Complex<f64>>) -> Vec<Pole> {
    poles.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
    poles.into_iter().map(Pole::from).collect()
}

/// Two decades below the slowest non-zero pole or crossover to two above the fastest.
fn frequency_range(system: &LoopSystem) -> (f64, f64) {
    let mut magnitudes: Vec<f64> = system
        .open_loop_poles()
        .into_iter()
        .chain(system.closed_loop_poles())
        .map(|p| p.norm())
        .filter(|m| *m > 1e-6 && m.is_finite())
        .collect();
    magnitudes.sort_by(f64::total_cmp);
    match (magnitudes.first(), magnitudes.last()) {
        (Some(lo), Some(hi)) => (lo / 100.0, hi * 100.0),
        _ => (1e-2, 1e3),
    }
}

/// The margins of `strategies` for `setup`.
pub fn analyse(setup: &Setup, strategies: &[Strategy]) -> Result<MarginsReport, String> {
    let model = model::linear_model(setup)?;
    let mut controllers = Vec::new();
    for &strategy in strategies {
        let law = law::linear_law(&setup.controller, strategy, &model)?;
        controllers.push(analyse_law(&law, &model));
    }
    Ok(MarginsReport {
        plant: setup.plant.model.name(),
        preset: setup.preset.clone(),
        control_period_s: setup.controller.control_period_s,
        plant_a: plant_sim::linearize::rows(&model.a),
        plant_b: [model.b[0], model.b[1], model.b[2], model.b[3]],
        controllers,
    })
}

fn optional(value: Option<f64>, digits: usize) -> String {
    match value {
        Some(v) if v.is_finite() => format!("{v:.digits$}"),
        Some(_) => "∞".into(),
        None => "—".into(),
    }
}

impl ControllerMargins {
    /// `0.52 (1/1.93)`-style gain margins: the lower and upper factors.
    pub fn gain_margin_text(&self) -> (String, String) {
        let m = &self.margins;
        (
            optional(m.lower_gain_margin, 3),
            match m.upper_gain_margin {
                Some(g) => format!("{g:.3}"),
                None if m.delay_margin_s.is_some() => "∞".into(),
                None => "—".into(),
            },
        )
    }

    /// The closed-loop poles as text, slowest first.
    pub fn poles_text(&self) -> String {
        let mut poles = self.closed_loop_poles.clone();
        poles.sort_by(|a, b| b.re.total_cmp(&a.re));
        poles
            .iter()
            .filter(|p| p.im >= 0.0)
            .map(|p| {
                if p.im.abs() < 1e-9 {
                    format!("{:.2}", p.re)
                } else {
                    format!("{:.2}±{:.2}j", p.re, p.im)
                }
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl MarginsReport {
    /// One markdown table, one row per controller, then how each law was read.
    pub fn table_markdown(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "| controller | gain margin (lower / upper) | phase margin | at | delay margin | sampled: periods of {} ms | closed-loop poles (rad/s) |",
            crate::format::trim(self.control_period_s * 1000.0)
        );
        let _ = writeln!(out, "|---|---|---|---|---|---|---|");
        for c in &self.controllers {
            let m = &c.margins;
            let (lower, upper) = c.gain_margin_text();
            let stable_note = if m.closed_loop_stable {
                String::new()
            } else if m.poles_at_zero_not_fed_back > 0 && m.delay_margin_s.is_some() {
                format!(
                    " ({} closed-loop pole(s) at 0: a state not fed back)",
                    m.poles_at_zero_not_fed_back
                )
            } else {
                " (closed loop unstable)".into()
            };
            let _ = writeln!(
                out,
                "| {}{} | {} / {} | {}° | {} rad/s | {} ms | {} | {} |",
                c.title,
                stable_note,
                lower,
                upper,
                optional(m.phase_margin_deg, 1),
                optional(m.phase_margin_omega_rad_s, 2),
                optional(m.delay_margin_s.map(|d| d * 1000.0), 2),
                c.sampled
                    .delay_margin_periods
                    .map_or("—".to_string(), |n| n.to_string()),
                c.poles_text()
            );
        }
        out
    }

    /// The sentences saying how each law was read.
    pub fn basis_markdown(&self) -> String {
        let mut out = String::new();
        for c in &self.controllers {
            let _ = writeln!(out, "- {}: {}.", c.title, c.basis_text);
        }
        out
    }

    /// Human-readable report.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "loop broken at the plant input, plant `{}` linearised at upright (preset `{}`); continuous time unless \"sampled\"\n",
            self.plant, self.preset
        );
        out.push_str(&self.table_markdown());
        let _ = writeln!(
            out,
            "\ngain margin: the factors the loop gain may drop to / rise to (an unstable plant has a lower one); delay margin: the largest pure delay at the plant input (PM/ω over the gain crossovers); sampled: the most whole control periods of plant_sim.input_delay_s the loop as run survives (zero-order hold, the law's own update)\n"
        );
        out.push_str(&self.basis_markdown());
        out
    }
}

//! The report's "Differences from the paper, and why": one function per sentence, each written
//! from what this run measured and from the model analysis, which [`Analysis::new`] computes
//! once. A sentence about a controller that was not run is left out.

use super::metrics_of;
use crate::format::{cm, eigen_list, list_and, opt_s, paper_number, sig, sig_fixed, signed, trim};
use crate::metrics::SettlingBand;
use crate::model;
use crate::paper::{self, PaperTable};
use crate::scenario::Run;
use crate::setup::{self, Choices, Setup};
use controller::Strategy;
use controller::flc::FlcConfig;
use controller::lqr::{self, LqrConfig, LqrMode};
use controller::pd::PdConfig;
use controller::smc::SmcConfig;
use disturbance::{Injection, ProfileKind};
use nalgebra::Matrix3;
use plant_sim::linearize::{self, Complex};
use plant_sim::params::PlantModel;
use std::fmt::Write as _;

/// What the sentences need beyond the runs, computed once per report.
pub struct Analysis<'a> {
    setup: &'a Setup,
    runs: &'a [Run],
    /// Open-loop eigenvalues of the configured plant, written out.
    own_eigenvalues: String,
    /// Of the paper's eq. 5 as printed.
    paper_eigenvalues: String,
    /// Of the Table-1 nonlinear model linearised.
    table1_eigenvalues: String,
    /// The LQR's gain as this run used it, how it was obtained, and its closed-loop poles.
    lqr: (String, [f64; 4], Vec<Complex>),
}

impl<'a> Analysis<'a> {
    pub fn new(setup: &'a Setup, runs: &'a [Run]) -> Result<Analysis<'a>, String> {
        let linear = model::linear_model(setup)?;
        let a5 = nalgebra::Matrix4::from_fn(|i, j| plant_sim::paper_linear::A5[i][j]);
        let table1 = setup::load(&Choices {
            plant: Some(PlantModel::Nonlinear),
            ..Choices::default()
        })
        .map_err(|e| e.to_string())
        .and_then(|s| model::linear_model(&s))?;
        let lqr_config = setup.controller.builtin::<LqrConfig>();
        let (reading, k) = match lqr_config.mode {
            LqrMode::Gain => (
                "Table 3's LQR row used directly as the gain".to_string(),
                lqr_config.gain,
            ),
            LqrMode::Weights => {
                let solution = lqr::solve_gain(&linear, &lqr_config.q_matrix(), lqr_config.r)
                    .map_err(|e| format!("LQR design: {e}"))?;
                let q: Vec<String> = lqr_config.q_diagonal.iter().map(|v| trim(*v)).collect();
                (
                    format!(
                        "The LQR gain solved for Q = diag({}), R = {}",
                        q.join(", "),
                        trim(lqr_config.r)
                    ),
                    solution.k,
                )
            }
        };
        let poles = lqr::closed_loop_eigenvalues(&linear, &k)
            .into_iter()
            .map(|c| Complex { re: c.re, im: c.im })
            .collect();
        Ok(Analysis {
            setup,
            runs,
            own_eigenvalues: eigen_list(&linearize::eigenvalues(&linear.a)),
            paper_eigenvalues: eigen_list(&linearize::eigenvalues(&a5)),
            table1_eigenvalues: eigen_list(&linearize::eigenvalues(&table1.a)),
            lqr: (reading, k, poles),
        })
    }

    fn run_of(&self, strategy: Strategy) -> Option<&'a Run> {
        self.runs.iter().find(|r| r.strategy == Some(strategy))
    }

    /// Simulated time after the disturbance onset.
    fn window_s(&self) -> f64 {
        let onset = self.runs.first().map_or(0.0, |r| r.disturbance_onset_s);
        self.setup.run.duration_s - onset
    }
}

/// Every sentence, in the report's order.
pub fn differences(a: &Analysis<'_>) -> Vec<String> {
    [
        plant(a),
        tilt_only_controllers(a),
        lqr_gain(a),
        smc_surface(a),
        impulse(a),
        settling_band(a),
        Some(table5_unit()),
        magnitudes(a),
        fuzzy_sets(a),
        actuator(a),
    ]
    .into_iter()
    .flatten()
    .collect()
}

fn paper_s(table: &PaperTable, metric: &str, strategy: Strategy) -> String {
    paper::value(table, metric, strategy)
        .map(|v| format!("{} s", trim(v)))
        .unwrap_or_default()
}

/// 1. Which plant this is, against eq. 5 and Table 1.
fn plant(a: &Analysis<'_>) -> Option<String> {
    let (own, table1, paper) = (
        &a.own_eigenvalues,
        &a.table1_eigenvalues,
        &a.paper_eigenvalues,
    );
    Some(match a.setup.plant.model {
        PlantModel::PaperLinear => format!(
            "The plant is the paper's eq. 5 as printed (open-loop eigenvalues {own} rad/s), which is not derivable from Table 1: eq. 1–2 made dimensionally consistent with Table 1's parameters linearise to {table1} rad/s, so this comparison runs on the paper's own model, with Table 3's gains mapped into balancebot's sign convention."
        ),
        PlantModel::Nonlinear => format!(
            "The plant is eq. 1–2 (dimensionally consistent form) with Table 1's parameters (linearised eigenvalues {own} rad/s), not the paper's eq. 5 ({paper} rad/s), which Table 1 does not produce; Table 3's gains do not fit this plant, so preset `{}` retunes every controller and the rows below are not Table 3's controllers.",
            a.setup.preset
        ),
    })
}

/// Whether `strategy`, one of the paper's tilt controllers, closes a position loop here.
fn position_loop_enabled(setup: &Setup, strategy: Strategy) -> bool {
    let c = &setup.controller;
    match strategy {
        Strategy::PD => c.builtin::<PdConfig>().position_loop.is_enabled(),
        Strategy::SMC => c.builtin::<SmcConfig>().position_loop.is_enabled(),
        Strategy::FLC => c.builtin::<FlcConfig>().position_loop.is_enabled(),
        _ => true,
    }
}

/// 2. The paper's tilt-only controllers, and what that does to x.
fn tilt_only_controllers(a: &Analysis<'_>) -> Option<String> {
    let tilt_controllers: Vec<Strategy> = [Strategy::PD, Strategy::SMC, Strategy::FLC]
        .into_iter()
        .filter(|s| a.run_of(*s).is_some())
        .collect();
    let tilt_only: Vec<Strategy> = tilt_controllers
        .iter()
        .copied()
        .filter(|s| !position_loop_enabled(a.setup, *s))
        .collect();
    let drifting: Vec<(Strategy, &Run)> = tilt_only
        .iter()
        .filter_map(|s| a.run_of(*s).map(|r| (*s, r)))
        .filter(|(_, r)| metrics_of(r).position.settling_time_s.is_none())
        .collect();
    if let Some((_, first)) = drifting.first() {
        let names: Vec<String> = drifting
            .iter()
            .map(|(s, _)| s.title().to_string())
            .collect();
        let ends: Vec<String> = drifting
            .iter()
            .map(|(_, r)| cm(metrics_of(r).position.steady_state_error))
            .collect();
        let papers: Vec<String> = drifting
            .iter()
            .map(|(s, _)| paper_s(&paper::TABLE_4, "settling time", *s))
            .collect();
        return Some(format!(
            "{} regulate θ alone, as in the paper (no outer position loop), so nothing brings x back after the push: x ends the run at {} (mean of the last {} s) and never settles, where Table 4 gives settling times of {} and no steady-state error.",
            list_and(&names),
            list_and(&ends),
            trim(metrics_of(first).position.options.steady_state_window_s),
            list_and(&papers)
        ));
    }
    (!tilt_controllers.is_empty() && tilt_only.is_empty()).then(|| format!(
        "Every controller of preset `{}` closes an outer position loop, which the paper's tilt-only PD, SMC and FLC do not have, so x returns to zero here because of that loop, not as the paper's controllers would.",
        a.setup.preset
    ))
}

fn slowest(values: &[Complex]) -> Option<Complex> {
    values
        .iter()
        .copied()
        .filter(|c| c.re < 0.0)
        .min_by(|a, b| a.re.abs().total_cmp(&b.re.abs()))
}

/// 3. The LQR's gain and its slowest pole.
fn lqr_gain(a: &Analysis<'_>) -> Option<String> {
    let (reading, k, poles) = &a.lqr;
    let p = slowest(poles)?;
    let run = a.run_of(Strategy::LQR)?;
    let tau = 1.0 / p.re.abs();
    let x = &metrics_of(run).position;
    let paper = paper_s(&paper::TABLE_4, "settling time", Strategy::LQR);
    let k_text = k.iter().map(|v| sig(*v, 4)).collect::<Vec<_>>().join(", ");
    Some(if x.settling_time_s.is_none() {
        format!(
            "{reading}, K = [{k_text}], gives closed-loop poles {} rad/s; the slowest, {} rad/s, has a {} s time constant, so x does not settle in the {} s after the push (it is still at {} at the end; peak {} at {} s), where Table 4 gives {paper}.",
            eigen_list(poles),
            sig(p.re, 3),
            sig(tau, 3),
            trim(a.window_s()),
            cm(x.steady_state_error),
            cm(x.peak_deviation),
            sig_fixed(x.peak_time_s, 2),
        )
    } else {
        format!(
            "{reading}, K = [{k_text}], gives closed-loop poles {} rad/s (slowest time constant {} s); x's settling time after the push is {}, where Table 4 gives {paper}.",
            eigen_list(poles),
            sig(tau, 3),
            opt_s(x.settling_time_s),
        )
    })
}

/// Roots of `k1 s³ + k2 s² + k3 s + k4`.
fn cubic_roots(k: [f64; 4]) -> Vec<Complex> {
    if k[0] == 0.0 {
        return Vec::new();
    }
    let companion = Matrix3::new(
        -k[1] / k[0],
        -k[2] / k[0],
        -k[3] / k[0],
        1.0,
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
    );
    companion
        .complex_eigenvalues()
        .iter()
        .map(|c| Complex { re: c.re, im: c.im })
        .collect()
}

/// 4. The SMC's sliding surface and how fast it brings θ back.
fn smc_surface(a: &Analysis<'_>) -> Option<String> {
    let smc = a.setup.controller.builtin::<SmcConfig>();
    let roots = cubic_roots([smc.k1, smc.k2, smc.k3, smc.k4]);
    let p = slowest(&roots)?;
    let run = a.run_of(Strategy::SMC)?;
    let tau = 1.0 / p.re.abs();
    let theta = &metrics_of(run).tilt;
    let paper = paper_s(&paper::TABLE_5, "settling time", Strategy::SMC);
    let surface = format!(
        "{} s³ + {} s² + {} s + {}",
        trim(smc.k1),
        trim(smc.k2),
        trim(smc.k3),
        trim(smc.k4)
    );
    let preset = &a.setup.preset;
    Some(if tau > a.window_s() / 4.0 {
        format!(
            "The SMC surface {surface} (preset `{preset}`) has roots {}: once the sliding mode holds, the tilt returns with a ≈ {} s time constant, so θ is still {} rad at the end of the run (settling time: {}), where Table 5 gives {paper}.",
            eigen_list(&roots),
            sig(tau, 2),
            sig(theta.steady_state_error, 2),
            opt_s(theta.settling_time_s),
        )
    } else {
        format!(
            "The SMC surface {surface} (preset `{preset}`) has roots {} (slowest time constant {} s); θ's settling time after the push is {}, where Table 5 gives {paper}.",
            eigen_list(&roots),
            sig(tau, 2),
            opt_s(theta.settling_time_s),
        )
    })
}

/// 5. How this run reads the paper's impulse.
fn impulse(a: &Analysis<'_>) -> Option<String> {
    let d = a
        .setup
        .disturbance
        .as_ref()
        .filter(|d| d.profile != ProfileKind::None)?;
    let injection = match d.injection {
        Injection::BodyForce => "a horizontal push on the body",
        Injection::PitchTorque => "a pitch torque on the body",
        Injection::Voltage => "a voltage added to the motor command",
        Injection::PositionOffset => "an offset of the position reference",
    };
    let amplitude = d.amplitude.unwrap_or(0.0);
    let mut sentence = format!(
        "The paper's \"impulse of 1 cm for 0.2 s\" (Fig. 10) does not say where it enters; this run reads it as {injection}: a {} of {} {}",
        d.profile.name(),
        trim(amplitude),
        d.injection.unit()
    );
    if let (Some(start), Some(duration)) = (d.start_s, d.duration_s) {
        let _ = write!(
            sentence,
            " for {} s from t = {} s",
            trim(duration),
            trim(start)
        );
        if d.injection == Injection::BodyForce && duration > 0.0 {
            let alpha = a.setup.plant.robot.alpha();
            let distance = amplitude * duration * duration / (2.0 * alpha);
            let _ = write!(
                sentence,
                ", the force that would move the translational mass α = {} kg by {} in {} s if nothing resisted (a position-reference pulse would leave the tilt-only PD unmoved)",
                sig(alpha, 3),
                cm(distance),
                trim(duration)
            );
        }
    }
    sentence.push('.');
    Some(sentence)
}

/// 6. The settling band and the rise time, which the paper does not define.
fn settling_band(a: &Analysis<'_>) -> Option<String> {
    let first = a.runs.first()?;
    let m = metrics_of(first);
    let options = &m.tilt.options;
    let band = match options.settling_band {
        SettlingBand::FractionOfPeak(f) => format!(
            "within {} % of its own peak deviation (e.g. ±{} rad for {}'s θ, ±{} for its x)",
            trim(f * 100.0),
            sig(m.tilt.settling_band, 2),
            first.title(),
            cm(m.position.settling_band)
        ),
        SettlingBand::Absolute(a) => format!("within ±{} of zero (signal units)", trim(a)),
    };
    Some(format!(
        "Times are measured from the disturbance onset (t = {} s): a signal has settled once it stays {band}, and its rise time runs from {} % to {} % of the peak deviation; the paper defines neither, and a band relative to the final value is undefined for a deviation that starts and ends at zero.",
        trim(first.disturbance_onset_s),
        trim(options.rise_time_limits.0 * 100.0),
        trim(options.rise_time_limits.1 * 100.0)
    ))
}

/// 7. Table 5's unit.
fn table5_unit() -> String {
    "Table 5 labels its limits in cm; they are tilt angles, and both columns here are in rad."
        .into()
}

/// 8. The tilt's magnitudes beside the paper's.
fn magnitudes(a: &Analysis<'_>) -> Option<String> {
    let peaks: Vec<String> = Strategy::PAPER
        .iter()
        .filter_map(|s| a.run_of(*s).map(|r| (*s, r)))
        .map(|(s, r)| {
            let t = &metrics_of(r).tilt;
            let theirs = |metric| {
                paper::value(&paper::TABLE_5, metric, s)
                    .map(paper_number)
                    .unwrap_or_default()
            };
            format!(
                "{} {}/{} rad (paper {}/{})",
                s.title(),
                signed(t.upper_limit, 2),
                signed(t.lower_limit, 2),
                theirs("upper limit"),
                theirs("lower limit"),
            )
        })
        .collect();
    if peaks.is_empty() {
        return None;
    }
    Some(match a.setup.plant.model {
        PlantModel::PaperLinear => format!(
            "Tables 4–5 do not follow from eq. 5 and Table 3 under any reading of the impulse tried (docs/model.md, section 6), and this report does not tune the setup towards them, so the magnitudes differ: θ's upper/lower limits are {}.",
            list_and(&peaks)
        ),
        PlantModel::Nonlinear => format!(
            "With another plant and retuned gains the magnitudes are not comparable one to one (and Tables 4–5 do not follow even from eq. 5 and Table 3, docs/model.md, section 6): θ's upper/lower limits are {}.",
            list_and(&peaks)
        ),
    })
}

/// 9. The FLC's sets, which the paper's text does not give.
fn fuzzy_sets(a: &Analysis<'_>) -> Option<String> {
    a.run_of(Strategy::FLC)?;
    let flc = a.setup.controller.builtin::<FlcConfig>();
    Some(format!(
        "The FLC's membership functions and input scaling (Fig. 7–9) are not in the text: this run uses the `{}` rule table with errors scaled by {} /rad and {} s/rad and an output scale of {} V.",
        format!("{:?}", flc.rules).to_lowercase(),
        trim(flc.error_scale_per_rad),
        trim(flc.error_rate_scale_per_rad_s),
        trim(flc.output_scale_v)
    ))
}

/// 10. The actuator limit, which the paper does not give.
fn actuator(a: &Analysis<'_>) -> Option<String> {
    let peak_v: Vec<String> = a
        .runs
        .iter()
        .map(|r| {
            format!(
                "{} {} V",
                r.title(),
                sig(metrics_of(r).voltage.peak_abs_voltage_v, 2)
            )
        })
        .collect();
    Some(format!(
        "The paper gives no actuator limit and no voltage plot; {} and the peak |V| is {}.",
        match a.setup.plant.voltage_limit() {
            Some(limit) => format!("this run saturates the motor at ±{} V", trim(limit)),
            None => "this run has none".into(),
        },
        list_and(&peak_v)
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cubic_roots_of_table_3_surface() {
        let roots = cubic_roots([3.2, 220.0, 20.0, 1.2]);
        let fast = roots.iter().map(|c| c.re).fold(0.0, f64::min);
        assert!((fast + 68.66).abs() < 0.05, "{roots:?}");
        let slow = slowest(&roots).unwrap();
        assert!((slow.re + 0.045).abs() < 0.002, "{roots:?}");
        assert!((slow.im.abs() - 0.058).abs() < 0.003, "{roots:?}");
    }
}

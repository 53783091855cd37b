//! `balancebot model`: the configured plant linearized at upright, its analysis and LQR design,
//! beside the paper's published eq. 5/6.

use crate::setup::Setup;
use controller::lqr;
use nalgebra::Matrix4;
use plant_sim::linearize::{self, Complex, LinearModel, ModelAnalysis, TransferFunction};
use plant_sim::paper_linear::{A5, B5};
use serde::Serialize;
use std::fmt::Write as _;

/// The LQR design for the configured `Q`, `R`.
#[derive(Clone, Debug, Serialize)]
pub struct LqrReport {
    /// `Q`, row-major.
    pub q: [[f64; 4]; 4],
    pub r: f64,
    /// `K` with `V = −K·[x, ẋ, θ, θ̇]`.
    pub k: [f64; 4],
    /// Frobenius norm of `AᵀP + PA − PBR⁻¹BᵀP + Q` at the solution, and relative to its terms.
    pub riccati_residual: f64,
    pub riccati_relative_residual: f64,
    pub closed_loop_eigenvalues: Vec<Complex>,
}

/// The paper's eq. 5 and eq. 6 as printed (in the paper's own coordinates).
#[derive(Clone, Debug, Serialize)]
pub struct PaperModel {
    pub a: [[f64; 4]; 4],
    pub b: [f64; 4],
    pub eigenvalues: Vec<Complex>,
    /// Eq. 6: `θ/Va = (101.8 s + 173.5)/(s³ + 2.63 s² − 82.64 s − 307.3)`, highest power first.
    pub eq6_numerator: [f64; 2],
    pub eq6_denominator: [f64; 4],
    pub mapping: &'static str,
}

/// Everything `balancebot model` prints.
#[derive(Clone, Debug, Serialize)]
pub struct ModelReport {
    pub plant: &'static str,
    pub convention: &'static str,
    #[serde(flatten)]
    pub derived: ModelAnalysis,
    pub lqr: LqrReport,
    pub paper: PaperModel,
}

const CONVENTION: &str = "state [x (m), x_dot (m/s), theta (rad, + leaning forward), theta_dot (rad/s)], input V (volts, + drives forward)";
const MAPPING: &str = "eq. 5 is printed in the paper's coordinates; balancebot uses x = x5, theta = -theta5, V = -V5 (A = T A5 T, B = -T B5, T = diag(1, 1, -1, -1)); eigenvalues and theta/V are unchanged";

/// The configured plant's model at upright.
pub fn linear_model(setup: &Setup) -> Result<LinearModel, String> {
    let plant = setup
        .plant
        .build_plant()
        .map_err(|e| format!("plant_sim: {e}"))?;
    Ok(linearize::linearize_upright(plant.as_ref()))
}

/// Linearizes the configured plant and designs the LQR for the configured `Q`, `R`.
pub fn analyse(setup: &Setup) -> Result<ModelReport, String> {
    let model = linear_model(setup)?;
    let lqr_config = setup.controller.builtin::<lqr::LqrConfig>();
    let q = lqr_config.q_matrix();
    let solution = lqr::solve_gain(&model, &q, lqr_config.r).map_err(|e| {
        format!("LQR design for controller.lqr.q_diagonal / controller.lqr.r failed: {e}")
    })?;
    let closed = lqr::closed_loop_eigenvalues(&model, &solution.k)
        .into_iter()
        .map(|c| Complex { re: c.re, im: c.im })
        .collect();
    let a5 = Matrix4::from_fn(|i, j| A5[i][j]);
    Ok(ModelReport {
        plant: setup.plant.model.name(),
        convention: CONVENTION,
        derived: linearize::analyse(&model),
        lqr: LqrReport {
            q: linearize::rows(&q),
            r: lqr_config.r,
            k: solution.k,
            riccati_residual: solution.residual,
            riccati_relative_residual: solution.relative_residual,
            closed_loop_eigenvalues: closed,
        },
        paper: PaperModel {
            a: A5,
            b: B5,
            eigenvalues: linearize::eigenvalues(&a5),
            eq6_numerator: [101.8, 173.5],
            eq6_denominator: [1.0, 2.63, -82.64, -307.3],
            mapping: MAPPING,
        },
    })
}

fn matrix_text(out: &mut String, name: &str, rows: &[[f64; 4]; 4]) {
    for (i, row) in rows.iter().enumerate() {
        let lead = if i == 0 {
            format!("{name} =")
        } else {
            String::new()
        };
        let _ = writeln!(
            out,
            "  {lead:<5} [{}]",
            row.iter()
                .map(|v| format!("{v:>11.5}"))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
}

fn vector_text(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter()
            .map(|x| format!("{x:.5}"))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

fn eigen_text(values: &[Complex]) -> String {
    let mut sorted = values.to_vec();
    sorted.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
    sorted
        .iter()
        .map(|c| {
            if c.im.abs() < 1e-9 {
                format!("{:.5}", c.re)
            } else {
                format!("{:.5}{:+.5}j", c.re, c.im)
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn polynomial_text(coefficients: &[f64]) -> String {
    let degree = coefficients.len().saturating_sub(1);
    let mut terms = Vec::new();
    for (i, c) in coefficients.iter().enumerate() {
        let power = degree - i;
        if c.abs() < 1e-12 {
            continue;
        }
        let s = match power {
            0 => String::new(),
            1 => " s".to_string(),
            p => format!(" s^{p}"),
        };
        terms.push(format!("{c:+.4}{s}"));
    }
    if terms.is_empty() {
        "0".to_string()
    } else {
        terms.join(" ")
    }
}

fn tf_text(tf: &TransferFunction) -> String {
    format!(
        "({}) / ({})",
        polynomial_text(&tf.numerator),
        polynomial_text(&tf.denominator)
    )
}

impl ModelReport {
    /// Human-readable report.
    pub fn to_text(&self) -> String {
        let d = &self.derived;
        let mut out = String::new();
        let _ = writeln!(
            out,
            "plant: {} — linearized at upright by central differences",
            self.plant
        );
        let _ = writeln!(out, "convention: {}", self.convention);
        matrix_text(&mut out, "A", &d.a);
        let _ = writeln!(out, "  B =   {}", vector_text(&d.b));
        let _ = writeln!(out, "eigenvalues of A: {}", eigen_text(&d.eigenvalues));
        let _ = writeln!(
            out,
            "controllability rank: {} of 4 ({})",
            d.controllability.rank,
            if d.controllability.is_controllable() {
                "controllable"
            } else {
                "NOT controllable"
            }
        );
        let _ = writeln!(out, "theta/V = {}", tf_text(&d.tilt_transfer_function));
        if d.tilt_transfer_function.cancelled_roots_at_zero > 0 {
            let _ = writeln!(
                out,
                "  ({} pole-zero pair(s) at s = 0 cancelled, as in eq. 6)",
                d.tilt_transfer_function.cancelled_roots_at_zero
            );
        }
        let l = &self.lqr;
        let q_diag: Vec<f64> = (0..4).map(|i| l.q[i][i]).collect();
        let _ = writeln!(
            out,
            "\nLQR for Q = diag{}, R = {}:",
            vector_text(&q_diag),
            l.r
        );
        let _ = writeln!(
            out,
            "  K = {}   (V = -K·[x, x_dot, theta, theta_dot])",
            vector_text(&l.k)
        );
        let _ = writeln!(
            out,
            "  Riccati residual: {:.3e} (relative {:.3e})",
            l.riccati_residual, l.riccati_relative_residual
        );
        let _ = writeln!(
            out,
            "  closed-loop eigenvalues: {}",
            eigen_text(&l.closed_loop_eigenvalues)
        );
        let p = &self.paper;
        let _ = writeln!(out, "\npaper, eq. 5 as printed (paper's coordinates):");
        matrix_text(&mut out, "A5", &p.a);
        let _ = writeln!(out, "  B5 =  {}", vector_text(&p.b));
        let _ = writeln!(out, "  eigenvalues of A5: {}", eigen_text(&p.eigenvalues));
        let _ = writeln!(
            out,
            "  eq. 6: theta/Va = ({}) / ({})",
            polynomial_text(&p.eq6_numerator),
            polynomial_text(&p.eq6_denominator)
        );
        let _ = writeln!(out, "  {}", p.mapping);
        out
    }
}

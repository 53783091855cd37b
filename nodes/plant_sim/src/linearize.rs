//! Numerical linearization of any plant at an operating point, and the analysis of the result.
//!
//! [`linearize`] takes central differences of [`Plant::derivative`]. The analysis helpers serve
//! `balancebot model`: eigenvalues, the controllability matrix and its numerical rank, the
//! characteristic polynomial and the `θ/V` transfer function (Faddeev–LeVerrier), with common
//! roots at `s = 0` cancelled the way the paper's eq. 6 does. Polynomials are coefficient lists,
//! highest power first.

use crate::{Plant, PlantInput, State};
use nalgebra::{Matrix4, RowVector4, Vector4};
use serde::Serialize;

/// A continuous-time linear model `ṡ = A·s + B·V` in the project's sign convention.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearModel {
    pub a: Matrix4<f64>,
    pub b: Vector4<f64>,
}

/// Relative (and, near zero, absolute) central-difference step: about the cube root of the
/// machine epsilon, which balances the `h²` truncation error against the `ε/h` rounding error.
pub const DIFFERENCE_STEP: f64 = 6e-6;

/// `A = ∂f/∂s`, `B = ∂f/∂V` of `plant` at (`at`, `input`), by central differences.
pub fn linearize(plant: &dyn Plant, at: &State, input: &PlantInput) -> LinearModel {
    let s0 = at.to_vector();
    let mut a = Matrix4::zeros();
    for j in 0..4 {
        let h = DIFFERENCE_STEP * s0[j].abs().max(1.0);
        let (mut up, mut down) = (s0, s0);
        up[j] += h;
        down[j] -= h;
        let column = (plant.derivative(&up, input) - plant.derivative(&down, input)) / (2.0 * h);
        a.set_column(j, &column);
    }
    let h = DIFFERENCE_STEP * input.voltage_v.abs().max(1.0);
    let up = PlantInput {
        voltage_v: input.voltage_v + h,
        ..*input
    };
    let down = PlantInput {
        voltage_v: input.voltage_v - h,
        ..*input
    };
    let b = (plant.derivative(&s0, &up) - plant.derivative(&s0, &down)) / (2.0 * h);
    LinearModel { a, b }
}

/// [`linearize`] at upright with no input.
pub fn linearize_upright(plant: &dyn Plant) -> LinearModel {
    linearize(plant, &State::UPRIGHT, &PlantInput::default())
}

/// A complex number `re + im·j`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Complex {
    pub re: f64,
    pub im: f64,
}

/// The eigenvalues of `a`, sorted by real part, then imaginary part.
pub fn eigenvalues(a: &Matrix4<f64>) -> Vec<Complex> {
    let mut ev: Vec<Complex> = a
        .complex_eigenvalues()
        .iter()
        .map(|z| Complex { re: z.re, im: z.im })
        .collect();
    ev.sort_by(|p, q| p.re.total_cmp(&q.re).then(p.im.total_cmp(&q.im)));
    ev
}

/// The controllability matrix `[B, A·B, A²·B, A³·B]` and its numerical rank.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Controllability {
    /// Row-major.
    pub matrix: [[f64; 4]; 4],
    /// Singular values, largest first.
    pub singular_values: Vec<f64>,
    /// Singular values below this count as zero.
    pub tolerance: f64,
    pub rank: usize,
}

impl Controllability {
    pub fn is_controllable(&self) -> bool {
        self.rank == 4
    }
}

/// Relative tolerance of the rank test: a singular value below `RANK_TOLERANCE·σ_max` is zero.
/// Loose enough for matrices from finite differences (relative error ~1e-10), far below the
/// spread of singular values of a physical model.
pub const RANK_TOLERANCE: f64 = 1e-9;

/// The controllability matrix of `model` and its rank (SVD, [`RANK_TOLERANCE`]).
pub fn controllability(model: &LinearModel) -> Controllability {
    let mut c = Matrix4::zeros();
    let mut column = model.b;
    for j in 0..4 {
        c.set_column(j, &column);
        column = model.a * column;
    }
    let mut singular_values: Vec<f64> = c.singular_values().iter().copied().collect();
    singular_values.sort_by(|p, q| q.total_cmp(p));
    let tolerance = RANK_TOLERANCE * singular_values.first().copied().unwrap_or(0.0);
    let rank = singular_values.iter().filter(|&&s| s > tolerance).count();
    Controllability {
        matrix: rows(&c),
        singular_values,
        tolerance,
        rank,
    }
}

/// A matrix as row-major nested arrays (for printing and serialization).
pub fn rows(m: &Matrix4<f64>) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m[(i, j)];
        }
    }
    out
}

/// `det(s·I − A)` and `adj(s·I − A) = Σₖ Mₖ·s^(3−k)` by Faddeev–LeVerrier.
fn faddeev_leverrier(a: &Matrix4<f64>) -> ([f64; 5], [Matrix4<f64>; 4]) {
    let n = 4;
    let mut coeffs = [0.0; 5];
    coeffs[0] = 1.0;
    let mut adj = [Matrix4::zeros(); 4];
    let mut m = Matrix4::identity();
    for k in 1..=n {
        // Mₖ = A·Mₖ₋₁ + cₖ₋₁·I with M₁ = I; cₖ = −tr(A·Mₖ)/k
        adj[k - 1] = m;
        let am = a * m;
        coeffs[k] = -am.trace() / k as f64;
        m = am + Matrix4::identity() * coeffs[k];
    }
    (coeffs, adj)
}

/// `det(s·I − A)`, highest power first (`[1, c₃, c₂, c₁, c₀]`), with coefficients at the
/// rounding-noise level (see [`COEFFICIENT_TOLERANCE`]) set to exactly zero.
pub fn characteristic_polynomial(a: &Matrix4<f64>) -> Vec<f64> {
    let mut p = faddeev_leverrier(a).0.to_vec();
    clean(&mut p);
    p
}

/// Sets coefficients that are rounding noise relative to the largest one to exactly `0.0`.
fn clean(p: &mut [f64]) {
    let scale = p.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    for c in p.iter_mut() {
        if c.abs() <= COEFFICIENT_TOLERANCE * scale {
            *c = 0.0;
        }
    }
}

/// A rational transfer function `numerator(s)/denominator(s)`, coefficients highest power first,
/// the denominator monic.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TransferFunction {
    pub numerator: Vec<f64>,
    pub denominator: Vec<f64>,
    /// How many common roots at `s = 0` were cancelled.
    pub cancelled_roots_at_zero: usize,
}

impl TransferFunction {
    /// The value at `s = re + im·j`.
    pub fn evaluate(&self, s: Complex) -> Complex {
        let num = horner(&self.numerator, s);
        let den = horner(&self.denominator, s);
        let d = den.re * den.re + den.im * den.im;
        Complex {
            re: (num.re * den.re + num.im * den.im) / d,
            im: (num.im * den.re - num.re * den.im) / d,
        }
    }
}

fn horner(p: &[f64], s: Complex) -> Complex {
    p.iter()
        .fold(Complex { re: 0.0, im: 0.0 }, |acc, &c| Complex {
            re: acc.re * s.re - acc.im * s.im + c,
            im: acc.re * s.im + acc.im * s.re,
        })
}

/// Coefficients below this fraction of the polynomial's largest are treated as zero when
/// trimming leading zeros and cancelling roots at `s = 0` (finite-difference models carry
/// ~1e-10 relative noise where the exact value is zero).
pub const COEFFICIENT_TOLERANCE: f64 = 1e-9;

/// `y/V = C·(s·I − A)⁻¹·B` for the output row `c`, with leading zero numerator coefficients
/// dropped and common roots at `s = 0` cancelled.
pub fn transfer_function(model: &LinearModel, c: &RowVector4<f64>) -> TransferFunction {
    let (den, adj) = faddeev_leverrier(&model.a);
    let mut numerator: Vec<f64> = adj.iter().map(|m| (c * m * model.b)[0]).collect();
    let mut denominator = den.to_vec();
    clean(&mut numerator);
    clean(&mut denominator);
    while numerator.len() > 1 && numerator[0] == 0.0 {
        numerator.remove(0);
    }
    let mut cancelled = 0;
    while numerator.len() > 1
        && denominator.len() > 1
        && numerator[numerator.len() - 1] == 0.0
        && denominator[denominator.len() - 1] == 0.0
    {
        numerator.pop();
        denominator.pop();
        cancelled += 1;
    }
    TransferFunction {
        numerator,
        denominator,
        cancelled_roots_at_zero: cancelled,
    }
}

/// `θ/V`: the transfer function from voltage to tilt (`C = [0, 0, 1, 0]`), as eq. 6.
pub fn tilt_transfer_function(model: &LinearModel) -> TransferFunction {
    transfer_function(model, &RowVector4::new(0.0, 0.0, 1.0, 0.0))
}

/// Everything `balancebot model` reports about a linear model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ModelAnalysis {
    /// `A`, row-major.
    pub a: [[f64; 4]; 4],
    pub b: [f64; 4],
    pub eigenvalues: Vec<Complex>,
    pub characteristic_polynomial: Vec<f64>,
    pub controllability: Controllability,
    pub tilt_transfer_function: TransferFunction,
}

/// Analyses `model`.
pub fn analyse(model: &LinearModel) -> ModelAnalysis {
    ModelAnalysis {
        a: rows(&model.a),
        b: [model.b[0], model.b[1], model.b[2], model.b[3]],
        eigenvalues: eigenvalues(&model.a),
        characteristic_polynomial: characteristic_polynomial(&model.a),
        controllability: controllability(model),
        tilt_transfer_function: tilt_transfer_function(model),
    }
}

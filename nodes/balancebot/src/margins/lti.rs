//! The loop broken at the plant input, and its classical margins.
//!
//! The loop transfer function is `L(s) = c·(s·I − A)⁻¹·b` of a strictly proper SISO state-space
//! system (plant and controller in series, see [`LoopSystem::new`]); the closed loop is `u = −y`,
//! so `1 + L(s) = det(s·I − A_cl)/det(s·I − A)` with `A_cl = A − b·c`.
//!
//! Crossovers are found as the positive real roots of two real polynomials in `w = ω²` (as
//! python-control's `stability_margins` does): `|N(jω)|² − |D(jω)|²` (where `|L| = 1`) and
//! `Im N(jω)·Re D(jω) − Re N(jω)·Im D(jω)` (where `L` is real), with `N/D = L`, `D` from the
//! loop's poles and `N = D_cl − D` from the closed loop's. Each root is then polished on the
//! frequency response itself (a bracket and regula falsi), so the reported frequencies are exact
//! to rounding whatever the conditioning of the polynomials.
//!
//! Conventions: the phase margin at a gain crossover is `arg L(jω) + 180°` in `[−180°, 180°)`
//! (python-control's); a gain margin is the factor `1/|L(jω)|` at a frequency where `L` crosses
//! the negative real axis (ω = 0 included when `L(0)` is finite). A loop around an unstable plant
//! has a lower gain margin (< 1: the gain may drop to that factor) and possibly an upper one;
//! the headline gain margin is the one closest to 1 on a log scale and the headline phase margin
//! the smallest in magnitude, as `stability_margins` returns them. The delay margin is the
//! smallest pure delay `τ` for which `L(jω)·e^{−jωτ}` passes through −1: `min (PM mod 360°)/ω`
//! over the gain crossovers, defined when the closed loop is stable.

use nalgebra::{Complex, DMatrix, DVector, RowDVector};
use serde::Serialize;

/// `L(s) = c·(s·I − a)⁻¹·b`, strictly proper.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopSystem {
    pub a: DMatrix<f64>,
    pub b: DVector<f64>,
    pub c: RowDVector<f64>,
}

/// One frequency where `|L(jω)| = 1`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GainCrossover {
    pub omega_rad_s: f64,
    /// `arg L(jω) + 180°`, in `[−180°, 180°)`.
    pub phase_margin_deg: f64,
    /// The pure delay that moves this crossing onto −1: `(PM mod 360°)/ω`, s.
    pub delay_s: f64,
}

/// One frequency where `L(jω)` is real and negative.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PhaseCrossover {
    pub omega_rad_s: f64,
    /// `1/|L(jω)|`: the loop gain factor that puts this crossing on −1.
    pub gain_margin: f64,
}

/// The margins of a loop.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Margins {
    /// The closed loop `A − b·c` has every pole in the open left half-plane.
    pub closed_loop_stable: bool,
    /// Closed-loop poles at `s = 0` that the loop does not see (a state the controller does
    /// not feed back, e.g. x without a position loop: `L` cancels them). The margins are then
    /// those of the loop that is closed; the closed loop is not strictly stable.
    pub poles_at_zero_not_fed_back: usize,
    /// Largest real part of the closed-loop poles, 1/s.
    pub closed_loop_abscissa: f64,
    pub gain_crossovers: Vec<GainCrossover>,
    pub phase_crossovers: Vec<PhaseCrossover>,
    /// The gain margin closest to 1 on a log scale (python-control's `gm`); `None` = infinite.
    pub gain_margin: Option<f64>,
    /// Its frequency (`wpc`), rad/s.
    pub gain_margin_omega_rad_s: Option<f64>,
    /// The largest crossing factor below 1 (how far the gain may drop), `None` if none.
    pub lower_gain_margin: Option<f64>,
    /// The smallest crossing factor above 1 (how far it may rise), `None` = infinite.
    pub upper_gain_margin: Option<f64>,
    /// The phase margin smallest in magnitude (python-control's `pm`), degrees; `None` when
    /// `|L|` never crosses 1.
    pub phase_margin_deg: Option<f64>,
    /// Its frequency (`wgc`), rad/s.
    pub phase_margin_omega_rad_s: Option<f64>,
    /// The largest pure delay the loop tolerates, s (`∞` when `|L|` never crosses 1, `null`
    /// in JSON); `None` when the closed loop is unstable (no margin). With poles at zero not
    /// fed back, the margin of the loop that is closed.
    pub delay_margin_s: Option<f64>,
}

impl Margins {
    /// The delay margin, `+∞` when the gain never crosses 1, `0` when the closed loop is
    /// unstable (for constraints: "at least this much").
    pub fn delay_margin_or_zero(&self) -> f64 {
        if !self.closed_loop_stable {
            return 0.0;
        }
        self.delay_margin_s.unwrap_or(0.0)
    }
}

impl LoopSystem {
    /// The order of the loop (plant and controller states).
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// `L(jω)`.
    pub fn response(&self, omega_rad_s: f64) -> Complex<f64> {
        let n = self.order();
        let m = DMatrix::<Complex<f64>>::from_fn(n, n, |i, j| {
            let diagonal = if i == j {
                Complex::new(0.0, omega_rad_s)
            } else {
                Complex::new(0.0, 0.0)
            };
            diagonal - Complex::new(self.a[(i, j)], 0.0)
        });
        let rhs = DVector::<Complex<f64>>::from_fn(n, |i, _| Complex::new(self.b[i], 0.0));
        match m.lu().solve(&rhs) {
            Some(x) => (0..n).fold(Complex::new(0.0, 0.0), |acc, i| {
                acc + Complex::new(self.c[i], 0.0) * x[i]
            }),
            // ω is a pole on the imaginary axis
            None => Complex::new(f64::INFINITY, 0.0),
        }
    }

    /// `A − b·c`: the closed loop `u = −y`.
    pub fn closed_loop_matrix(&self) -> DMatrix<f64> {
        &self.a - &self.b * &self.c
    }

    /// The loop's poles (plant and controller), in no particular order.
    pub fn open_loop_poles(&self) -> Vec<Complex<f64>> {
        eigenvalues(&self.a)
    }

    /// The closed loop's poles.
    pub fn closed_loop_poles(&self) -> Vec<Complex<f64>> {
        eigenvalues(&self.closed_loop_matrix())
    }

    /// Gain, phase and delay margins (see the module documentation).
    pub fn margins(&self) -> Margins {
        let poles = self.open_loop_poles();
        let closed = self.closed_loop_poles();
        let abscissa = closed
            .iter()
            .map(|p| p.re)
            .fold(f64::NEG_INFINITY, f64::max);
        let strictly_stable = closed.iter().all(|p| p.re < 0.0 && p.is_finite());
        let (mut den, closed_poly) = (poly_from_roots(&poles), poly_from_roots(&closed));
        let mut num: Vec<f64> = closed_poly.iter().zip(&den).map(|(c, d)| c - d).collect();
        num.pop(); // both monic of the same degree: the leading terms cancel exactly
        // common roots at s = 0 (a state the controller ignores, e.g. x without a position loop)
        let scale = |p: &[f64]| p.iter().fold(0.0_f64, |m, c| m.max(c.abs()));
        let mut cancelled = 0;
        while den.len() > 1
            && num.len() > 1
            && den[0].abs() <= 1e-9 * scale(&den)
            && num[0].abs() <= 1e-9 * scale(&num)
        {
            den.remove(0);
            num.remove(0);
            cancelled += 1;
        }
        // stable but for the cancelled poles at zero: the loop that is closed is stable
        let stable = {
            let size = closed.iter().fold(1.0_f64, |m, p| m.max(p.norm()));
            let mut by_size: Vec<&Complex<f64>> = closed.iter().collect();
            by_size.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
            by_size.iter().enumerate().all(|(i, p)| {
                (p.re < 0.0 && p.is_finite()) || (i < cancelled && p.norm() <= 1e-7 * size)
            })
        };
        let finite_at_zero = den[0].abs() > 1e-9 * scale(&den);

        // frequency scale for conditioning: geometric mean of the non-zero pole magnitudes
        // (a multiple root at zero comes out of the eigenvalue solver spread by ~√ε: those
        // are not frequencies of the loop)
        let largest = poles
            .iter()
            .chain(&closed)
            .fold(0.0_f64, |m, p| m.max(p.norm()));
        let magnitudes: Vec<f64> = poles
            .iter()
            .chain(&closed)
            .map(|p| p.norm())
            .filter(|m| *m > 1e-6 * largest)
            .collect();
        let omega_scale = if magnitudes.is_empty() {
            1.0
        } else {
            (magnitudes.iter().map(|m| m.ln()).sum::<f64>() / magnitudes.len() as f64).exp()
        };
        let scaled = |p: &[f64]| -> Vec<f64> {
            p.iter()
                .enumerate()
                .map(|(k, c)| c * omega_scale.powi(k as i32))
                .collect()
        };
        let (nr, ni) = split_at_j_omega(&scaled(&num));
        let (dr, di) = split_at_j_omega(&scaled(&den));
        let w = [0.0, 1.0];
        // |N|² − |D|² = nr² + w·ni² − dr² − w·di²
        let magnitude = poly_sub(
            &poly_add(&poly_mul(&nr, &nr), &poly_mul(&w, &poly_mul(&ni, &ni))),
            &poly_add(&poly_mul(&dr, &dr), &poly_mul(&w, &poly_mul(&di, &di))),
        );
        // Im(N·conj(D))/ω = ni·dr − nr·di
        let imaginary = poly_sub(&poly_mul(&ni, &dr), &poly_mul(&nr, &di));

        let to_omega = |w: f64| omega_scale * w.sqrt();
        let log_magnitude = |omega: f64| self.response(omega).norm().ln();
        let mut gain_omegas: Vec<f64> = positive_real_roots(&magnitude)
            .into_iter()
            .filter_map(|w| polish(&log_magnitude, to_omega(w)))
            .collect();
        dedupe(&mut gain_omegas);
        let sine_of_phase = |omega: f64| {
            let l = self.response(omega);
            l.im / l.norm()
        };
        let mut phase_omegas: Vec<f64> = positive_real_roots(&imaginary)
            .into_iter()
            .filter_map(|w| polish(&sine_of_phase, to_omega(w)))
            .collect();
        dedupe(&mut phase_omegas);
        if finite_at_zero {
            phase_omegas.insert(0, 0.0);
        }

        let gain_crossovers: Vec<GainCrossover> = gain_omegas
            .iter()
            .map(|&omega| {
                let l = self.response(omega);
                let phase_margin_deg = phase_margin_deg(l);
                let rotation = phase_margin_deg.rem_euclid(360.0).to_radians();
                GainCrossover {
                    omega_rad_s: omega,
                    phase_margin_deg,
                    delay_s: rotation / omega,
                }
            })
            .collect();
        let phase_crossovers: Vec<PhaseCrossover> = phase_omegas
            .iter()
            .filter_map(|&omega| {
                let l = if omega == 0.0 {
                    Complex::new(num[0] / den[0], 0.0)
                } else {
                    self.response(omega)
                };
                (l.re < 0.0 && l.is_finite()).then(|| PhaseCrossover {
                    omega_rad_s: omega,
                    gain_margin: 1.0 / l.norm(),
                })
            })
            .collect();

        let headline_gain = phase_crossovers
            .iter()
            .filter(|p| p.gain_margin > 0.0 && p.gain_margin.is_finite())
            .min_by(|a, b| {
                a.gain_margin
                    .ln()
                    .abs()
                    .total_cmp(&b.gain_margin.ln().abs())
            });
        let headline_phase = gain_crossovers.iter().min_by(|a, b| {
            a.phase_margin_deg
                .abs()
                .total_cmp(&b.phase_margin_deg.abs())
        });
        let lower = phase_crossovers
            .iter()
            .map(|p| p.gain_margin)
            .filter(|g| *g < 1.0)
            .fold(None, |m: Option<f64>, g| Some(m.map_or(g, |m| m.max(g))));
        let upper = phase_crossovers
            .iter()
            .map(|p| p.gain_margin)
            .filter(|g| *g > 1.0)
            .fold(None, |m: Option<f64>, g| Some(m.map_or(g, |m| m.min(g))));
        let delay = gain_crossovers
            .iter()
            .map(|g| g.delay_s)
            .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))));
        Margins {
            closed_loop_stable: strictly_stable,
            poles_at_zero_not_fed_back: if strictly_stable { 0 } else { cancelled },
            closed_loop_abscissa: abscissa,
            gain_margin: headline_gain.map(|p| p.gain_margin),
            gain_margin_omega_rad_s: headline_gain.map(|p| p.omega_rad_s),
            lower_gain_margin: lower,
            upper_gain_margin: upper,
            phase_margin_deg: headline_phase.map(|g| g.phase_margin_deg),
            phase_margin_omega_rad_s: headline_phase.map(|g| g.omega_rad_s),
            delay_margin_s: stable.then(|| delay.unwrap_or(f64::INFINITY)),
            gain_crossovers,
            phase_crossovers,
        }
    }
}

/// `arg L + 180°` in `[−180°, 180°)`, as python-control computes it.
pub fn phase_margin_deg(l: Complex<f64>) -> f64 {
    l.im.atan2(l.re).to_degrees().rem_euclid(360.0) - 180.0
}

/// QR sweeps one Schur decomposition may take (a 12 × 12 companion matrix converges in a few
/// dozen).
const MAX_SCHUR_SWEEPS: usize = 10_000;

/// Eigenvalues of a square matrix: balanced first (Parlett–Reinsch, as LAPACK's `dgeev` does
/// and python-control's roots get), then a Schur decomposition with a bounded number of QR
/// sweeps. nalgebra's `complex_eigenvalues` sweeps until it converges, and on the unbalanced
/// companion matrix of some random loops it ran for many minutes (found by the random-loop
/// test in tests/margins.rs, which hung a CI run). NaN for each eigenvalue if no attempt
/// converges, which no caller takes for a root.
pub fn eigenvalues(m: &DMatrix<f64>) -> Vec<Complex<f64>> {
    if m.nrows() == 0 {
        return Vec::new();
    }
    let mut balanced = m.clone();
    nalgebra::linalg::balancing::balance_parlett_reinsch(&mut balanced);
    for (matrix, eps) in [
        (&balanced, f64::EPSILON),
        (&balanced, 1e3 * f64::EPSILON),
        (m, f64::EPSILON),
    ] {
        if let Some(schur) = nalgebra::linalg::Schur::try_new(matrix.clone(), eps, MAX_SCHUR_SWEEPS)
        {
            return schur.complex_eigenvalues().iter().copied().collect();
        }
    }
    vec![Complex::new(f64::NAN, f64::NAN); m.nrows()]
}

/// The monic polynomial with these roots (conjugate pairs expected), lowest power first.
pub fn poly_from_roots(roots: &[Complex<f64>]) -> Vec<f64> {
    let mut p = vec![Complex::new(1.0, 0.0)];
    for r in roots {
        let mut next = vec![Complex::new(0.0, 0.0); p.len() + 1];
        for (k, c) in p.iter().enumerate() {
            next[k + 1] += c;
            next[k] -= c * r;
        }
        p = next;
    }
    p.into_iter().map(|c| c.re).collect()
}

/// `p(jω) = r(ω²) + j·ω·i(ω²)`: the real polynomials `r`, `i` in `w = ω²` (lowest first).
fn split_at_j_omega(p: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut real = Vec::new();
    let mut imaginary = Vec::new();
    for (k, &c) in p.iter().enumerate() {
        // j^k = (−1)^(k/2) for even k, j·(−1)^((k−1)/2) for odd k
        let sign = if (k / 2) % 2 == 0 { 1.0 } else { -1.0 };
        if k % 2 == 0 {
            real.push(sign * c);
        } else {
            imaginary.push(sign * c);
        }
    }
    (real, imaginary)
}

fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

fn poly_add(a: &[f64], b: &[f64]) -> Vec<f64> {
    (0..a.len().max(b.len()))
        .map(|k| a.get(k).unwrap_or(&0.0) + b.get(k).unwrap_or(&0.0))
        .collect()
}

fn poly_sub(a: &[f64], b: &[f64]) -> Vec<f64> {
    (0..a.len().max(b.len()))
        .map(|k| a.get(k).unwrap_or(&0.0) - b.get(k).unwrap_or(&0.0))
        .collect()
}

/// The roots of `p` (lowest power first) that are real and positive, by the eigenvalues of its
/// companion matrix; near-real ones are kept (polishing decides).
fn positive_real_roots(p: &[f64]) -> Vec<f64> {
    let scale = p.iter().fold(0.0_f64, |m, c| m.max(c.abs()));
    if scale == 0.0 {
        return Vec::new();
    }
    let mut p: Vec<f64> = p.to_vec();
    while p.len() > 1 && p[p.len() - 1].abs() <= 1e-13 * scale {
        p.pop();
    }
    // roots at zero are not positive
    while p.len() > 1 && p[0] == 0.0 {
        p.remove(0);
    }
    let degree = p.len() - 1;
    if degree == 0 {
        return Vec::new();
    }
    let lead = p[degree];
    let companion = DMatrix::<f64>::from_fn(degree, degree, |i, j| {
        if i == 0 {
            -p[degree - 1 - j] / lead
        } else if i == j + 1 {
            1.0
        } else {
            0.0
        }
    });
    eigenvalues(&companion)
        .into_iter()
        .filter(|z| z.re > 0.0 && z.im.abs() <= 1e-4 * z.re && z.re.is_finite())
        .map(|z| z.re)
        .collect()
}

/// A root of `f` near `omega`: a sign change is searched in widening brackets, then closed by
/// regula falsi (Illinois); a root where `f` touches zero without changing sign is kept when
/// `f` is zero to rounding there. `None` for a spurious candidate.
fn polish(f: &dyn Fn(f64) -> f64, omega: f64) -> Option<f64> {
    if !(omega.is_finite() && omega > 0.0) {
        return None;
    }
    let f0 = f(omega);
    if f0 == 0.0 {
        return Some(omega);
    }
    let mut delta = 1e-9;
    while delta < 0.5 {
        let (lo, hi) = (omega * (1.0 - delta), omega * (1.0 + delta));
        let (flo, fhi) = (f(lo), f(hi));
        if flo.is_finite() && fhi.is_finite() {
            if flo.signum() != f0.signum() {
                return Some(illinois(f, lo, omega, flo, f0));
            }
            if fhi.signum() != f0.signum() {
                return Some(illinois(f, omega, hi, f0, fhi));
            }
        }
        delta *= 4.0;
    }
    (f0.abs() < 1e-10).then_some(omega)
}

fn illinois(f: &dyn Fn(f64) -> f64, mut a: f64, mut b: f64, mut fa: f64, mut fb: f64) -> f64 {
    let mut side = 0;
    for _ in 0..200 {
        if (b - a).abs() <= 4.0 * f64::EPSILON * b.abs() {
            break;
        }
        let c = (a * fb - b * fa) / (fb - fa);
        let c = if c > a.min(b) && c < a.max(b) {
            c
        } else {
            0.5 * (a + b)
        };
        let fc = f(c);
        if fc == 0.0 {
            return c;
        }
        if fc.signum() == fb.signum() {
            b = c;
            fb = fc;
            if side == -1 {
                fa *= 0.5;
            }
            side = -1;
        } else {
            a = c;
            fa = fc;
            if side == 1 {
                fb *= 0.5;
            }
            side = 1;
        }
    }
    if fa.abs() < fb.abs() { a } else { b }
}

fn dedupe(values: &mut Vec<f64>) {
    values.sort_by(f64::total_cmp);
    values.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * b.abs().max(1e-12));
}

/// Logarithmically spaced frequencies from `from` to `to` (inclusive), `count ≥ 2`.
pub fn log_space(from: f64, to: f64, count: usize) -> Vec<f64> {
    let count = count.max(2);
    let (a, b) = (from.ln(), to.ln());
    (0..count)
        .map(|k| (a + (b - a) * k as f64 / (count - 1) as f64).exp())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `L(s) = k/(s·(s + 1)·(s + 2))` in controllable form.
    fn third_order(k: f64) -> LoopSystem {
        // s³ + 3 s² + 2 s
        LoopSystem {
            a: DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, -2.0, -3.0]),
            b: DVector::from_column_slice(&[0.0, 0.0, 1.0]),
            c: RowDVector::from_row_slice(&[k, 0.0, 0.0]),
        }
    }

    #[test]
    fn textbook_third_order_loop() {
        // phase crossover at ω = √2 where |L| = k/6: gain margin 6/k
        let m = third_order(1.0).margins();
        assert!(m.closed_loop_stable);
        assert_eq!(m.phase_crossovers.len(), 1);
        assert!((m.phase_crossovers[0].omega_rad_s - 2f64.sqrt()).abs() < 1e-12);
        assert!((m.gain_margin.unwrap() - 6.0).abs() < 1e-10);
        assert_eq!(m.upper_gain_margin, m.gain_margin);
        assert_eq!(m.lower_gain_margin, None);
        // |L(jω)| = 1 ⇔ ω²(ω² + 1)(ω² + 4) = 1
        let wc = m.phase_margin_omega_rad_s.unwrap();
        let w2 = wc * wc;
        assert!((w2 * (w2 + 1.0) * (w2 + 4.0) - 1.0).abs() < 1e-12);
        let pm = 180.0 - 90.0 - wc.atan().to_degrees() - (wc / 2.0).atan().to_degrees();
        assert!((m.phase_margin_deg.unwrap() - pm).abs() < 1e-9);
        assert!((m.delay_margin_s.unwrap() - pm.to_radians() / wc).abs() < 1e-12);
        // k = 6 puts the loop on the edge, beyond it is unstable with no delay margin
        let m = third_order(7.0).margins();
        assert!(!m.closed_loop_stable);
        assert_eq!(m.delay_margin_s, None);
    }

    #[test]
    fn roots_of_a_polynomial_in_w() {
        // (w − 2)(w − 5)(w + 1) = w³ − 6 w² + 3 w + 10
        let mut roots = positive_real_roots(&[10.0, 3.0, -6.0, 1.0]);
        roots.sort_by(f64::total_cmp);
        assert_eq!(roots.len(), 2);
        assert!((roots[0] - 2.0).abs() < 1e-12 && (roots[1] - 5.0).abs() < 1e-12);
    }
}

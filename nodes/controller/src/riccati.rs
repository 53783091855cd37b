//! Algebraic Riccati equations for LQR design — the paper's eq. 25 and its discrete-time twin —
//! plus zero-order-hold discretisation, for any number of states `n` and inputs `m`.
//!
//! nalgebra has no Riccati solver, so this module provides one:
//!
//! - **CARE** `AᵀP + PA − PBR⁻¹BᵀP + Q = 0` (eq. 25): the matrix sign function of the Hamiltonian
//!   `H = [[A, −BR⁻¹Bᵀ], [−Q, −Aᵀ]]` (Newton iteration `Z ← (Z/c + c·Z⁻¹)/2` with determinant
//!   scaling `c = |det Z|^{1/2n}`) gives the stable invariant subspace `[I; P]` of `H`, hence `P`;
//!   Newton–Kleinman steps (each a Lyapunov solve) then polish `P` to machine precision.
//! - **DARE** `AᵀPA − P − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q = 0`: the structured doubling algorithm,
//!   polished by Hewer's Newton iteration (each step a discrete Lyapunov solve).
//! - [`discretize_zoh`]: `[[A_d, B_d], [0, I]] = exp([[A, B], [0, 0]]·dt)`.
//!
//! Lyapunov equations are solved as one Kronecker-product linear system of size `n²`, which is
//! exact and robust for the small `n` of a balancing robot (`n = 4`) but costs `O(n⁶)`: fine up
//! to a few tens of states.
//!
//! Inputs are checked first, so that a bad design problem gets a clear error rather than a
//! wrong gain: non-finite entries, mismatched shapes, `Q` not symmetric positive semidefinite,
//! `R` not symmetric positive definite, `(A, B)` not stabilisable and `(Q, A)` not detectable
//! (PBH rank tests on the unstable eigenvalues of `A`). The solution is checked last: the
//! closed loop `A − BK` must be stable and the residual small.

use nalgebra::{Complex, DMatrix};
use std::fmt;

/// Relative residual above which a solution is rejected as not converged.
const ACCEPT_RELATIVE_RESIDUAL: f64 = 1e-8;
const SIGN_MAX_ITERATIONS: usize = 100;
const SDA_MAX_ITERATIONS: usize = 100;
const NEWTON_MAX_STEPS: usize = 20;

/// Why a Riccati equation could not be solved.
#[derive(Clone, Debug, PartialEq)]
pub enum RiccatiError {
    /// The matrices do not have the shapes `A: n×n, B: n×m, Q: n×n, R: m×m`.
    DimensionMismatch(String),
    /// A matrix holds NaN or ±∞.
    NonFinite(&'static str),
    /// `Q` is not symmetric positive semidefinite.
    QNotPositiveSemidefinite { min_eigenvalue: f64 },
    /// `R` is not symmetric positive definite.
    RNotPositiveDefinite { min_eigenvalue: f64 },
    /// A mode of `A` that is not asymptotically stable cannot be moved by `B`.
    NotStabilisable { eigenvalue: Complex<f64> },
    /// A mode of `A` that is not asymptotically stable is invisible to the cost `Q`, so no
    /// stabilising solution exists.
    NotDetectable { eigenvalue: Complex<f64> },
    /// The iteration found no stabilising solution (e.g. Hamiltonian eigenvalues on or too near
    /// the imaginary axis / unit circle, or a singular step).
    NoStabilisingSolution(String),
    /// The iteration stopped before the residual was small enough.
    NotConverged {
        iterations: usize,
        relative_residual: f64,
    },
}

impl fmt::Display for RiccatiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RiccatiError::DimensionMismatch(what) => {
                write!(f, "matrix shapes do not match: {what}")
            }
            RiccatiError::NonFinite(which) => write!(f, "matrix {which} holds a non-finite entry"),
            RiccatiError::QNotPositiveSemidefinite { min_eigenvalue } => write!(
                f,
                "Q must be symmetric positive semidefinite (smallest eigenvalue {min_eigenvalue:e})"
            ),
            RiccatiError::RNotPositiveDefinite { min_eigenvalue } => write!(
                f,
                "R must be symmetric positive definite (smallest eigenvalue {min_eigenvalue:e})"
            ),
            RiccatiError::NotStabilisable { eigenvalue } => write!(
                f,
                "(A, B) is not stabilisable: the mode at {:.6} {:+.6}j cannot be controlled",
                eigenvalue.re, eigenvalue.im
            ),
            RiccatiError::NotDetectable { eigenvalue } => write!(
                f,
                "(Q, A) is not detectable: the mode at {:.6} {:+.6}j carries no cost in Q",
                eigenvalue.re, eigenvalue.im
            ),
            RiccatiError::NoStabilisingSolution(why) => write!(f, "no stabilising solution: {why}"),
            RiccatiError::NotConverged {
                iterations,
                relative_residual,
            } => write!(
                f,
                "did not converge after {iterations} iterations (relative residual {relative_residual:e})"
            ),
        }
    }
}

impl std::error::Error for RiccatiError {}

/// A solved Riccati equation.
#[derive(Clone, Debug, PartialEq)]
pub struct RiccatiSolution {
    /// The stabilising solution `P` (symmetric positive semidefinite), `n×n`.
    pub p: DMatrix<f64>,
    /// The optimal gain, `m×n`: `R⁻¹BᵀP` (CARE) or `(R + BᵀPB)⁻¹BᵀPA` (DARE); `u = −K·x`.
    pub k: DMatrix<f64>,
    /// Frobenius norm of the equation's residual at `P`.
    pub residual: f64,
    /// `residual` divided by the sum of the Frobenius norms of the equation's terms.
    pub relative_residual: f64,
}

/// `R⁻¹` by Cholesky, which also proves `R` positive definite (both equations need it).
fn positive_definite_inverse(r: &DMatrix<f64>) -> Result<DMatrix<f64>, RiccatiError> {
    r.clone()
        .cholesky()
        .map(|c| c.inverse())
        .ok_or(RiccatiError::RNotPositiveDefinite {
            min_eigenvalue: min_symmetric_eigenvalue(r),
        })
}

/// Solves the continuous algebraic Riccati equation `AᵀP + PA − PBR⁻¹BᵀP + Q = 0`.
pub fn solve_care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<RiccatiSolution, RiccatiError> {
    let n = a.nrows();
    check_inputs(a, b, q, r)?;
    let r_inv = positive_definite_inverse(r)?;
    check_pbh(a, b, q, |lambda| lambda.re >= -stability_margin(a))?;
    let g = b * &r_inv * b.transpose();

    let mut hamiltonian = DMatrix::<f64>::zeros(2 * n, 2 * n);
    hamiltonian.view_mut((0, 0), (n, n)).copy_from(a);
    hamiltonian.view_mut((0, n), (n, n)).copy_from(&(-&g));
    hamiltonian.view_mut((n, 0), (n, n)).copy_from(&(-q));
    hamiltonian
        .view_mut((n, n), (n, n))
        .copy_from(&(-a.transpose()));
    let w = matrix_sign(hamiltonian)?;

    // The stable invariant subspace of H is the null space of sign(H) + I, and it is spanned by
    // [I; P]: (W + I)·[I; P] = 0 gives the overdetermined system [W12; W22 + I]·P = −[W11 + I; W21].
    let identity = DMatrix::<f64>::identity(n, n);
    let mut lhs = DMatrix::<f64>::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&w.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(w.view((n, n), (n, n)) + &identity));
    let mut rhs = DMatrix::<f64>::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(w.view((0, 0), (n, n)) + &identity)));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-w.view((n, 0), (n, n))));
    let p = lhs
        .svd(true, true)
        .solve(&rhs, f64::EPSILON * 2.0 * n as f64)
        .map_err(|e| RiccatiError::NoStabilisingSolution(format!("subspace solve failed: {e}")))?;
    let p = symmetrize(&p);

    // Newton–Kleinman: P⁺ solves (A − GP)ᵀP⁺ + P⁺(A − GP) = −(Q + PGP). Quadratically convergent
    // from a stabilising P, so a couple of steps take the sign-function result to round-off.
    let residual_of = |p: &DMatrix<f64>| care_residual(a, &g, q, p);
    let mut best = p;
    let (mut best_res, mut best_rel) = residual_of(&best);
    for _ in 0..NEWTON_MAX_STEPS {
        let closed = a - &g * &best;
        let constant = q + &best * &g * &best;
        let Some(next) = solve_lyapunov(&closed, &constant) else {
            break;
        };
        let next = symmetrize(&next);
        let (res, rel) = residual_of(&next);
        if res.is_nan() || res >= best_res {
            break;
        }
        let gain = best_res / res.max(f64::MIN_POSITIVE);
        best = next;
        best_res = res;
        best_rel = rel;
        if gain < 2.0 {
            break;
        }
    }

    let k = &r_inv * b.transpose() * &best;
    let closed = a - b * &k;
    let worst = closed
        .complex_eigenvalues()
        .iter()
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max);
    if worst.is_nan() || worst >= 0.0 {
        return Err(RiccatiError::NoStabilisingSolution(format!(
            "A − BK has an eigenvalue with real part {worst:e}"
        )));
    }
    accept(best, k, best_res, best_rel, SIGN_MAX_ITERATIONS)
}

/// Solves the discrete algebraic Riccati equation
/// `AᵀPA − P − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q = 0`.
pub fn solve_dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<RiccatiSolution, RiccatiError> {
    let n = a.nrows();
    check_inputs(a, b, q, r)?;
    let r_inv = positive_definite_inverse(r)?;
    check_pbh(a, b, q, |lambda| lambda.norm() >= 1.0 - stability_margin(a))?;

    // Structured doubling (SDA-I): H_k converges quadratically to the stabilising P.
    let identity = DMatrix::<f64>::identity(n, n);
    let mut ak = a.clone();
    let mut gk = b * &r_inv * b.transpose();
    let mut hk = q.clone();
    let mut converged = false;
    for _ in 0..SDA_MAX_ITERATIONS {
        let w = (&identity + &gk * &hk).lu();
        let (Some(w_a), Some(w_g)) = (w.solve(&ak), w.solve(&gk)) else {
            return Err(RiccatiError::NoStabilisingSolution(
                "singular step in the doubling iteration".into(),
            ));
        };
        let h_next = symmetrize(&(&hk + ak.transpose() * &hk * &w_a));
        let g_next = symmetrize(&(&gk + &ak * &w_g * ak.transpose()));
        let a_next = &ak * &w_a;
        let change = (&h_next - &hk).norm();
        let scale = h_next.norm();
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if !hk.iter().all(|v| v.is_finite()) {
            return Err(RiccatiError::NoStabilisingSolution(
                "the doubling iteration diverged".into(),
            ));
        }
        if change <= 1e-14 * scale.max(f64::MIN_POSITIVE) {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(RiccatiError::NoStabilisingSolution(
            "the doubling iteration did not settle (eigenvalues near the unit circle?)".into(),
        ));
    }

    // Hewer's Newton step: P⁺ = (A − BK)ᵀP⁺(A − BK) + Q + KᵀRK with K from P.
    let dare_gain = |p: &DMatrix<f64>| -> Option<DMatrix<f64>> {
        (r + b.transpose() * p * b)
            .cholesky()
            .map(|c| c.solve(&(b.transpose() * p * a)))
    };
    let mut best = hk;
    let (mut best_res, mut best_rel) = dare_residual(a, b, q, r, &best);
    for _ in 0..NEWTON_MAX_STEPS {
        let Some(k) = dare_gain(&best) else { break };
        let closed = a - b * &k;
        let constant = q + k.transpose() * r * &k;
        let Some(next) = solve_discrete_lyapunov(&closed, &constant) else {
            break;
        };
        let next = symmetrize(&next);
        let (res, rel) = dare_residual(a, b, q, r, &next);
        if res.is_nan() || res >= best_res {
            break;
        }
        let gain = best_res / res.max(f64::MIN_POSITIVE);
        best = next;
        best_res = res;
        best_rel = rel;
        if gain < 2.0 {
            break;
        }
    }

    let k = dare_gain(&best).ok_or_else(|| {
        RiccatiError::NoStabilisingSolution("R + BᵀPB is not positive definite".into())
    })?;
    let radius = (a - b * &k)
        .complex_eigenvalues()
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max);
    if radius.is_nan() || radius >= 1.0 {
        return Err(RiccatiError::NoStabilisingSolution(format!(
            "A − BK has spectral radius {radius}"
        )));
    }
    accept(best, k, best_res, best_rel, SDA_MAX_ITERATIONS)
}

/// The last checks shared by both solvers: `P` positive semidefinite and the residual small.
fn accept(
    p: DMatrix<f64>,
    k: DMatrix<f64>,
    residual: f64,
    relative_residual: f64,
    iterations: usize,
) -> Result<RiccatiSolution, RiccatiError> {
    check_solution_psd(&p)?;
    if relative_residual.is_nan() || relative_residual > ACCEPT_RELATIVE_RESIDUAL {
        return Err(RiccatiError::NotConverged {
            iterations,
            relative_residual,
        });
    }
    Ok(RiccatiSolution {
        p,
        k,
        residual,
        relative_residual,
    })
}

/// Zero-order-hold discretisation of `ẋ = Ax + Bu` over `dt`: returns `(A_d, B_d)` with
/// `x[k+1] = A_d·x[k] + B_d·u[k]`.
pub fn discretize_zoh(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    dt_s: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let m = b.ncols();
    let mut augmented = DMatrix::<f64>::zeros(n + m, n + m);
    augmented.view_mut((0, 0), (n, n)).copy_from(&(a * dt_s));
    augmented.view_mut((0, n), (n, m)).copy_from(&(b * dt_s));
    let e = augmented.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

/// Solves the Lyapunov equation `AᵀX + XA + C = 0`; `None` when it is singular (`A` has two
/// eigenvalues summing to zero).
pub fn solve_lyapunov(a: &DMatrix<f64>, c: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let identity = DMatrix::<f64>::identity(n, n);
    let at = a.transpose();
    // column-major vec: vec(AᵀX) = (I ⊗ Aᵀ)·vec X, vec(XA) = (Aᵀ ⊗ I)·vec X
    let system = identity.kronecker(&at) + at.kronecker(&identity);
    let rhs = DMatrix::from_column_slice(n * n, 1, (-c).as_slice());
    let x = system.lu().solve(&rhs)?;
    Some(DMatrix::from_column_slice(n, n, x.as_slice()))
}

/// Solves the discrete Lyapunov equation `X = AᵀXA + C`; `None` when it is singular.
pub fn solve_discrete_lyapunov(a: &DMatrix<f64>, c: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let at = a.transpose();
    let system = DMatrix::<f64>::identity(n * n, n * n) - at.kronecker(&at);
    let rhs = DMatrix::from_column_slice(n * n, 1, c.as_slice());
    let x = system.lu().solve(&rhs)?;
    Some(DMatrix::from_column_slice(n, n, x.as_slice()))
}

/// `(‖AᵀP + PA − PBR⁻¹BᵀP + Q‖_F, relative)` for any candidate `P`.
pub fn care_residual_of(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Option<(f64, f64)> {
    let r_inv = r.clone().try_inverse()?;
    let g = b * r_inv * b.transpose();
    Some(care_residual(a, &g, q, p))
}

/// `(‖AᵀPA − P − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q‖_F, relative)` for any candidate `P`.
pub fn dare_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> (f64, f64) {
    let atpa = a.transpose() * p * a;
    let btpa = b.transpose() * p * a;
    let Some(middle) = (r + b.transpose() * p * b).try_inverse() else {
        return (f64::INFINITY, f64::INFINITY);
    };
    let correction = btpa.transpose() * middle * &btpa;
    let res = (&atpa - p - &correction + q).norm();
    let scale = atpa.norm() + p.norm() + correction.norm() + q.norm();
    (res, relative(res, scale))
}

fn care_residual(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    q: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> (f64, f64) {
    let atp = a.transpose() * p;
    let pgp = p * g * p;
    let res = (&atp + atp.transpose() - &pgp + q).norm();
    let scale = 2.0 * atp.norm() + pgp.norm() + q.norm();
    (res, relative(res, scale))
}

fn relative(residual: f64, scale: f64) -> f64 {
    if scale > 0.0 {
        residual / scale
    } else {
        residual
    }
}

fn symmetrize(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

fn min_symmetric_eigenvalue(m: &DMatrix<f64>) -> f64 {
    symmetrize(m).symmetric_eigenvalues().min()
}

/// Tolerance for "on the stability boundary", scaled to `A`.
fn stability_margin(a: &DMatrix<f64>) -> f64 {
    1e-10 * (1.0 + a.norm())
}

fn check_inputs(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(), RiccatiError> {
    let n = a.nrows();
    let m = b.ncols();
    let shape = |mat: &DMatrix<f64>| format!("{}×{}", mat.nrows(), mat.ncols());
    if n == 0
        || a.ncols() != n
        || b.nrows() != n
        || m == 0
        || q.shape() != (n, n)
        || r.shape() != (m, m)
    {
        return Err(RiccatiError::DimensionMismatch(format!(
            "need A n×n, B n×m, Q n×n, R m×m; got A {}, B {}, Q {}, R {}",
            shape(a),
            shape(b),
            shape(q),
            shape(r)
        )));
    }
    for (name, mat) in [("A", a), ("B", b), ("Q", q), ("R", r)] {
        if !mat.iter().all(|v| v.is_finite()) {
            return Err(RiccatiError::NonFinite(name));
        }
    }
    let asymmetry =
        |mat: &DMatrix<f64>| (mat - mat.transpose()).norm() > 1e-12 * (1.0 + mat.norm());
    if asymmetry(q) {
        return Err(RiccatiError::QNotPositiveSemidefinite {
            min_eigenvalue: f64::NAN,
        });
    }
    let q_min = min_symmetric_eigenvalue(q);
    if q_min < -1e-12 * (1.0 + q.norm()) {
        return Err(RiccatiError::QNotPositiveSemidefinite {
            min_eigenvalue: q_min,
        });
    }
    let r_min = min_symmetric_eigenvalue(r);
    if asymmetry(r) || r_min.is_nan() || r_min <= 0.0 {
        return Err(RiccatiError::RNotPositiveDefinite {
            min_eigenvalue: r_min,
        });
    }
    Ok(())
}

/// PBH tests on every eigenvalue of `A` that `needs_care` selects (the not-stable ones):
/// `[A − λI, B]` must have full row rank (stabilisable) and `[A − λI; Q]` full column rank
/// (detectable, as `Q` and `Q^{1/2}` share their null space).
fn check_pbh(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    needs_care: impl Fn(Complex<f64>) -> bool,
) -> Result<(), RiccatiError> {
    let n = a.nrows();
    let m = b.ncols();
    let to_complex = |mat: &DMatrix<f64>| mat.map(|v| Complex::new(v, 0.0));
    let (ac, bc, qc) = (to_complex(a), to_complex(b), to_complex(q));
    let scale = 1.0 + a.norm() + b.norm() + q.norm();
    for lambda in a.complex_eigenvalues().iter().copied() {
        if !needs_care(lambda) {
            continue;
        }
        let shifted = &ac - DMatrix::<Complex<f64>>::identity(n, n) * lambda;
        let mut controllability = DMatrix::<Complex<f64>>::zeros(n, n + m);
        controllability.view_mut((0, 0), (n, n)).copy_from(&shifted);
        controllability.view_mut((0, n), (n, m)).copy_from(&bc);
        if smallest_singular_value(controllability) <= 1e-9 * scale {
            return Err(RiccatiError::NotStabilisable { eigenvalue: lambda });
        }
        let mut observability = DMatrix::<Complex<f64>>::zeros(2 * n, n);
        observability.view_mut((0, 0), (n, n)).copy_from(&shifted);
        observability.view_mut((n, 0), (n, n)).copy_from(&qc);
        if smallest_singular_value(observability) <= 1e-9 * scale {
            return Err(RiccatiError::NotDetectable { eigenvalue: lambda });
        }
    }
    Ok(())
}

/// The `min(rows, cols)`-th singular value (the one that measures rank deficiency).
fn smallest_singular_value(mat: DMatrix<Complex<f64>>) -> f64 {
    mat.singular_values()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
}

fn check_solution_psd(p: &DMatrix<f64>) -> Result<(), RiccatiError> {
    let min = min_symmetric_eigenvalue(p);
    if min < -1e-9 * (1.0 + p.norm()) {
        return Err(RiccatiError::NoStabilisingSolution(format!(
            "P is not positive semidefinite (smallest eigenvalue {min:e})"
        )));
    }
    Ok(())
}

/// The matrix sign function by the scaled Newton iteration. An eigenvalue on (or numerically
/// at) the imaginary axis makes it fail, which for a Hamiltonian means no stabilising solution.
fn matrix_sign(mut z: DMatrix<f64>) -> Result<DMatrix<f64>, RiccatiError> {
    let dim = z.nrows();
    let mut settled = 0;
    for _ in 0..SIGN_MAX_ITERATIONS {
        let lu = z.clone().lu();
        let log_abs_det: f64 = (0..dim).map(|i| lu.u()[(i, i)].abs().ln()).sum();
        let Some(inverse) = lu.try_inverse() else {
            return Err(RiccatiError::NoStabilisingSolution(
                "the Hamiltonian has an eigenvalue at zero".into(),
            ));
        };
        // Determinant scaling makes the early iterations contract quickly; switched off near
        // convergence, where it would only perturb the quadratic phase.
        let c = if settled == 0 && log_abs_det.is_finite() {
            (log_abs_det / dim as f64).exp()
        } else {
            1.0
        };
        let next = (&z / c + inverse * c) * 0.5;
        if !next.iter().all(|v| v.is_finite()) {
            return Err(RiccatiError::NoStabilisingSolution(
                "the sign iteration diverged (Hamiltonian eigenvalues near the imaginary axis)"
                    .into(),
            ));
        }
        let change = (&next - &z).norm();
        let size = next.norm();
        z = next;
        if change <= 1e-10 * size {
            settled += 1;
            // one or two unscaled steps after the change is small finish the quadratic phase
            if settled >= 2 || change <= 1e-15 * size {
                return Ok(z);
            }
        }
    }
    Err(RiccatiError::NoStabilisingSolution(
        "the sign iteration did not converge (Hamiltonian eigenvalues near the imaginary axis: (A, B) \
         not stabilisable or (Q, A) not detectable)"
            .into(),
    ))
}

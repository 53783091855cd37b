//! Regions of attraction: the largest initial tilt, or push, a controller survives, by
//! bisection on one key, and the brute-force grid it must agree with.

use crate::batch::{Pool, run_batch};
use crate::config::{Configurator, Override};
use crate::engine::prepare;

/// What a bisection found on `[lo, hi]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bisection {
    /// The largest value seen to survive (`None`: not even `lo`).
    pub survives_at: Option<f64>,
    /// The smallest value seen to fail above it (`None`: even `hi` survives).
    pub fails_at: Option<f64>,
    /// Runs it took.
    pub runs: u32,
}

impl Bisection {
    /// The boundary's estimate: the middle of the last bracket (or an end).
    pub fn estimate(&self) -> Option<f64> {
        match (self.survives_at, self.fails_at) {
            (Some(s), Some(f)) => Some(0.5 * (s + f)),
            (Some(s), None) => Some(s),
            (None, _) => None,
        }
    }
}

/// Bisects `[lo, hi]` for the edge between surviving (below) and failing (above), to `tol`.
/// Assumes survival does not come back above a failure (the grid shows where it does).
pub fn bisect(
    lo: f64,
    hi: f64,
    tol: f64,
    mut survives: impl FnMut(f64) -> Result<bool, String>,
) -> Result<Bisection, String> {
    let mut runs = 0;
    let mut probe = |v: f64| {
        runs += 1;
        survives(v)
    };
    if !probe(lo)? {
        return Ok(Bisection {
            survives_at: None,
            fails_at: Some(lo),
            runs: 1,
        });
    }
    if probe(hi)? {
        return Ok(Bisection {
            survives_at: Some(hi),
            fails_at: None,
            runs: 2,
        });
    }
    let (mut s, mut f) = (lo, hi);
    while f - s > tol {
        let m = 0.5 * (s + f);
        if probe(m)? {
            s = m;
        } else {
            f = m;
        }
    }
    Ok(Bisection {
        survives_at: Some(s),
        fails_at: Some(f),
        runs,
    })
}

/// Whether one run of `controller` with `overrides` survives (`pool` keeps its controllers).
pub fn survives(
    configurator: &Configurator,
    controller: &str,
    overrides: &[Override],
    pool: &mut Pool,
) -> Result<bool, String> {
    let run = prepare(configurator, controller, 0, overrides)?;
    let outcome = run_batch(std::slice::from_ref(&run), configurator, pool)
        .pop()
        .unwrap_or_else(|| Err("not run".into()))?;
    Ok(outcome.survived)
}

/// Along one axis of a grid (values increasing, survival per value): the largest value up to
/// which every value survives (`None` when the first fails).
pub fn grid_edge(values: &[f64], survived: &[bool]) -> Option<f64> {
    let first_failure = survived.iter().position(|s| !s).unwrap_or(values.len());
    first_failure.checked_sub(1).map(|i| values[i])
}

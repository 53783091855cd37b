//! Derivative-free minimisers over the unit box `[0, 1]ⁿ`, all seeded and deterministic: the
//! same seed and objective give the same points in the same order, whatever the thread count
//! (the objective gets whole batches of points and answers them in order).
//!
//! - [`Method::Cmaes`]: CMA-ES, `(μ/μ_w, λ)` with cumulative step-size adaptation and rank-one
//!   plus rank-μ covariance updates, as in Hansen's tutorial ("The CMA Evolution Strategy",
//!   2016), default population `λ = 4 + ⌊3 ln n⌋`; points outside the box are clamped onto it
//!   (and the clamped point is the one the update learns from). When the step size has
//!   collapsed it restarts from the best point with twice the population (IPOP), until the
//!   budget is spent.
//! - [`Method::NelderMead`]: the simplex method (reflection 1, expansion 2, contraction ½,
//!   shrink ½) from a simplex of side 0.2 around the start, restarted around the best point
//!   when the simplex has collapsed.
//! - [`Method::ParticleSwarm`]: a global-best swarm of 12 particles (inertia 0.7298,
//!   acceleration 1.4962 each, Clerc's constriction values), velocities clamped to 0.2.
//!
//! Which one `balancebot tune` uses, and why, is measured in BENCHMARKS.md ("Tuner").

use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// The minimisers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    Cmaes,
    NelderMead,
    ParticleSwarm,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Cmaes => "CMA-ES",
            Method::NelderMead => "Nelder–Mead",
            Method::ParticleSwarm => "particle swarm",
        }
    }

    /// Evaluations of the method's first batch over `n` parameters (CMA-ES's first generation
    /// `λ = 4 + ⌊3 ln n⌋`, the first simplex, the swarm): a smaller budget evaluates nothing.
    pub fn first_batch(self, n: usize) -> usize {
        match self {
            Method::Cmaes => cmaes_population(n),
            Method::NelderMead => n + 1,
            Method::ParticleSwarm => PARTICLES,
        }
    }
}

/// CMA-ES's default population over `n` parameters.
fn cmaes_population(n: usize) -> usize {
    4 + (3.0 * (n as f64).ln()).floor() as usize
}

/// The swarm's size.
const PARTICLES: usize = 12;

/// What the minimiser is told about each batch: the points, answered by their objective values
/// (lower is better) in the same order; `None` once it should stop (a signal, a target).
pub type Objective<'a> = dyn FnMut(&[Vec<f64>]) -> Option<Vec<f64>> + 'a;

/// How a minimisation ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ending {
    /// The evaluation budget is spent.
    Budget,
    /// The objective asked to stop.
    Stopped,
}

struct Random(Pcg64Mcg);

impl Random {
    fn new(seed: u64) -> Random {
        Random(Pcg64Mcg::seed_from_u64(seed))
    }

    /// Uniform in (0, 1).
    fn uniform(&mut self) -> f64 {
        ((self.0.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller, one of the pair).
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

fn clamp_unit(x: &[f64]) -> Vec<f64> {
    x.iter().map(|v| v.clamp(0.0, 1.0)).collect()
}

/// Minimises over `[0, 1]ⁿ` from `start` with at most `budget` evaluations.
pub fn minimise(
    method: Method,
    start: &[f64],
    budget: usize,
    seed: u64,
    objective: &mut Objective<'_>,
) -> Ending {
    match method {
        Method::Cmaes => cmaes(start, budget, seed, objective),
        Method::NelderMead => nelder_mead(start, budget, objective),
        Method::ParticleSwarm => particle_swarm(start, budget, seed, objective),
    }
}

fn cmaes(start: &[f64], budget: usize, seed: u64, objective: &mut Objective<'_>) -> Ending {
    use nalgebra::{DMatrix, DVector};
    let n = start.len();
    let mut rng = Random::new(seed);
    let mut used = 0usize;
    let mut lambda = cmaes_population(n);
    let mut restart_from: DVector<f64> = DVector::from_column_slice(start);
    let mut best = (f64::INFINITY, restart_from.clone());
    let nf = n as f64;
    let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
    loop {
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| ((mu as f64) + 0.5).ln() - (i as f64).ln())
            .collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
        let c_1 = 2.0 / ((nf + 1.3).powi(2) + mu_eff);
        let c_mu =
            (1.0 - c_1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff));

        let mut mean = restart_from.clone();
        let mut sigma = 0.2;
        let mut c = DMatrix::<f64>::identity(n, n);
        let mut p_sigma = DVector::<f64>::zeros(n);
        let mut p_c = DVector::<f64>::zeros(n);
        let mut generation = 0u32;
        loop {
            if used + lambda > budget {
                return Ending::Budget;
            }
            let eigen = c.clone().symmetric_eigen();
            let d: DVector<f64> = eigen.eigenvalues.map(|v| v.max(1e-20).sqrt());
            let b = eigen.eigenvectors;
            let mut points = Vec::with_capacity(lambda);
            let mut steps = Vec::with_capacity(lambda);
            for _ in 0..lambda {
                let z = DVector::from_fn(n, |_, _| rng.normal());
                let y = &b * d.component_mul(&z);
                let x = &mean + sigma * &y;
                let clamped = clamp_unit(x.as_slice());
                // learn from the point actually evaluated
                let y = (DVector::from_column_slice(&clamped) - &mean) / sigma;
                points.push(clamped);
                steps.push(y);
            }
            let Some(values) = objective(&points) else {
                return Ending::Stopped;
            };
            used += lambda;
            let mut order: Vec<usize> = (0..lambda).collect();
            order.sort_by(|&i, &j| values[i].total_cmp(&values[j]));
            if values[order[0]] < best.0 {
                best = (
                    values[order[0]],
                    DVector::from_column_slice(&points[order[0]]),
                );
            }
            let y_w: DVector<f64> = order[..mu]
                .iter()
                .zip(&weights)
                .fold(DVector::zeros(n), |acc, (&i, w)| acc + &steps[i] * *w);
            mean += sigma * &y_w;
            // C^{-1/2}·y_w
            let inv_sqrt = &b * DMatrix::from_diagonal(&d.map(|v| 1.0 / v)) * b.transpose();
            p_sigma = (1.0 - c_sigma) * &p_sigma
                + (c_sigma * (2.0 - c_sigma) * mu_eff).sqrt() * (&inv_sqrt * &y_w);
            generation += 1;
            let norm = p_sigma.norm();
            let h_sigma = norm / (1.0 - (1.0 - c_sigma).powi(2 * generation as i32)).sqrt()
                < (1.4 + 2.0 / (nf + 1.0)) * chi_n;
            let h = if h_sigma { 1.0 } else { 0.0 };
            p_c = (1.0 - c_c) * &p_c + h * (c_c * (2.0 - c_c) * mu_eff).sqrt() * &y_w;
            let rank_mu = order[..mu]
                .iter()
                .zip(&weights)
                .fold(DMatrix::zeros(n, n), |acc, (&i, w)| {
                    acc + &steps[i] * steps[i].transpose() * *w
                });
            c = (1.0 - c_1 - c_mu) * &c
                + c_1 * (&p_c * p_c.transpose() + (1.0 - h) * c_c * (2.0 - c_c) * &c)
                + c_mu * rank_mu;
            // keep C symmetric against rounding
            c = (&c + c.transpose()) * 0.5;
            sigma *= ((c_sigma / d_sigma) * (norm / chi_n - 1.0)).exp();
            let spread = sigma * d.max();
            if spread < 1e-7 || !spread.is_finite() {
                break;
            }
        }
        // IPOP: again from the best point, with twice the population
        restart_from = best.1.clone();
        lambda *= 2;
    }
}

fn nelder_mead(start: &[f64], budget: usize, objective: &mut Objective<'_>) -> Ending {
    match nelder_mead_until(start, budget, objective) {
        Err(ending) => ending,
        Ok(never) => match never {},
    }
}

enum Never {}

fn nelder_mead_until(
    start: &[f64],
    budget: usize,
    objective: &mut Objective<'_>,
) -> Result<Never, Ending> {
    let n = start.len();
    let mut used = 0usize;
    let mut centre = clamp_unit(start);
    let mut evaluate = |points: Vec<Vec<f64>>| -> Result<Vec<(Vec<f64>, f64)>, Ending> {
        if used + points.len() > budget {
            return Err(Ending::Budget);
        }
        let values = objective(&points).ok_or(Ending::Stopped)?;
        used += points.len();
        Ok(points.into_iter().zip(values).collect())
    };
    loop {
        // a simplex of side 0.2 around `centre`, stepping inwards at an upper bound
        let mut initial = vec![centre.clone()];
        for i in 0..n {
            let mut p = centre.clone();
            p[i] = if p[i] + 0.2 <= 1.0 {
                p[i] + 0.2
            } else {
                p[i] - 0.2
            };
            initial.push(p);
        }
        let mut simplex = evaluate(initial)?;
        loop {
            simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
            let size = simplex[1..]
                .iter()
                .map(|(p, _)| {
                    p.iter()
                        .zip(&simplex[0].0)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max)
                })
                .fold(0.0, f64::max);
            if size < 1e-7 {
                break;
            }
            let worst = simplex[n].clone();
            let centroid: Vec<f64> = (0..n)
                .map(|j| simplex[..n].iter().map(|(p, _)| p[j]).sum::<f64>() / n as f64)
                .collect();
            let along = |t: f64| -> Vec<f64> {
                clamp_unit(
                    &centroid
                        .iter()
                        .zip(&worst.0)
                        .map(|(c, w)| c + t * (c - w))
                        .collect::<Vec<_>>(),
                )
            };
            let reflected = evaluate(vec![along(1.0)])?.remove(0);
            if reflected.1 < simplex[0].1 {
                let expanded = evaluate(vec![along(2.0)])?.remove(0);
                simplex[n] = if expanded.1 < reflected.1 {
                    expanded
                } else {
                    reflected
                };
                continue;
            }
            if reflected.1 < simplex[n - 1].1 {
                simplex[n] = reflected;
                continue;
            }
            let t = if reflected.1 < worst.1 { 0.5 } else { -0.5 };
            let contracted = evaluate(vec![along(t)])?.remove(0);
            if contracted.1 < worst.1.min(reflected.1) {
                simplex[n] = contracted;
                continue;
            }
            // shrink towards the best
            let best = simplex[0].0.clone();
            let shrunk: Vec<Vec<f64>> = simplex[1..]
                .iter()
                .map(|(p, _)| {
                    p.iter()
                        .zip(&best)
                        .map(|(a, b)| b + 0.5 * (a - b))
                        .collect()
                })
                .collect();
            for (slot, point) in simplex[1..].iter_mut().zip(evaluate(shrunk)?) {
                *slot = point;
            }
        }
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        centre = simplex[0].0.clone();
    }
}

fn particle_swarm(
    start: &[f64],
    budget: usize,
    seed: u64,
    objective: &mut Objective<'_>,
) -> Ending {
    const INERTIA: f64 = 0.7298;
    const PULL: f64 = 1.4962;
    const MAX_SPEED: f64 = 0.2;
    let n = start.len();
    let mut rng = Random::new(seed);
    // the start and 11 uniform points
    let mut positions: Vec<Vec<f64>> = vec![clamp_unit(start)];
    for _ in 1..PARTICLES {
        positions.push((0..n).map(|_| rng.uniform()).collect());
    }
    let mut velocities: Vec<Vec<f64>> = (0..PARTICLES)
        .map(|_| (0..n).map(|_| (rng.uniform() - 0.5) * MAX_SPEED).collect())
        .collect();
    if PARTICLES > budget {
        return Ending::Budget;
    }
    let Some(values) = objective(&positions) else {
        return Ending::Stopped;
    };
    let mut used = PARTICLES;
    let mut own_best: Vec<(Vec<f64>, f64)> = positions.iter().cloned().zip(values).collect();
    let mut global = own_best
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .cloned()
        .expect("particles");
    loop {
        if used + PARTICLES > budget {
            return Ending::Budget;
        }
        for (i, (x, v)) in positions.iter_mut().zip(&mut velocities).enumerate() {
            for j in 0..n {
                let (r1, r2) = (rng.uniform(), rng.uniform());
                v[j] = (INERTIA * v[j]
                    + PULL * r1 * (own_best[i].0[j] - x[j])
                    + PULL * r2 * (global.0[j] - x[j]))
                    .clamp(-MAX_SPEED, MAX_SPEED);
                x[j] = (x[j] + v[j]).clamp(0.0, 1.0);
            }
        }
        let Some(values) = objective(&positions) else {
            return Ending::Stopped;
        };
        used += PARTICLES;
        for (i, value) in values.into_iter().enumerate() {
            if value < own_best[i].1 {
                own_best[i] = (positions[i].clone(), value);
                if value < global.1 {
                    global = own_best[i].clone();
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rotated, badly scaled quadratic with its minimum inside the box.
    fn ellipsoid(x: &[f64]) -> f64 {
        let centre = [0.3, 0.7, 0.55, 0.2];
        let d: Vec<f64> = x.iter().zip(centre).map(|(a, b)| a - b).collect();
        let u = d[0] + d[1];
        let v = d[0] - d[1];
        u * u + 100.0 * v * v + 10.0 * d[2] * d[2] + 1000.0 * d[3] * d[3]
    }

    fn run(method: Method, seed: u64) -> (f64, usize, Vec<Vec<f64>>) {
        let mut best = f64::INFINITY;
        let mut count = 0;
        let mut seen = Vec::new();
        let mut objective = |points: &[Vec<f64>]| {
            count += points.len();
            seen.extend(points.iter().cloned());
            let values: Vec<f64> = points.iter().map(|p| ellipsoid(p)).collect();
            for v in &values {
                best = best.min(*v);
            }
            Some(values)
        };
        minimise(method, &[0.9, 0.1, 0.9, 0.9], 2000, seed, &mut objective);
        (best, count, seen)
    }

    #[test]
    fn each_method_finds_the_minimum_within_the_budget_and_repeats_itself() {
        for method in [Method::Cmaes, Method::NelderMead, Method::ParticleSwarm] {
            let (best, count, seen) = run(method, 7);
            assert!(count <= 2000, "{method:?}: {count}");
            assert!(best < 1e-6, "{method:?}: {best}");
            assert!(seen.iter().flatten().all(|v| (0.0..=1.0).contains(v)));
            let (_, _, again) = run(method, 7);
            assert_eq!(seen, again, "{method:?} is not deterministic");
        }
    }

    #[test]
    fn the_objective_can_stop_it() {
        let mut calls = 0;
        let mut objective = |points: &[Vec<f64>]| {
            calls += 1;
            (calls < 3).then(|| points.iter().map(|p| ellipsoid(p)).collect())
        };
        let ending = minimise(Method::Cmaes, &[0.5; 4], 2000, 1, &mut objective);
        assert_eq!(ending, Ending::Stopped);
        assert_eq!(calls, 3);
    }
}

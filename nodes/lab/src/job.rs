//! What a batch runs: a sweep's grid or a Monte Carlo's draws, for some controllers, as a
//! numbered list of runs. Run `i` is a pure function of the job and `i` (its controller, its
//! sample, its overrides), so any slice of the indices can run anywhere (`--shard`).
//!
//! Indices are sample-major: run `i` is sample `i / C` with controller `i % C` (`C`
//! controllers), so every controller sees the same robots and the same pushes, and a run
//! stopped early has all controllers equally far.

use crate::config::{Configurator, Override, split_key};
use crate::uncertainty::Uncertainty;
use serde::{Deserialize, Serialize};

/// Most runs of one job.
pub const MAX_RUNS: u64 = 1 << 40;

/// One swept key and its values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Axis {
    pub name: String,
    pub start: f64,
    pub stop: f64,
    pub count: u64,
    pub log: bool,
}

impl Axis {
    /// `KEY=START:STOP:COUNT` or `KEY=log:START:STOP:COUNT`.
    pub fn parse(text: &str) -> Result<Axis, String> {
        let bad = |why: &str| {
            format!(
                "--vary '{text}': {why} (expected KEY=START:STOP:COUNT or KEY=log:START:STOP:COUNT, e.g. disturbance.amplitude=0.5:3:11)"
            )
        };
        let (name, range) = text.split_once('=').ok_or_else(|| bad("no `=`"))?;
        split_key(name).map_err(|e| format!("--vary {e}"))?;
        let (log, range) = match range.strip_prefix("log:") {
            Some(rest) => (true, rest),
            None => (false, range),
        };
        let parts: Vec<&str> = range.split(':').collect();
        let [start, stop, count] = parts[..] else {
            return Err(bad("the range needs three parts"));
        };
        let number = |what: &str, s: &str| -> Result<f64, String> {
            let v: f64 = s
                .trim()
                .parse()
                .map_err(|_| bad(&format!("{what} '{s}' is not a number")))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(bad(&format!("{what} must be finite")))
            }
        };
        let start = number("START", start)?;
        let stop = number("STOP", stop)?;
        let count: u64 = count
            .trim()
            .parse()
            .map_err(|_| bad(&format!("COUNT '{count}' is not a whole number")))?;
        if count < 1 {
            return Err(bad("COUNT must be ≥ 1"));
        }
        if count == 1 && start != stop {
            return Err(bad("COUNT 1 needs START = STOP"));
        }
        if count > 1 && start >= stop {
            return Err(bad(if start == stop {
                "the range is empty (START = STOP)"
            } else {
                "the range is inverted (START > STOP)"
            }));
        }
        if log && start <= 0.0 {
            return Err(bad("a log range needs START > 0"));
        }
        Ok(Axis {
            name: name.to_string(),
            start,
            stop,
            count,
            log,
        })
    }

    /// The `j`-th value.
    pub fn value(&self, j: u64) -> f64 {
        if self.count == 1 {
            return self.start;
        }
        if j == self.count - 1 {
            return self.stop;
        }
        let f = j as f64 / (self.count - 1) as f64;
        if self.log {
            (self.start.ln() + f * (self.stop.ln() - self.start.ln())).exp()
        } else {
            self.start + f * (self.stop - self.start)
        }
    }

    pub fn values(&self) -> Vec<f64> {
        (0..self.count).map(|j| self.value(j)).collect()
    }
}

/// What the job varies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Plan {
    /// Every point of the grid of the axes (the first axis slowest).
    Sweep { axes: Vec<Axis> },
    /// `samples` draws from the uncertainty.
    MonteCarlo {
        samples: u64,
        seed: u64,
        uncertainty: Uncertainty,
        /// The file it was read from, as given.
        file: String,
    },
}

/// A numbered list of runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Job {
    /// The controllers, by name, in column order.
    pub controllers: Vec<String>,
    pub plan: Plan,
}

/// Run `i` of a job.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSpec {
    pub index: u64,
    pub sample: u64,
    pub controller: String,
    pub overrides: Vec<Override>,
}

impl Job {
    /// A sweep, every axis checked against the configuration (at both ends).
    pub fn sweep(
        controllers: Vec<String>,
        axes: Vec<Axis>,
        configurator: &Configurator,
    ) -> Result<Job, String> {
        if axes.is_empty() {
            return Err("a sweep needs at least one --vary KEY=START:STOP:COUNT".into());
        }
        for (i, a) in axes.iter().enumerate() {
            if axes[..i].iter().any(|b| b.name == a.name) {
                return Err(format!("--vary {}: the key is varied twice", a.name));
            }
            for v in [a.start, a.stop] {
                configurator
                    .check_key(&a.name, v)
                    .map_err(|e| format!("--vary {}: at {v}: {e}", a.name))?;
            }
        }
        let job = Job {
            controllers,
            plan: Plan::Sweep { axes },
        };
        job.check_size()?;
        Ok(job)
    }

    pub fn monte_carlo(
        controllers: Vec<String>,
        samples: u64,
        seed: u64,
        uncertainty: Uncertainty,
        file: String,
    ) -> Result<Job, String> {
        if samples < 1 {
            return Err("--runs must be ≥ 1".into());
        }
        let job = Job {
            controllers,
            plan: Plan::MonteCarlo {
                samples,
                seed,
                uncertainty,
                file,
            },
        };
        job.check_size()?;
        Ok(job)
    }

    fn check_size(&self) -> Result<(), String> {
        if self.controllers.is_empty() {
            return Err("no controller to run".into());
        }
        match self.samples().checked_mul(self.controllers.len() as u64) {
            Some(n) if n <= MAX_RUNS => Ok(()),
            _ => Err(format!("the job has more than {MAX_RUNS} runs")),
        }
    }

    /// Samples (grid points or draws).
    pub fn samples(&self) -> u64 {
        match &self.plan {
            Plan::Sweep { axes } => axes
                .iter()
                .try_fold(1u64, |n, a| n.checked_mul(a.count))
                .unwrap_or(u64::MAX),
            Plan::MonteCarlo { samples, .. } => *samples,
        }
    }

    pub fn total(&self) -> u64 {
        self.samples() * self.controllers.len() as u64
    }

    /// The names of the keys a run sets, in order.
    pub fn keys(&self) -> Vec<String> {
        match &self.plan {
            Plan::Sweep { axes } => axes.iter().map(|a| a.name.clone()).collect(),
            Plan::MonteCarlo { uncertainty, .. } => uncertainty
                .quantities
                .iter()
                .map(|q| q.name.clone())
                .collect(),
        }
    }

    /// The grid indices of sample `p` of a sweep (first axis slowest).
    pub fn grid_indices(axes: &[Axis], mut p: u64) -> Vec<u64> {
        let mut out = vec![0; axes.len()];
        for (slot, a) in out.iter_mut().zip(axes).rev() {
            *slot = p % a.count;
            p /= a.count;
        }
        out
    }

    pub fn run(&self, index: u64) -> Result<RunSpec, String> {
        let c = self.controllers.len() as u64;
        let sample = index / c;
        let controller = self.controllers[(index % c) as usize].clone();
        let overrides = match &self.plan {
            Plan::Sweep { axes } => Job::grid_indices(axes, sample)
                .into_iter()
                .zip(axes)
                .map(|(j, a)| {
                    let (node, key) = a.name.split_once('.').expect("checked");
                    Override {
                        node: node.into(),
                        key: key.into(),
                        value: a.value(j),
                    }
                })
                .collect(),
            Plan::MonteCarlo {
                seed, uncertainty, ..
            } => uncertainty.draw(*seed, sample)?,
        };
        Ok(RunSpec {
            index,
            sample,
            controller,
            overrides,
        })
    }
}

/// `I/N`: the `I`-th of `N` equal slices of the run indices (0-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    pub fn parse(text: &str) -> Result<Shard, String> {
        let bad = |why: String| {
            format!("--shard '{text}': {why} (expected I/N with 0 ≤ I < N, e.g. 0/4)")
        };
        let (i, n) = text.split_once('/').ok_or_else(|| bad("no `/`".into()))?;
        let index: u64 = i
            .trim()
            .parse()
            .map_err(|_| bad(format!("'{i}' is not a whole number")))?;
        let count: u64 = n
            .trim()
            .parse()
            .map_err(|_| bad(format!("'{n}' is not a whole number")))?;
        if count == 0 {
            return Err(bad("N must be ≥ 1".into()));
        }
        if index >= count {
            return Err(bad(format!("I = {index} is not below N = {count}")));
        }
        Ok(Shard { index, count })
    }

    /// The shard's run indices of `total`: a contiguous block, the blocks in order covering all.
    pub fn range(&self, total: u64) -> std::ops::Range<u64> {
        let at = |i: u64| ((i as u128 * total as u128) / self.count as u128) as u64;
        at(self.index)..at(self.index + 1)
    }
}

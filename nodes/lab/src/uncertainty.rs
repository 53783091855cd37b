//! The uncertainty file of a Monte Carlo: each key a parameter-file key, each value the
//! distribution its value is drawn from, per run.
//!
//! ```yaml
//! plant_sim.robot.pendulum_mass_kg: {distribution: uniform, min: 0.85, max: 1.15, relative: true}
//! plant_sim.robot.pendulum_length_m: {distribution: normal, mean: 1.0, std: 0.1, min: 0.7, max: 1.3, relative: true}
//! plant_sim.input_delay_s: {distribution: choice, values: [0.0, 0.001, 0.002]}
//! disturbance.amplitude: {distribution: uniform, min: 0.5, max: 1.6}
//! ```
//!
//! - `uniform`: `min` to `max`;
//! - `normal`: `mean`, `std` (≥ 0), truncated to `[min, max]` when given (redrawn until inside);
//! - `integer`: a whole number from `min` to `max`, each equally likely;
//! - `choice`: one of `values`, each equally likely.
//!
//! With `relative: true` the numbers are fractions of the key's nominal value (the one the
//! preset and scenario give) and the drawn value is the nominal times the draw. Run `i`'s
//! values are drawn from PCG64 seeded by `(seed, i)`, key by key in the file's order, so they
//! do not depend on the thread count, the shard, or the controller.

use crate::batch::{mix, normal_pair, unit};
use crate::config::{Configurator, Override};
use rand_core::SeedableRng;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

/// How a value is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    Uniform,
    Normal,
    Integer,
    Choice,
}

/// One entry of the file, as written.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    pub distribution: Kind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub values: Option<Vec<f64>>,
    #[serde(default)]
    pub relative: bool,
}

/// One uncertain quantity, resolved against the nominal configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quantity {
    pub name: String,
    pub spec: Spec,
    /// The numbers in the key's unit (relative ones multiplied out).
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub mean: Option<f64>,
    pub std: Option<f64>,
    pub values: Option<Vec<f64>>,
}

/// The quantities of a file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Uncertainty {
    pub quantities: Vec<Quantity>,
}

/// Redraws of a truncated normal before giving up (a window far in a tail).
const MAX_REDRAWS: usize = 10_000;

impl Uncertainty {
    /// Reads the file's text (`origin` names it in errors) and checks every key and range
    /// against the configuration.
    pub fn parse(text: &str, origin: &str, configurator: &Configurator) -> Result<Self, String> {
        let entries: serde_yaml_ng::Mapping = serde_yaml_ng::from_str(text)
            .map_err(|e| format!("{origin}: not an uncertainty file (a mapping of parameter keys to distributions): {e}"))?;
        if entries.is_empty() {
            return Err(format!("{origin}: no uncertain quantities"));
        }
        let mut quantities = Vec::new();
        for (key, value) in entries {
            let name = key
                .as_str()
                .ok_or_else(|| format!("{origin}: keys must be parameter keys (NODE.KEY)"))?
                .to_string();
            let fail = |problem: String| format!("{origin}: {name}: {problem}");
            let spec: Spec = serde_yaml_ng::from_value(value).map_err(|e| fail(e.to_string()))?;
            // the key first: an unknown one is named with the valid ones
            let nominal = configurator
                .check_key(&name, configurator.nominal_value(&name).unwrap_or(0.0))
                .map_err(|e| format!("{origin}: {e}"))?;
            let scale = if spec.relative {
                let value = configurator.nominal_value(&name).ok_or_else(|| {
                    fail(
                        "relative: true needs a nominal value, and no parameter file sets one"
                            .into(),
                    )
                })?;
                debug_assert_eq!(value, nominal.value);
                value
            } else {
                1.0
            };
            let q = resolve(&name, spec, scale).map_err(fail)?;
            let mut bounds: Vec<f64> = [q.min, q.max, q.mean].into_iter().flatten().collect();
            bounds.extend(q.values.iter().flatten());
            for bound in bounds {
                configurator.check_key(&name, bound).map_err(|e| {
                    format!("{origin}: {name} can be {bound}, which is refused: {e}")
                })?;
            }
            quantities.push(q);
        }
        Ok(Uncertainty { quantities })
    }

    /// Sample `sample`'s values.
    pub fn draw(&self, seed: u64, sample: u64) -> Result<Vec<Override>, String> {
        let mut rng = Pcg64Mcg::seed_from_u64(mix(seed ^ mix(sample.wrapping_add(0x5eed))));
        let mut out = Vec::with_capacity(self.quantities.len());
        for q in &self.quantities {
            let value = match q.spec.distribution {
                Kind::Uniform => {
                    let (a, b) = (q.min.unwrap_or(0.0), q.max.unwrap_or(0.0));
                    a + (b - a) * unit(&mut rng)
                }
                Kind::Integer => {
                    let (a, b) = (q.min.unwrap_or(0.0), q.max.unwrap_or(0.0));
                    let count = b - a + 1.0;
                    (a + (unit(&mut rng) * count).floor()).min(b)
                }
                Kind::Choice => {
                    let values = q.values.as_deref().unwrap_or(&[0.0]);
                    let j = ((unit(&mut rng) * values.len() as f64) as usize).min(values.len() - 1);
                    values[j]
                }
                Kind::Normal => {
                    let (m, s) = (q.mean.unwrap_or(0.0), q.std.unwrap_or(0.0));
                    let lo = q.min.unwrap_or(f64::NEG_INFINITY);
                    let hi = q.max.unwrap_or(f64::INFINITY);
                    let mut tries = 0;
                    loop {
                        let v = m + s * normal_pair(&mut rng).0;
                        if (lo..=hi).contains(&v) {
                            break v;
                        }
                        tries += 1;
                        if tries == MAX_REDRAWS {
                            return Err(format!(
                                "{}: no draw of normal(mean {m}, std {s}) fell in [{lo}, {hi}] in {MAX_REDRAWS} tries",
                                q.name
                            ));
                        }
                    }
                }
            };
            let (node, key) = q.name.split_once('.').expect("checked");
            out.push(Override {
                node: node.to_string(),
                key: key.to_string(),
                value,
            });
        }
        Ok(out)
    }
}

fn resolve(name: &str, spec: Spec, scale: f64) -> Result<Quantity, String> {
    let finite = |what: &str, v: Option<f64>| match v {
        Some(v) if !v.is_finite() => Err(format!("`{what}` must be a finite number (got {v})")),
        _ => Ok(v),
    };
    let (min, max, mean, std) = (
        finite("min", spec.min)?,
        finite("max", spec.max)?,
        finite("mean", spec.mean)?,
        finite("std", spec.std)?,
    );
    let unused = |keys: &[(&str, Option<f64>)]| -> Result<(), String> {
        match keys.iter().find(|(_, v)| v.is_some()) {
            Some((k, _)) => Err(format!(
                "`{k}` is not used by distribution {:?}",
                spec.distribution
            )),
            None => Ok(()),
        }
    };
    if spec.distribution != Kind::Choice && spec.values.is_some() {
        return Err(format!(
            "`values` is not used by distribution {:?}",
            spec.distribution
        ));
    }
    match spec.distribution {
        Kind::Choice => {
            unused(&[("min", min), ("max", max), ("mean", mean), ("std", std)])?;
            match &spec.values {
                Some(v) if !v.is_empty() => {
                    if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
                        return Err(format!("`values` must be finite numbers (got {bad})"));
                    }
                }
                _ => return Err("distribution choice needs `values`, a non-empty list".into()),
            }
        }
        Kind::Uniform | Kind::Integer => {
            unused(&[("mean", mean), ("std", std)])?;
            let (Some(a), Some(b)) = (min, max) else {
                return Err(format!(
                    "distribution {:?} needs `min` and `max`",
                    spec.distribution
                ));
            };
            if a > b {
                return Err(format!("`min` ({a}) is greater than `max` ({b})"));
            }
            if spec.distribution == Kind::Integer {
                if spec.relative {
                    return Err("an integer distribution cannot be relative".into());
                }
                if a.fract() != 0.0 || b.fract() != 0.0 {
                    return Err(format!(
                        "an integer distribution needs whole `min` and `max` (got {a}, {b})"
                    ));
                }
            }
        }
        Kind::Normal => {
            let (Some(_), Some(s)) = (mean, std) else {
                return Err("distribution normal needs `mean` and `std`".into());
            };
            if s < 0.0 {
                return Err(format!("`std` must be ≥ 0 (got {s})"));
            }
            if let (Some(a), Some(b)) = (min, max)
                && a > b
            {
                return Err(format!("`min` ({a}) is greater than `max` ({b})"));
            }
        }
    }
    let scaled = |v: Option<f64>| v.map(|v| v * scale);
    // a negative nominal flips a relative range
    let (min, max) = if scale < 0.0 {
        (scaled(max), scaled(min))
    } else {
        (scaled(min), scaled(max))
    };
    Ok(Quantity {
        name: name.to_string(),
        min,
        max,
        mean: scaled(mean),
        std: scaled(std).map(f64::abs),
        values: spec
            .values
            .as_ref()
            .map(|v| v.iter().map(|x| x * scale).collect()),
        spec,
    })
}

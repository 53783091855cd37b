//! The Monte Carlo draws of `balancebot tune --robust N`: each draw a set of parameter-file
//! values, drawn from an uncertainty file (the format issue 12's `balancebot montecarlo` reads,
//! `config/uncertainty/default.yaml`):
//!
//! ```yaml
//! plant_sim.robot.pendulum_mass_kg: {distribution: uniform, min: 0.85, max: 1.15, relative: true}
//! plant_sim.input_delay_s: {distribution: choice, values: [0.0, 0.001, 0.002]}
//! disturbance.amplitude: {distribution: normal, mean: 1.05, std: 0.2, min: 0.5, max: 2.0}
//! ```
//!
//! `uniform` (min..max), `normal` (mean, std ≥ 0, truncated to min..max when given), `integer`
//! (min..max) and `choice` (values); `relative: true` multiplies the draw by the key's nominal
//! value. Draw `i` comes from PCG64 seeded by `(seed, i)`, key by key in the file's order. Keys
//! of the `lab` section (sensor bias and noise) need the robustness lab's runner, which the
//! tuner's in-process runs do not model: they are left out, and the report says which.

use params::ParameterSet;
use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::Deserialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
enum Kind {
    Uniform,
    Normal,
    Integer,
    Choice,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct Spec {
    distribution: Kind,
    #[serde(default)]
    min: Option<f64>,
    #[serde(default)]
    max: Option<f64>,
    #[serde(default)]
    mean: Option<f64>,
    #[serde(default)]
    std: Option<f64>,
    #[serde(default)]
    values: Option<Vec<f64>>,
    #[serde(default)]
    relative: bool,
}

/// The uncertain quantities the tuner draws.
#[derive(Clone, Debug, PartialEq)]
pub struct Uncertainty {
    /// The file, for reports.
    pub origin: String,
    quantities: Vec<(String, String, Spec)>,
    /// Keys of the file left out (the `lab` section).
    pub left_out: Vec<String>,
}

/// The nodes whose keys a draw may set.
const NODES: [&str; 3] = ["plant_sim", "controller", "disturbance"];

impl Uncertainty {
    /// Reads an uncertainty file's text.
    pub fn parse(text: &str, origin: &str) -> Result<Uncertainty, String> {
        let raw: serde_yaml_ng::Mapping = serde_yaml_ng::from_str(text)
            .map_err(|e| format!("{origin}: not an uncertainty file: {e}"))?;
        let mut quantities = Vec::new();
        let mut left_out = Vec::new();
        for (key, value) in raw {
            let name = key
                .as_str()
                .ok_or_else(|| format!("{origin}: a key is not a string: {key:?}"))?
                .to_string();
            let spec: Spec =
                serde_yaml_ng::from_value(value).map_err(|e| format!("{origin}: {name}: {e}"))?;
            let (node, rest) = name.split_once('.').ok_or_else(|| {
                format!("{origin}: {name}: expected NODE.KEY, e.g. plant_sim.robot.wheel_mass_kg")
            })?;
            if node == "lab" {
                left_out.push(name);
                continue;
            }
            if !NODES.contains(&node) {
                return Err(format!(
                    "{origin}: {name}: unknown node `{node}`; allowed: {}, lab",
                    NODES.join(", ")
                ));
            }
            check(&spec).map_err(|e| format!("{origin}: {name}: {e}"))?;
            quantities.push((node.to_string(), rest.to_string(), spec));
        }
        if quantities.is_empty() {
            return Err(format!(
                "{origin}: no uncertain quantity the tuner can draw"
            ));
        }
        Ok(Uncertainty {
            origin: origin.to_string(),
            quantities,
            left_out,
        })
    }

    /// The keys drawn, `node.key`.
    pub fn keys(&self) -> Vec<String> {
        self.quantities
            .iter()
            .map(|(n, k, _)| format!("{n}.{k}"))
            .collect()
    }

    /// Draw `index`: `NODE.KEY:=VALUE` overrides, with relative values taken against `nominal`.
    pub fn draw(
        &self,
        seed: u64,
        index: u64,
        nominal: &ParameterSet,
    ) -> Result<Vec<String>, String> {
        let mut rng = Pcg64Mcg::seed_from_u64(mix(seed ^ mix(index.wrapping_add(0x9e37))));
        let mut out = Vec::new();
        for (node, key, spec) in &self.quantities {
            let scale = if spec.relative {
                nominal_value(nominal, node, key).ok_or_else(|| {
                    format!(
                        "{}: {node}.{key}: relative, but the configuration has no number there",
                        self.origin
                    )
                })?
            } else {
                1.0
            };
            let value = sample(spec, &mut rng) * scale;
            out.push(format!(
                "{node}.{key}:={}",
                super::space::yaml_number(value)
            ));
        }
        Ok(out)
    }
}

fn check(spec: &Spec) -> Result<(), String> {
    let finite = |v: Option<f64>, what: &str| match v {
        Some(x) if !x.is_finite() => Err(format!("`{what}` must be finite")),
        _ => Ok(()),
    };
    finite(spec.min, "min")?;
    finite(spec.max, "max")?;
    finite(spec.mean, "mean")?;
    finite(spec.std, "std")?;
    if let (Some(lo), Some(hi)) = (spec.min, spec.max)
        && lo > hi
    {
        return Err(format!("min {lo} > max {hi}"));
    }
    match spec.distribution {
        Kind::Uniform | Kind::Integer => {
            if spec.min.is_none() || spec.max.is_none() {
                return Err("needs `min` and `max`".into());
            }
        }
        Kind::Normal => {
            let std = spec.std.ok_or("needs `mean` and `std`")?;
            spec.mean.ok_or("needs `mean` and `std`")?;
            if std < 0.0 {
                return Err(format!("`std` must be ≥ 0 (got {std})"));
            }
        }
        Kind::Choice => {
            let values = spec.values.as_ref().ok_or("needs `values`")?;
            if values.is_empty() || values.iter().any(|v| !v.is_finite()) {
                return Err("`values` must be a non-empty list of numbers".into());
            }
        }
    }
    Ok(())
}

/// SplitMix64's finaliser.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn uniform(rng: &mut Pcg64Mcg) -> f64 {
    ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
}

fn sample(spec: &Spec, rng: &mut Pcg64Mcg) -> f64 {
    match spec.distribution {
        Kind::Uniform => {
            let (lo, hi) = (spec.min.unwrap_or(0.0), spec.max.unwrap_or(0.0));
            lo + (hi - lo) * uniform(rng)
        }
        Kind::Integer => {
            let (lo, hi) = (
                spec.min.unwrap_or(0.0).ceil(),
                spec.max.unwrap_or(0.0).floor(),
            );
            let count = (hi - lo + 1.0).max(1.0);
            lo + (uniform(rng) * count).floor().min(count - 1.0)
        }
        Kind::Choice => {
            let values = spec.values.as_deref().unwrap_or(&[0.0]);
            values[((uniform(rng) * values.len() as f64) as usize).min(values.len() - 1)]
        }
        Kind::Normal => {
            let (mean, std) = (spec.mean.unwrap_or(0.0), spec.std.unwrap_or(0.0));
            let (lo, hi) = (
                spec.min.unwrap_or(f64::NEG_INFINITY),
                spec.max.unwrap_or(f64::INFINITY),
            );
            for _ in 0..10_000 {
                let (u, v) = (uniform(rng), uniform(rng));
                let x = mean + std * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos();
                if (lo..=hi).contains(&x) {
                    return x;
                }
            }
            mean.clamp(lo, hi)
        }
    }
}

/// The number at `key` of `node` in the merged configuration.
fn nominal_value(set: &ParameterSet, node: &str, key: &str) -> Option<f64> {
    let text = set.to_params_file(node);
    let root: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).ok()?;
    let mut at = root.as_mapping()?.values().next()?.get("ros__parameters")?;
    for part in key.split('.') {
        at = at.get(part)?;
    }
    at.as_f64()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_repeat_and_respect_the_file() {
        let text = "plant_sim.robot.wheel_mass_kg: {distribution: uniform, min: 0.9, max: 1.1, relative: true}\n\
                    plant_sim.input_delay_s: {distribution: choice, values: [0.0, 0.001]}\n\
                    lab.sensor.tilt_bias_rad: {distribution: normal, mean: 0.0, std: 0.003}\n";
        let u = Uncertainty::parse(text, "u.yaml").unwrap();
        assert_eq!(u.left_out, vec!["lab.sensor.tilt_bias_rad".to_string()]);
        let mut set = ParameterSet::new();
        set.load_str(
            "plant_sim:\n  ros__parameters:\n    robot: {wheel_mass_kg: 0.2}\n",
            "robot.yaml",
        )
        .unwrap();
        let a = u.draw(3, 5, &set).unwrap();
        assert_eq!(a, u.draw(3, 5, &set).unwrap());
        assert_ne!(a, u.draw(3, 6, &set).unwrap());
        for i in 0..200 {
            let d = u.draw(1, i, &set).unwrap();
            let mass: f64 = d[0].split(":=").nth(1).unwrap().parse().unwrap();
            assert!((0.18..=0.22).contains(&mass), "{mass}");
        }
        for bad in [
            "x.y: {distribution: uniform, min: 0, max: 1}",
            "plant_sim.a: {distribution: uniform, min: 2, max: 1}",
            "plant_sim.a: {distribution: normal, mean: 0, std: -1}",
            "plant_sim.a: {distribution: gamma, min: 0, max: 1}",
        ] {
            assert!(Uncertainty::parse(bad, "u.yaml").is_err(), "{bad}");
        }
    }
}

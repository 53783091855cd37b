//! The tuner's objective: a weighted sum of run metrics, over one or more weighted scenarios,
//! and the constraints a candidate must meet.
//!
//! Built-in costs (`--cost itae|iae|ise`): the criterion of the tilt plus the same criterion of
//! the position, both in SI units (rad·s² + m·s² for ITAE), measured from the disturbance's
//! onset as `balancebot sim` reports them. A cost file names its own terms:
//!
//! ```yaml
//! # metric: weight (≥ 0)
//! terms:
//!   theta.itae: 1.0
//!   x.itae: 0.5
//!   voltage.saturated_time: 10.0
//! ```
//!
//! Metrics: `theta.` and `x.` followed by `iae`, `ise`, `itae`, `peak` (largest |deviation|) or
//! `settling_time` (the run's length after the onset when it does not settle), and
//! `voltage.peak` (largest |V|) and `voltage.saturated_time` (s at the limit).

use crate::scenario::RunMetrics;
use serde::Deserialize;
use std::collections::BTreeMap;

/// One metric of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    Iae(Signal),
    Ise(Signal),
    Itae(Signal),
    Peak(Signal),
    SettlingTime(Signal),
    VoltagePeak,
    SaturatedTime,
}

/// θ or x.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Signal {
    Theta,
    X,
}

/// Every metric name a cost file may use.
pub const METRIC_NAMES: [&str; 12] = [
    "theta.iae",
    "theta.ise",
    "theta.itae",
    "theta.peak",
    "theta.settling_time",
    "x.iae",
    "x.ise",
    "x.itae",
    "x.peak",
    "x.settling_time",
    "voltage.peak",
    "voltage.saturated_time",
];

impl Metric {
    pub fn parse(name: &str) -> Option<Metric> {
        let signal = |s: &str| match s {
            "theta" => Some(Signal::Theta),
            "x" => Some(Signal::X),
            _ => None,
        };
        match name {
            "voltage.peak" => return Some(Metric::VoltagePeak),
            "voltage.saturated_time" => return Some(Metric::SaturatedTime),
            _ => {}
        }
        let (s, m) = name.split_once('.')?;
        let s = signal(s)?;
        Some(match m {
            "iae" => Metric::Iae(s),
            "ise" => Metric::Ise(s),
            "itae" => Metric::Itae(s),
            "peak" => Metric::Peak(s),
            "settling_time" => Metric::SettlingTime(s),
            _ => return None,
        })
    }

    /// The value of this metric in `m`; `window_s` stands for a settling time that is not
    /// there (the response never settled).
    pub fn value(self, m: &RunMetrics, window_s: f64) -> f64 {
        let r = |s: Signal| match s {
            Signal::Theta => &m.tilt,
            Signal::X => &m.position,
        };
        match self {
            Metric::Iae(s) => r(s).iae,
            Metric::Ise(s) => r(s).ise,
            Metric::Itae(s) => r(s).itae,
            Metric::Peak(s) => r(s).peak_deviation.abs(),
            Metric::SettlingTime(s) => r(s).settling_time_s.unwrap_or(window_s),
            Metric::VoltagePeak => m.voltage.peak_abs_voltage_v,
            Metric::SaturatedTime => m.voltage.saturated_time_s,
        }
    }
}

/// A weighted sum of metrics.
#[derive(Clone, Debug, PartialEq)]
pub struct Cost {
    /// What `--cost` said (`itae`, or the file).
    pub name: String,
    /// `(metric name, metric, weight)`, in the file's order (sorted for a file).
    pub terms: Vec<(String, Metric, f64)>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CostFile {
    terms: BTreeMap<String, f64>,
}

impl Cost {
    /// A built-in cost (`itae`, `iae`, `ise`) or a cost file.
    pub fn parse(spec: &str) -> Result<Cost, String> {
        if let Some(kind) = ["itae", "iae", "ise"].into_iter().find(|k| *k == spec) {
            let terms = [format!("theta.{kind}"), format!("x.{kind}")]
                .into_iter()
                .map(|n| {
                    let m = Metric::parse(&n).expect("built-in names are valid");
                    (n, m, 1.0)
                })
                .collect();
            return Ok(Cost {
                name: spec.to_string(),
                terms,
            });
        }
        let text = std::fs::read_to_string(spec).map_err(|e| {
            format!("--cost '{spec}': not itae, iae or ise, and not a readable cost file ({e})")
        })?;
        Cost::from_yaml(&text, spec)
    }

    /// A cost file's text (`origin` names it in errors).
    pub fn from_yaml(text: &str, origin: &str) -> Result<Cost, String> {
        let file: CostFile = serde_yaml_ng::from_str(text).map_err(|e| {
            format!("{origin}: not a cost file ({e}); expected `terms: {{METRIC: WEIGHT, …}}`")
        })?;
        if file.terms.is_empty() {
            return Err(format!("{origin}: `terms` is empty"));
        }
        let mut terms = Vec::new();
        for (name, weight) in file.terms {
            let metric = Metric::parse(&name).ok_or_else(|| {
                format!(
                    "{origin}: terms.{name}: unknown metric; allowed: {}",
                    METRIC_NAMES.join(", ")
                )
            })?;
            if !(weight.is_finite() && weight >= 0.0) {
                return Err(format!(
                    "{origin}: terms.{name}: the weight must be a finite number ≥ 0 (got {weight})"
                ));
            }
            terms.push((name, metric, weight));
        }
        if terms.iter().all(|t| t.2 == 0.0) {
            return Err(format!("{origin}: every weight is 0: nothing to minimise"));
        }
        Ok(Cost {
            name: origin.to_string(),
            terms,
        })
    }

    /// `w₁·m₁ + w₂·m₂ + …` of one run.
    pub fn of(&self, m: &RunMetrics, window_s: f64) -> f64 {
        self.terms
            .iter()
            .map(|(_, metric, w)| w * metric.value(m, window_s))
            .sum()
    }

    /// `1·theta.itae + 1·x.itae`, for reports.
    pub fn describe(&self) -> String {
        self.terms
            .iter()
            .map(|(n, _, w)| format!("{}·{n}", crate::format::trim(*w)))
            .collect::<Vec<_>>()
            .join(" + ")
    }
}

/// `--scenario NAME[:WEIGHT]`.
pub fn parse_scenario(text: &str) -> Result<(String, f64), String> {
    match text.rsplit_once(':') {
        Some((name, weight)) if !name.is_empty() => {
            let w: f64 = weight.parse().map_err(|_| {
                format!("--scenario '{text}': the weight after ':' must be a number")
            })?;
            if !(w.is_finite() && w > 0.0) {
                return Err(format!(
                    "--scenario '{text}': the weight must be a finite number > 0 (got {w})"
                ));
            }
            Ok((name.to_string(), w))
        }
        _ => Ok((text.to_string(), 1.0)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cost_files_name_their_problem() {
        let e = Cost::from_yaml("terms: {theta.itea: 1.0}", "c.yaml").unwrap_err();
        assert!(
            e.contains("terms.theta.itea: unknown metric; allowed: theta.iae"),
            "{e}"
        );
        let e = Cost::from_yaml("terms: {theta.itae: -1.0}", "c.yaml").unwrap_err();
        assert!(e.contains("≥ 0"), "{e}");
        let e = Cost::from_yaml("terms: {theta.itae: 0.0}", "c.yaml").unwrap_err();
        assert!(e.contains("nothing to minimise"), "{e}");
        let e = Cost::from_yaml("weights: {}", "c.yaml").unwrap_err();
        assert!(e.contains("not a cost file"), "{e}");
        let c =
            Cost::from_yaml("terms: {x.itae: 0.5, voltage.saturated_time: 10}", "c.yaml").unwrap();
        assert_eq!(c.terms.len(), 2);
        assert_eq!(Cost::parse("itae").unwrap().terms.len(), 2);
        assert!(parse_scenario("quiet:0").is_err());
        assert_eq!(
            parse_scenario("initial-tilt:0.5").unwrap(),
            ("initial-tilt".into(), 0.5)
        );
        assert_eq!(
            parse_scenario("paper-impulse").unwrap(),
            ("paper-impulse".into(), 1.0)
        );
    }
}

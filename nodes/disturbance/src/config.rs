//! The disturbance node's parameters, their validation, and the [`Disturbance`] they build.

use crate::random::{MAX_PUSHES, RandomPushSettings};
use crate::{Injected, Injection, Profile, Pulse, PulseTrain, Ramp, RandomPushes, Step};
use params::{ParamError, Validate, require_finite, require_positive};
use plant_sim::params::RobotParams;
use serde::{Deserialize, Serialize};

/// The displacement the paper's impulse stands for ("1 cm", Fig. 10), m.
pub const PAPER_IMPULSE_DISPLACEMENT_M: f64 = 0.01;
/// The duration of the paper's impulse ("for 0.2 s", Fig. 10), s.
pub const PAPER_IMPULSE_DURATION_S: f64 = 0.2;
/// When our reproduction of the paper's impulse starts, s (the paper does not say).
pub const PAPER_IMPULSE_START_S: f64 = 1.0;

/// Which profile the node plays.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProfileKind {
    /// No disturbance (every value is zero).
    #[default]
    None,
    Pulse,
    Step,
    Ramp,
    PulseTrain,
    RandomPushes,
}

impl ProfileKind {
    pub fn name(self) -> &'static str {
        match self {
            ProfileKind::None => "none",
            ProfileKind::Pulse => "pulse",
            ProfileKind::Step => "step",
            ProfileKind::Ramp => "ramp",
            ProfileKind::PulseTrain => "pulse-train",
            ProfileKind::RandomPushes => "random-pushes",
        }
    }

    /// The keys this profile reads besides `profile` and `injection`.
    pub fn keys(self) -> &'static [&'static str] {
        match self {
            ProfileKind::None => &[],
            ProfileKind::Pulse => &["amplitude", "start_s", "duration_s"],
            ProfileKind::Step => &["amplitude", "start_s"],
            ProfileKind::Ramp => &["slope_per_s", "start_s", "end_s", "hold"],
            ProfileKind::PulseTrain => &["amplitude", "start_s", "width_s", "period_s", "count"],
            ProfileKind::RandomPushes => &[
                "seed",
                "start_s",
                "end_s",
                "mean_interval_s",
                "width_s",
                "amplitude_min",
                "amplitude_max",
                "random_sign",
            ],
        }
    }
}

/// The disturbance node's parameters: flat scalars, as ROS 2 parameters must be.
///
/// | key | profiles | meaning | default |
/// |---|---|---|---|
/// | `profile` | — | `none`, `pulse`, `step`, `ramp`, `pulse-train`, `random-pushes` | `none` |
/// | `injection` | — | `body-force` (N), `pitch-torque` (N·m), `voltage` (V), `position-offset` (m) | `body-force` |
/// | `amplitude` | pulse, step, pulse-train | value while on, in the injection's unit | required |
/// | `start_s` | all but none | when the profile starts | 0 |
/// | `duration_s` | pulse | length of the pulse, > 0 | required |
/// | `slope_per_s` | ramp | rate of rise per second | required |
/// | `end_s` | ramp (optional), random-pushes (required) | ramp: where it stops rising, > `start_s`; pushes: none start at or after it | — |
/// | `hold` | ramp | after `end_s`: keep the value (`true`) or return to zero | `true` |
/// | `width_s` | pulse-train, random-pushes | length of each pulse, > 0 (≤ `period_s`) | required |
/// | `period_s` | pulse-train | start-to-start spacing, > 0 | required |
/// | `count` | pulse-train | number of pulses, ≥ 1 | required |
/// | `seed` | random-pushes | RNG seed (same seed, same pushes, on every platform) | 0 |
/// | `mean_interval_s` | random-pushes | mean start-to-start spacing, > `width_s` | required |
/// | `amplitude_min`, `amplitude_max` | random-pushes | range of push magnitudes, min ≤ max | required |
/// | `random_sign` | random-pushes | negate each push with probability ½ | `false` |
///
/// A key that the chosen profile does not read is an error, so that a typo'd or forgotten
/// setting never silently does nothing. Amplitudes (and a ramp's slope, per second) are bounded
/// by [`Injection`]'s [`max_magnitude`]: 10 kN, 1 kN·m, 1 kV or 1 km, beyond which the plant's
/// state leaves any physical (and soon any finite) range.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceConfig {
    #[serde(default)]
    pub profile: ProfileKind,
    #[serde(default)]
    pub injection: Injection,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slope_per_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_interval_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude_min: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude_max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random_sign: Option<bool>,
}

/// The largest magnitude a profile may reach at `injection`, in its unit: ten thousand times the
/// paper's push for a force, a kilonewton-metre for a torque, the plant's largest voltage limit,
/// the plant's largest initial position.
pub fn max_magnitude(injection: Injection) -> f64 {
    match injection {
        Injection::BodyForce => 1e4,
        Injection::PitchTorque => 1e3,
        Injection::Voltage => 1e3,
        Injection::PositionOffset => 1e3,
    }
}

impl DisturbanceConfig {
    /// The paper's "impulse of 1 cm for 0.2 s" as we read it (see the crate doc): a body-force
    /// pulse of `2·d·α/T²` = 1.05 N for 0.2 s from 1 s, `α` from Table 1.
    pub fn paper_impulse() -> DisturbanceConfig {
        let alpha_kg = RobotParams::table1().alpha();
        let amplitude = 2.0 * PAPER_IMPULSE_DISPLACEMENT_M * alpha_kg
            / (PAPER_IMPULSE_DURATION_S * PAPER_IMPULSE_DURATION_S);
        DisturbanceConfig {
            profile: ProfileKind::Pulse,
            injection: Injection::BodyForce,
            amplitude: Some(amplitude),
            start_s: Some(PAPER_IMPULSE_START_S),
            duration_s: Some(PAPER_IMPULSE_DURATION_S),
            ..DisturbanceConfig::default()
        }
    }

    /// Validates the parameters and builds the disturbance they describe.
    pub fn build(&self) -> Result<Disturbance, ParamError> {
        self.check_keys_used()?;
        let start_s = finite_or("start_s", self.start_s, 0.0)?;
        let profile = match self.profile {
            ProfileKind::None => AnyProfile::None,
            ProfileKind::Pulse => AnyProfile::Pulse(Pulse {
                amplitude: self.required_magnitude("amplitude", self.amplitude)?,
                start_s,
                duration_s: self.required_positive("duration_s", self.duration_s)?,
            }),
            ProfileKind::Step => AnyProfile::Step(Step {
                amplitude: self.required_magnitude("amplitude", self.amplitude)?,
                start_s,
            }),
            ProfileKind::Ramp => {
                let end_s = match self.end_s {
                    Some(end_s) => Some(after_start("end_s", end_s, start_s)?),
                    None if self.hold.is_some() => {
                        return Err(ParamError::new("hold", "applies only when end_s is set"));
                    }
                    None => None,
                };
                AnyProfile::Ramp(Ramp {
                    slope_per_s: self.required_magnitude("slope_per_s", self.slope_per_s)?,
                    start_s,
                    end_s,
                    hold: self.hold.unwrap_or(true),
                })
            }
            ProfileKind::PulseTrain => {
                let width_s = self.required_positive("width_s", self.width_s)?;
                let period_s = self.required_positive("period_s", self.period_s)?;
                if width_s > period_s {
                    return Err(ParamError::new(
                        "width_s",
                        format!("must be ≤ period_s = {period_s} (got {width_s})"),
                    ));
                }
                let count = self.required("count", self.count)?;
                if count == 0 {
                    return Err(ParamError::new("count", "must be ≥ 1 (got 0)"));
                }
                AnyProfile::PulseTrain(PulseTrain {
                    amplitude: self.required_magnitude("amplitude", self.amplitude)?,
                    start_s,
                    width_s,
                    period_s,
                    count,
                })
            }
            ProfileKind::RandomPushes => {
                AnyProfile::RandomPushes(RandomPushes::new(self.random_settings(start_s)?))
            }
        };
        Ok(Disturbance {
            injection: self.injection,
            profile,
        })
    }

    fn random_settings(&self, start_s: f64) -> Result<RandomPushSettings, ParamError> {
        let end_s = after_start("end_s", self.required_finite("end_s", self.end_s)?, start_s)?;
        let width_s = self.required_positive("width_s", self.width_s)?;
        let mean_interval_s = self.required_positive("mean_interval_s", self.mean_interval_s)?;
        if mean_interval_s <= width_s {
            return Err(ParamError::new(
                "mean_interval_s",
                format!(
                    "must be > width_s = {width_s} so that pushes do not overlap (got {mean_interval_s})"
                ),
            ));
        }
        // half the cap: the schedule is generated up front, and the count is random
        let expected_pushes = (end_s - start_s) / mean_interval_s;
        if expected_pushes > (MAX_PUSHES / 2) as f64 {
            return Err(ParamError::new(
                "mean_interval_s",
                format!(
                    "gives about {expected_pushes:.0} pushes between start_s and end_s; at most {} are allowed",
                    MAX_PUSHES / 2
                ),
            ));
        }
        let amplitude_min = self.required_magnitude("amplitude_min", self.amplitude_min)?;
        let amplitude_max = self.required_magnitude("amplitude_max", self.amplitude_max)?;
        if amplitude_min > amplitude_max {
            return Err(ParamError::new(
                "amplitude_max",
                format!("must be ≥ amplitude_min = {amplitude_min} (got {amplitude_max})"),
            ));
        }
        Ok(RandomPushSettings {
            seed: self.seed.unwrap_or(0),
            start_s,
            end_s,
            mean_interval_s,
            width_s,
            amplitude_min,
            amplitude_max,
            random_sign: self.random_sign.unwrap_or(false),
        })
    }

    /// The profile-specific keys that are set, by name.
    fn keys_set(&self) -> Vec<&'static str> {
        let set = [
            ("amplitude", self.amplitude.is_some()),
            ("start_s", self.start_s.is_some()),
            ("duration_s", self.duration_s.is_some()),
            ("slope_per_s", self.slope_per_s.is_some()),
            ("end_s", self.end_s.is_some()),
            ("hold", self.hold.is_some()),
            ("width_s", self.width_s.is_some()),
            ("period_s", self.period_s.is_some()),
            ("count", self.count.is_some()),
            ("seed", self.seed.is_some()),
            ("mean_interval_s", self.mean_interval_s.is_some()),
            ("amplitude_min", self.amplitude_min.is_some()),
            ("amplitude_max", self.amplitude_max.is_some()),
            ("random_sign", self.random_sign.is_some()),
        ];
        set.iter()
            .filter(|(_, is_set)| *is_set)
            .map(|(key, _)| *key)
            .collect()
    }

    fn check_keys_used(&self) -> Result<(), ParamError> {
        let used = self.profile.keys();
        match self.keys_set().into_iter().find(|key| !used.contains(key)) {
            None => Ok(()),
            Some(key) => {
                let allowed = if used.is_empty() {
                    "none".to_string()
                } else {
                    used.join(", ")
                };
                Err(ParamError::new(
                    key,
                    format!(
                        "not used by profile '{}' (its keys: {allowed})",
                        self.profile.name()
                    ),
                ))
            }
        }
    }

    fn required<T>(&self, key: &str, value: Option<T>) -> Result<T, ParamError> {
        value.ok_or_else(|| {
            ParamError::new(
                key,
                format!("missing (required by profile '{}')", self.profile.name()),
            )
        })
    }

    fn required_finite(&self, key: &str, value: Option<f64>) -> Result<f64, ParamError> {
        let value = self.required(key, value)?;
        require_finite(key, value)?;
        Ok(value)
    }

    /// A required value within ±[`max_magnitude`] of the injection point.
    fn required_magnitude(&self, key: &str, value: Option<f64>) -> Result<f64, ParamError> {
        let value = self.required_finite(key, value)?;
        let bound = max_magnitude(self.injection);
        if value.abs() > bound {
            return Err(ParamError::new(
                key,
                format!(
                    "must be within [-{bound}, {bound}] {} at injection '{}' (got {})",
                    self.injection.unit(),
                    injection_name(self.injection),
                    params::number(value)
                ),
            ));
        }
        Ok(value)
    }

    fn required_positive(&self, key: &str, value: Option<f64>) -> Result<f64, ParamError> {
        let value = self.required(key, value)?;
        require_positive(key, value)?;
        Ok(value)
    }
}

impl Validate for DisturbanceConfig {
    fn validate(&self) -> Result<(), ParamError> {
        self.build().map(drop)
    }
}

fn injection_name(injection: Injection) -> &'static str {
    match injection {
        Injection::BodyForce => "body-force",
        Injection::PitchTorque => "pitch-torque",
        Injection::Voltage => "voltage",
        Injection::PositionOffset => "position-offset",
    }
}

fn finite_or(key: &str, value: Option<f64>, default: f64) -> Result<f64, ParamError> {
    let value = value.unwrap_or(default);
    require_finite(key, value)?;
    Ok(value)
}

fn after_start(key: &str, value: f64, start_s: f64) -> Result<f64, ParamError> {
    require_finite(key, value)?;
    if value > start_s {
        Ok(value)
    } else {
        Err(ParamError::new(
            key,
            format!("must be > start_s = {start_s} (got {value})"),
        ))
    }
}

/// Any of the profiles, as built from a [`DisturbanceConfig`].
#[derive(Clone, Debug, PartialEq)]
pub enum AnyProfile {
    None,
    Pulse(Pulse),
    Step(Step),
    Ramp(Ramp),
    PulseTrain(PulseTrain),
    RandomPushes(RandomPushes),
}

impl Profile for AnyProfile {
    fn value(&self, t_s: f64) -> f64 {
        match self {
            AnyProfile::None => 0.0,
            AnyProfile::Pulse(p) => p.value(t_s),
            AnyProfile::Step(p) => p.value(t_s),
            AnyProfile::Ramp(p) => p.value(t_s),
            AnyProfile::PulseTrain(p) => p.value(t_s),
            AnyProfile::RandomPushes(p) => p.value(t_s),
        }
    }
}

/// A profile at an injection point.
#[derive(Clone, Debug, PartialEq)]
pub struct Disturbance {
    pub injection: Injection,
    pub profile: AnyProfile,
}

impl Disturbance {
    /// The profile's value at `t_s`, in the injection's unit.
    pub fn value(&self, t_s: f64) -> f64 {
        self.profile.value(t_s)
    }

    /// What the disturbance adds to the loop at `t_s`.
    pub fn at(&self, t_s: f64) -> Injected {
        self.injection.inject(self.value(t_s))
    }
}

//! What the tuner varies for each controller: its own parameters, each within bounds, searched
//! in a unit box (`[0, 1]` per parameter, logarithmic where the parameter spans decades).
//!
//! - **PD**: `kp`, `kd` and its position loop's `kp_rad_per_m`, `kd_rad_s_per_m` (negative on
//!   this project's plants, see `position_loop.rs`); `ki` stays as configured.
//! - **LQR**, **MPC**: the diagonal of `Q`; `R` stays as configured, because the gain depends on
//!   `Q/R` only (scaling both gives the same `K`), so tuning `R` too would only add a ridge.
//! - **SMC**: the sliding surface through its three roots (`k1·(s + p₁)(s + p₂)(s + p₃)`, real
//!   and negative, so every candidate surface is Hurwitz; `k1` stays, as it only scales `S`),
//!   the boundary layer, the switching gain as a fraction of the largest one the control
//!   period's Euler step allows (`smc.rs`), and the position loop.
//! - **FLC**: the input scalings, the output scaling and the position loop; the sets and the
//!   rule table stay.

use controller::Strategy;
use controller::config::ControllerConfig;
use controller::flc::FlcConfig;
use controller::lqr::{LqrConfig, LqrMode};
use controller::mpc::MpcConfig;
use controller::pd::PdConfig;
use controller::smc::SmcConfig;
use plant_sim::linearize::LinearModel;

/// One tuned quantity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Parameter {
    /// Its name in reports (a key of `controller.<name>` where it is one).
    pub name: &'static str,
    /// Bounds of its magnitude.
    pub lower: f64,
    pub upper: f64,
    /// Searched on a logarithmic scale.
    pub log: bool,
    /// −1 for a parameter whose values are negative (bounds are then of `−value`).
    pub sign: f64,
}

impl Parameter {
    const fn log(name: &'static str, lower: f64, upper: f64) -> Parameter {
        Parameter {
            name,
            lower,
            upper,
            log: true,
            sign: 1.0,
        }
    }

    const fn negative_log(name: &'static str, lower: f64, upper: f64) -> Parameter {
        Parameter {
            name,
            lower,
            upper,
            log: true,
            sign: -1.0,
        }
    }

    /// The value at `u ∈ [0, 1]` (clamped).
    pub fn value(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        let magnitude = if self.log {
            (self.lower.ln() + u * (self.upper.ln() - self.lower.ln())).exp()
        } else {
            self.lower + u * (self.upper - self.lower)
        };
        self.sign * magnitude
    }

    /// The position of `value` in `[0, 1]`, clamped to the bounds.
    pub fn unit(&self, value: f64) -> f64 {
        let magnitude = (self.sign * value).clamp(self.lower, self.upper);
        let u = if self.log {
            (magnitude.ln() - self.lower.ln()) / (self.upper.ln() - self.lower.ln())
        } else {
            (magnitude - self.lower) / (self.upper - self.lower)
        };
        u.clamp(0.0, 1.0)
    }
}

/// The tunable parameters of one controller and how they map onto its configuration.
#[derive(Clone, Debug)]
pub struct Space {
    pub strategy: Strategy,
    pub parameters: Vec<Parameter>,
    /// What stays fixed, for the report.
    pub fixed: &'static str,
}

const POSITION_LOOP: [Parameter; 2] = [
    Parameter::negative_log("position_loop.kp_rad_per_m", 0.005, 30.0),
    Parameter::negative_log("position_loop.kd_rad_s_per_m", 0.005, 30.0),
];

/// The space of `strategy`, `None` for a controller the tuner does not know.
pub fn space(strategy: Strategy) -> Option<Space> {
    let (parameters, fixed): (Vec<Parameter>, &'static str) = if strategy == Strategy::PD {
        (
            vec![
                Parameter::log("kp", 5.0, 2000.0),
                Parameter::log("kd", 0.1, 200.0),
                POSITION_LOOP[0],
                POSITION_LOOP[1],
            ],
            "ki",
        )
    } else if strategy == Strategy::LQR || strategy == Strategy::MPC {
        (
            vec![
                Parameter::log("q_diagonal[0]", 1e-4, 1e8),
                Parameter::log("q_diagonal[1]", 1e-4, 1e8),
                Parameter::log("q_diagonal[2]", 1e-4, 1e8),
                Parameter::log("q_diagonal[3]", 1e-4, 1e8),
            ],
            if strategy == Strategy::LQR {
                "r (the gain depends on Q/R only), mode, discrete"
            } else {
                "r (the gain depends on Q/R only), horizon, prediction_step_s, solver settings"
            },
        )
    } else if strategy == Strategy::SMC {
        (
            vec![
                Parameter::log("surface root p1 (rad/s)", 0.1, 200.0),
                Parameter::log("surface root p2 (rad/s)", 0.1, 200.0),
                Parameter::log("surface root p3 (rad/s)", 0.1, 200.0),
                Parameter::log("boundary_layer", 0.05, 100.0),
                Parameter::log(
                    "switching_gain (fraction of the Euler-stable maximum)",
                    1e-4,
                    0.95,
                ),
                POSITION_LOOP[0],
                POSITION_LOOP[1],
            ],
            "k1 (it only scales S), reaching_rate_per_s, integral_limit_rad_s, start_on_surface",
        )
    } else if strategy == Strategy::FLC {
        (
            vec![
                Parameter::log("error_scale_per_rad", 0.1, 100.0),
                Parameter::log("error_rate_scale_per_rad_s", 0.005, 10.0),
                Parameter::log("output_scale_v", 0.5, 200.0),
                POSITION_LOOP[0],
                POSITION_LOOP[1],
            ],
            "the fuzzy sets, the rule table, inference, table_size",
        )
    } else {
        return None;
    };
    Some(Space {
        strategy,
        parameters,
        fixed,
    })
}

/// The largest switching gain for which the SMC's Euler step is stable (`smc.rs`), V/s.
fn smc_switching_limit(c: &SmcConfig, model: &LinearModel, period_s: f64) -> f64 {
    let b4 = model.b[3];
    ((1.0 / period_s - c.reaching_rate_per_s) * c.boundary_layer / (c.k1 * b4).abs()).max(0.0)
}

/// The real roots' magnitudes of `s³ + a·s² + b·s + c` (for the SMC's starting point): the
/// magnitudes of all three roots, which for a Hurwitz cubic with real roots are the `p`s.
fn cubic_root_magnitudes(a: f64, b: f64, c: f64) -> [f64; 3] {
    let companion = nalgebra::Matrix3::new(-a, -b, -c, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
    let roots = companion.complex_eigenvalues();
    let mut out = [roots[0].norm(), roots[1].norm(), roots[2].norm()];
    out.sort_by(|x, y| y.total_cmp(x));
    out
}

impl Space {
    /// The configured values of the parameters (the starting point).
    pub fn values_of(&self, config: &ControllerConfig, model: &LinearModel) -> Vec<f64> {
        let s = self.strategy;
        if s == Strategy::PD {
            let c = config.builtin::<PdConfig>();
            vec![
                c.kp,
                c.kd,
                c.position_loop.kp_rad_per_m,
                c.position_loop.kd_rad_s_per_m,
            ]
        } else if s == Strategy::LQR {
            config.builtin::<LqrConfig>().q_diagonal.to_vec()
        } else if s == Strategy::MPC {
            config.builtin::<MpcConfig>().q_diagonal.to_vec()
        } else if s == Strategy::SMC {
            let c = config.builtin::<SmcConfig>();
            let p = cubic_root_magnitudes(c.k2 / c.k1, c.k3 / c.k1, c.k4 / c.k1);
            let limit = smc_switching_limit(c, model, config.control_period_s);
            vec![
                p[0],
                p[1],
                p[2],
                c.boundary_layer,
                if limit > 0.0 {
                    c.switching_gain / limit
                } else {
                    0.0
                },
                c.position_loop.kp_rad_per_m,
                c.position_loop.kd_rad_s_per_m,
            ]
        } else {
            let c = config.builtin::<FlcConfig>();
            vec![
                c.error_scale_per_rad,
                c.error_rate_scale_per_rad_s,
                c.output_scale_v,
                c.position_loop.kp_rad_per_m,
                c.position_loop.kd_rad_s_per_m,
            ]
        }
    }

    /// `config` with the parameters set to `values`.
    pub fn apply(
        &self,
        config: &ControllerConfig,
        model: &LinearModel,
        values: &[f64],
    ) -> ControllerConfig {
        let mut out = config.clone();
        let s = self.strategy;
        let v = values;
        if s == Strategy::PD {
            let mut c = *config.builtin::<PdConfig>();
            c.kp = v[0];
            c.kd = v[1];
            c.position_loop.kp_rad_per_m = v[2];
            c.position_loop.kd_rad_s_per_m = v[3];
            out.set_law(c);
        } else if s == Strategy::LQR {
            let mut c = *config.builtin::<LqrConfig>();
            c.mode = LqrMode::Weights;
            c.q_diagonal = [v[0], v[1], v[2], v[3]];
            out.set_law(c);
        } else if s == Strategy::MPC {
            let mut c = *config.builtin::<MpcConfig>();
            c.q_diagonal = [v[0], v[1], v[2], v[3]];
            out.set_law(c);
        } else if s == Strategy::SMC {
            let mut c = *config.builtin::<SmcConfig>();
            let (p1, p2, p3) = (v[0], v[1], v[2]);
            c.k2 = c.k1 * (p1 + p2 + p3);
            c.k3 = c.k1 * (p1 * p2 + p1 * p3 + p2 * p3);
            c.k4 = c.k1 * p1 * p2 * p3;
            c.boundary_layer = v[3];
            c.switching_gain = v[4] * smc_switching_limit(&c, model, config.control_period_s);
            c.position_loop.kp_rad_per_m = v[5];
            c.position_loop.kd_rad_s_per_m = v[6];
            out.set_law(c);
        } else {
            let mut c = config.builtin::<FlcConfig>().clone();
            c.error_scale_per_rad = v[0];
            c.error_rate_scale_per_rad_s = v[1];
            c.output_scale_v = v[2];
            c.position_loop.kp_rad_per_m = v[3];
            c.position_loop.kd_rad_s_per_m = v[4];
            out.set_law(c);
        }
        out
    }

    /// The parameter values at a point of the unit box.
    pub fn values_at(&self, unit: &[f64]) -> Vec<f64> {
        self.parameters
            .iter()
            .zip(unit)
            .map(|(p, u)| p.value(*u))
            .collect()
    }

    /// The point of the unit box of `values` (clamped to the bounds).
    pub fn unit_of(&self, values: &[f64]) -> Vec<f64> {
        self.parameters
            .iter()
            .zip(values)
            .map(|(p, v)| p.unit(*v))
            .collect()
    }

    /// The parameter-file keys (under `controller.<name>`) and values a point sets, for the
    /// preset.
    pub fn keys(
        &self,
        config: &ControllerConfig,
        model: &LinearModel,
        values: &[f64],
    ) -> Vec<(String, String)> {
        let tuned = self.apply(config, model, values);
        let s = self.strategy;
        let number = yaml_number;
        let pairs: Vec<(&str, String)> = if s == Strategy::PD {
            let c = tuned.builtin::<PdConfig>();
            vec![
                ("kp", number(c.kp)),
                ("kd", number(c.kd)),
                (
                    "position_loop.kp_rad_per_m",
                    number(c.position_loop.kp_rad_per_m),
                ),
                (
                    "position_loop.kd_rad_s_per_m",
                    number(c.position_loop.kd_rad_s_per_m),
                ),
            ]
        } else if s == Strategy::LQR {
            let c = tuned.builtin::<LqrConfig>();
            vec![
                ("mode", "weights".into()),
                (
                    "q_diagonal",
                    format!("[{}]", c.q_diagonal.map(number).join(", ")),
                ),
            ]
        } else if s == Strategy::MPC {
            let c = tuned.builtin::<MpcConfig>();
            vec![(
                "q_diagonal",
                format!("[{}]", c.q_diagonal.map(number).join(", ")),
            )]
        } else if s == Strategy::SMC {
            let c = tuned.builtin::<SmcConfig>();
            vec![
                ("k2", number(c.k2)),
                ("k3", number(c.k3)),
                ("k4", number(c.k4)),
                ("boundary_layer", number(c.boundary_layer)),
                ("switching_gain", number(c.switching_gain)),
                (
                    "position_loop.kp_rad_per_m",
                    number(c.position_loop.kp_rad_per_m),
                ),
                (
                    "position_loop.kd_rad_s_per_m",
                    number(c.position_loop.kd_rad_s_per_m),
                ),
            ]
        } else {
            let c = tuned.builtin::<FlcConfig>();
            vec![
                ("error_scale_per_rad", number(c.error_scale_per_rad)),
                (
                    "error_rate_scale_per_rad_s",
                    number(c.error_rate_scale_per_rad_s),
                ),
                ("output_scale_v", number(c.output_scale_v)),
                (
                    "position_loop.kp_rad_per_m",
                    number(c.position_loop.kp_rad_per_m),
                ),
                (
                    "position_loop.kd_rad_s_per_m",
                    number(c.position_loop.kd_rad_s_per_m),
                ),
            ]
        };
        pairs
            .into_iter()
            .map(|(k, v)| (format!("{}.{k}", s.name()), v))
            .collect()
    }
}

/// `v` in its shortest round-trip form, always with a decimal point (`1.0e-5`, not `1e-5`,
/// which YAML 1.1 readers such as ROS 2's take for a string).
pub fn yaml_number(v: f64) -> String {
    let text = format!("{v:?}");
    if text.contains('.') || !v.is_finite() {
        return text;
    }
    match text.split_once('e') {
        Some((mantissa, exponent)) => format!("{mantissa}.0e{exponent}"),
        None => format!("{text}.0"),
    }
}

//! The batch runner: many closed-loop runs, four at a time across SIMD lanes.
//!
//! # The loop
//! Each run is the loop of `balancebot sim` (`balancebot::runner::run_closed_loop` with the
//! controller behind `controller::supervisor::Supervisor`, built by
//! `ControllerConfig::build`, the safety cutoff included), period by period:
//! 1. at `t_k = k·period` the controller reads the state (minus a position-offset disturbance,
//!    plus the `lab.sensor` bias and noise) and returns its command;
//! 2. the command, `lab.control_delay_periods` periods late, plus a voltage disturbance, and
//!    the body-force / pitch-torque disturbance at `t_k`, are held over `[t_k, t_k + period)`
//!    while the plant integrates (RK4 substeps, non-finite inputs zeroed, the motor limit);
//! 3. row `k` records `t_k`, θ, x and the voltage applied over the following interval.
//!
//! What differs from the scalar runner is only how the plant is integrated: the nonlinear
//! plant's RK4 for four runs at once, in structure-of-arrays form ([`crate::lanes`]), with the
//! same operations in the same order as `plant_sim`'s `NonlinearPlant` and `rk4_step`, and the
//! lanes' own `sin_cos` (≤ 2 ulp from the platform's). The controllers run per lane, through
//! the same `Supervisor` as the node: every registered controller takes part, unchanged. A
//! controller is built once per worker and configuration and restarted per run
//! (`Supervisor::restart`, equal to a fresh build: tested). The paper's linear plant, and runs
//! whose period or step differ from their batch's, go through `plant_sim::Simulator` per run.
//!
//! # A run ends at its fall
//! A run whose tilt passes the fall limit (`controller.safety.fall_tilt_limit_rad`) ends at
//! that sample: the plant has no floor, so what it would integrate after it (a body swinging
//! through the ground, the motors cut off) is not the robot's. Its row is the last recorded,
//! its metrics are those of the rows up to it, and `fell_at_s` says when. This is the one early
//! end: a run that has settled still runs to the end, because the integrals and the final
//! window's steady-state error would change if it stopped (tested: a run's record equals
//! `balancebot::scenario::execute`'s full trajectory cut at the fall).

// Lane-indexed loops are the structure-of-arrays form the vectoriser needs.
#![allow(clippy::needless_range_loop)]

use crate::config::{Configurator, RunConfig, SensorConfig};
use crate::lanes::{F4, LANES, sin_cos};
use crate::metrics::{self, Effort, Response};
use controller::Strategy;
use controller::supervisor::Supervisor;
use controller::switching::SwitchingController;
use disturbance::{Disturbance, Injected, ProfileKind};
use plant_sim::params::{PlantConfig, PlantModel};
use plant_sim::simulator::Simulator;
use plant_sim::{PlantInput, State};
use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// The bumpless transfer's time constant, s: `balancebot sim`'s (it never switches).
const BUMPLESS_TIME_CONSTANT_S: f64 = 0.1;

/// A run to simulate.
#[derive(Clone, Debug)]
pub struct Prepared {
    pub strategy: Strategy,
    pub config: RunConfig,
    /// Seeds the sensor noise (with `lab.sensor.seed`): the run's sample index.
    pub sample: u64,
    /// Runs with the same key share built controllers (the strategy and its overrides).
    pub controller_key: String,
}

/// The metrics of a run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub tilt: Response,
    pub position: Response,
    pub voltage: Effort,
}

/// What a run gave.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Never past the fall limit, and θ back within its settling band by the end.
    pub survived: bool,
    /// When |θ| first passed the fall limit, s.
    pub fell_at_s: Option<f64>,
    /// Rows recorded (up to the fall, or all).
    pub rows: usize,
    /// `None` when the run fell before the disturbance's onset (nothing to measure from).
    pub metrics: Option<Metrics>,
}

/// Row `k` of a run, for replaying one (`balancebot sim --run-of`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    pub time_s: f64,
    pub state: State,
    pub commanded_voltage_v: f64,
    pub applied_voltage_v: f64,
    pub disturbance: f64,
    pub controller_saturated: bool,
    pub plant_saturated: bool,
    pub rejected_non_finite_input: bool,
}

/// The disturbance of a configuration, built, and its onset.
pub fn disturbance(config: &RunConfig) -> Result<(Option<Disturbance>, f64), String> {
    match &config.disturbance {
        Some(d) if d.profile != ProfileKind::None => {
            let built = d.build().map_err(|e| format!("disturbance: {e}"))?;
            Ok((Some(built), d.start_s.unwrap_or(0.0)))
        }
        _ => Ok((None, 0.0)),
    }
}

/// The coefficients of the nonlinear plant, computed as `NonlinearPlant::new` and
/// `with_viscous_friction` compute them.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Coefficients {
    alpha: f64,
    beta: f64,
    mp_l: f64,
    mp_g_l: f64,
    length_m: f64,
    x_per_volt: f64,
    x_damping: f64,
    tilt_per_volt: f64,
    tilt_back_emf: f64,
}

impl Coefficients {
    fn of(plant: &PlantConfig) -> Coefficients {
        let robot = &plant.robot;
        let km = robot.motor_torque_constant_n_m_per_a;
        let ke = robot.back_emf_constant_v_s_per_rad;
        let ra = robot.armature_resistance_ohm;
        let r = robot.wheel_radius_m;
        let l = robot.pendulum_length_m;
        let mp = robot.pendulum_mass_kg;
        let mut x_damping = 2.0 * km * ke / (ra * r * r);
        x_damping += plant.viscous_friction_n_s_per_m - 0.0;
        Coefficients {
            alpha: robot.alpha(),
            beta: robot.beta(),
            mp_l: mp * l,
            mp_g_l: mp * robot.gravity_m_s2 * l,
            length_m: l,
            x_per_volt: 2.0 * km / (ra * r),
            x_damping,
            tilt_per_volt: 2.0 * km / ra,
            tilt_back_emf: 2.0 * km * ke / (ra * r),
        }
    }
}

/// Four plants' coefficients, lane by lane.
#[derive(Clone, Copy, Default)]
struct Plants {
    alpha: F4,
    beta: F4,
    mp_l: F4,
    mp_g_l: F4,
    length_m: F4,
    x_per_volt: F4,
    x_damping: F4,
    tilt_per_volt: F4,
    tilt_back_emf: F4,
}

impl Plants {
    fn set(&mut self, lane: usize, c: &Coefficients) {
        self.alpha.0[lane] = c.alpha;
        self.beta.0[lane] = c.beta;
        self.mp_l.0[lane] = c.mp_l;
        self.mp_g_l.0[lane] = c.mp_g_l;
        self.length_m.0[lane] = c.length_m;
        self.x_per_volt.0[lane] = c.x_per_volt;
        self.x_damping.0[lane] = c.x_damping;
        self.tilt_per_volt.0[lane] = c.tilt_per_volt;
        self.tilt_back_emf.0[lane] = c.tilt_back_emf;
    }
}

/// Four states, lane by lane: `[x, ẋ, θ, θ̇]`.
#[derive(Clone, Copy, Default)]
struct States([F4; 4]);

/// Four held inputs.
#[derive(Clone, Copy, Default)]
struct Inputs {
    voltage_v: F4,
    body_force_n: F4,
    pitch_torque_n_m: F4,
}

/// `NonlinearPlant::derivative`, four lanes at once.
#[inline(always)]
fn derivative(p: &Plants, s: &States, u: &Inputs) -> States {
    let [_, xd, th, thd] = s.0;
    let (sn, c) = sin_cos(th);
    let v = u.voltage_v;
    let f = u.body_force_n;
    let q_x = p.mp_l * thd * thd * sn + p.x_per_volt * v - p.x_damping * xd + f;
    let q_th = p.mp_g_l * sn + p.tilt_per_volt * v - p.tilt_back_emf * xd
        + f * p.length_m * c
        + u.pitch_torque_n_m;
    let m12 = p.mp_l * c;
    let inv_det = F4::splat(1.0) / (p.alpha * p.beta - m12 * m12);
    let xdd = (p.beta * q_x - m12 * q_th) * inv_det;
    let thdd = (p.alpha * q_th - m12 * q_x) * inv_det;
    States([xd, xdd, thd, thdd])
}

#[inline(always)]
fn axpy(s: &States, k: &States, h: f64) -> States {
    States([
        s.0[0] + k.0[0] * h,
        s.0[1] + k.0[1] * h,
        s.0[2] + k.0[2] * h,
        s.0[3] + k.0[3] * h,
    ])
}

/// `plant_sim::rk4::rk4_step`, four lanes at once.
#[inline(always)]
fn rk4_step(p: &Plants, s: &States, u: &Inputs, h: f64) -> States {
    let half = 0.5 * h;
    let k1 = derivative(p, s, u);
    let k2 = derivative(p, &axpy(s, &k1, half), u);
    let k3 = derivative(p, &axpy(s, &k2, half), u);
    let k4 = derivative(p, &axpy(s, &k3, h), u);
    let sixth = h / 6.0;
    let mut out = States::default();
    for i in 0..4 {
        out.0[i] = s.0[i] + (k1.0[i] + (k2.0[i] + k3.0[i]) * 2.0 + k4.0[i]) * sixth;
    }
    out
}

#[inline(always)]
fn integrate(p: &Plants, s: &States, u: &Inputs, h: f64, n: usize) -> States {
    let mut s = *s;
    for _ in 0..n {
        s = rk4_step(p, &s, u, h);
    }
    s
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn integrate_avx2(p: &Plants, s: &States, u: &Inputs, h: f64, n: usize) -> States {
    integrate(p, s, u, h, n)
}

/// The integration of one control period, AVX2 where the processor has it (the same
/// operations, so the same bits, as without).
fn integrate_lanes(p: &Plants, s: &States, u: &Inputs, h: f64, n: usize) -> States {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor supports AVX2 (checked just above).
            return unsafe { integrate_avx2(p, s, u, h, n) };
        }
    }
    integrate(p, s, u, h, n)
}

/// `Simulator::advance`'s substeps for a period: `n` steps of `h`.
fn substeps(period_s: f64, step_s: f64) -> (usize, f64) {
    let n = (period_s / step_s - 1e-9).ceil().max(1.0) as usize;
    (n, period_s / n as f64)
}

/// `Simulator::advance`'s input conditioning: non-finite components zeroed, the voltage clipped.
fn condition(input: PlantInput, limit_v: Option<f64>) -> (PlantInput, bool, bool) {
    let mut rejected = false;
    let mut finite_or_zero = |v: f64| {
        if v.is_finite() {
            v
        } else {
            rejected = true;
            0.0
        }
    };
    let mut applied = PlantInput {
        voltage_v: finite_or_zero(input.voltage_v),
        body_force_n: finite_or_zero(input.body_force_n),
        pitch_torque_n_m: finite_or_zero(input.pitch_torque_n_m),
    };
    let mut saturated = false;
    if let Some(limit) = limit_v
        && applied.voltage_v.abs() > limit
    {
        saturated = true;
        applied.voltage_v = applied.voltage_v.clamp(-limit, limit);
    }
    (applied, rejected, saturated)
}

fn sample_disturbance(disturbance: Option<&Disturbance>, time_s: f64) -> (f64, Injected) {
    match disturbance {
        Some(d) => {
            let value = d.value(time_s);
            (value, d.injection.inject(value))
        }
        None => (0.0, Injected::default()),
    }
}

/// splitmix64's finaliser: decorrelates nearby seeds.
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A uniform number in `[0, 1)` with 53 random bits.
pub fn unit(rng: &mut Pcg64Mcg) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Two independent standard normal numbers (Marsaglia's polar method): for draws of a job's
/// values, where a few per run do not matter.
pub fn normal_pair(rng: &mut Pcg64Mcg) -> (f64, f64) {
    loop {
        let u = 2.0 * unit(rng) - 1.0;
        let v = 2.0 * unit(rng) - 1.0;
        let s = u * u + v * v;
        if s > 0.0 && s < 1.0 {
            let f = (-2.0 * s.ln() / s).sqrt();
            return (u * f, v * f);
        }
    }
}

/// Layers of the ziggurat for the standard normal (Marsaglia and Tsang, 2000): 128 layers of
/// equal area `V` under `exp(−x²/2)`, the base one holding the tail beyond `R`.
const ZIGGURAT_R: f64 = 3.442_619_855_899;
const ZIGGURAT_V: f64 = 9.912_563_035_262_17e-3;

struct Ziggurat {
    /// `x[i]`: the right edge of layer `i` (`x[0]` the base's equivalent width, `x[128] = 0`).
    x: [f64; 129],
    /// `exp(−x[i]²/2)`.
    f: [f64; 129],
}

fn ziggurat() -> &'static Ziggurat {
    static TABLE: std::sync::OnceLock<Ziggurat> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let f = |x: f64| (-0.5 * x * x).exp();
        let mut x = [0.0; 129];
        x[0] = ZIGGURAT_V / f(ZIGGURAT_R);
        x[1] = ZIGGURAT_R;
        for i in 2..128 {
            x[i] = (-2.0 * (ZIGGURAT_V / x[i - 1] + f(x[i - 1])).ln()).sqrt();
        }
        x[128] = 0.0;
        let mut fx = [0.0; 129];
        for i in 0..129 {
            fx[i] = f(x[i]);
        }
        fx[0] = 0.0; // the base layer reaches down to the axis
        Ziggurat { x, f: fx }
    })
}

/// A standard normal number by the ziggurat: one 64-bit draw, a table look-up and a compare
/// in 98.8 % of the draws (the sensor noise's generator: two per control period per run).
pub fn normal(rng: &mut Pcg64Mcg) -> f64 {
    let z = ziggurat();
    loop {
        let bits = rng.next_u64();
        let i = (bits & 127) as usize;
        let u = 2.0 * ((bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)) - 1.0;
        let x = u * z.x[i];
        if x.abs() < z.x[i + 1] {
            return x;
        }
        if i == 0 {
            // the tail beyond R (Marsaglia's method)
            loop {
                let a = -(1.0 - unit(rng)).ln() / ZIGGURAT_R;
                let b = -(1.0 - unit(rng)).ln();
                if 2.0 * b > a * a {
                    return (ZIGGURAT_R + a).copysign(u);
                }
            }
        }
        // the wedge between the layer's rectangle and the curve
        let y = z.f[i + 1] + unit(rng) * (z.f[i] - z.f[i + 1]);
        if y < (-0.5 * x * x).exp() {
            return x;
        }
    }
}

/// The sensor between the state and the controller.
struct Sensor {
    config: SensorConfig,
    rng: Option<Pcg64Mcg>,
}

impl Sensor {
    fn new(config: SensorConfig, sample: u64) -> Sensor {
        let noisy = config.tilt_noise_std_rad > 0.0 || config.tilt_rate_noise_std_rad_s > 0.0;
        Sensor {
            config,
            rng: noisy.then(|| Pcg64Mcg::seed_from_u64(mix(config.seed ^ mix(sample)))),
        }
    }

    #[inline]
    fn read(&mut self, state: &mut State) {
        if self.config.is_ideal() {
            return;
        }
        let (a, b) = match &mut self.rng {
            Some(rng) => (normal(rng), normal(rng)),
            None => (0.0, 0.0),
        };
        state.tilt_rad += self.config.tilt_bias_rad + self.config.tilt_noise_std_rad * a;
        state.tilt_rate_rad_s +=
            self.config.tilt_rate_bias_rad_s + self.config.tilt_rate_noise_std_rad_s * b;
    }
}

/// The command's way to the motor: `d` periods late, 0 V before the first arrives (the
/// simulator's input delay when it is whole periods, which never splits a period).
struct Delay {
    line: Vec<f64>,
}

impl Delay {
    fn new(periods: usize) -> Delay {
        Delay {
            line: vec![0.0; periods],
        }
    }

    #[inline]
    fn pass(&mut self, k: usize, command_v: f64) -> f64 {
        if self.line.is_empty() {
            return command_v;
        }
        let slot = k % self.line.len();
        std::mem::replace(&mut self.line[slot], command_v)
    }
}

/// One run's loop state outside the plant.
struct Active {
    slot: usize,
    supervisor: Supervisor,
    key: String,
    disturbance: Option<Disturbance>,
    onset_s: f64,
    period_s: f64,
    periods: usize,
    fall_limit_rad: f64,
    voltage_limit_v: Option<f64>,
    sensor: Sensor,
    delay: Delay,
    k: usize,
    /// The input of the last row (what the plant gets over its interval).
    last_input: PlantInput,
    tilt: Vec<f64>,
    position: Vec<f64>,
    voltage: Vec<f64>,
    rows: Option<Vec<Row>>,
}

/// What a period's controller step decided.
enum Step {
    /// Integrate with this input.
    Continue(PlantInput),
    /// The run is over (the end, or the fall at this row).
    Done { fell: bool },
}

impl Active {
    /// Row `k` at `state`: the controller's command and what the plant gets.
    fn step(&mut self, state: State) -> Step {
        let k = self.k;
        let time_s = 0.0 + k as f64 * self.period_s;
        let (value, injected) = sample_disturbance(self.disturbance.as_ref(), time_s);
        let mut measured = state;
        measured.position_m -= injected.position_reference_offset_m;
        self.sensor.read(&mut measured);
        let output = controller::Controller::update(&mut self.supervisor, &measured, self.period_s);
        let input = injected.applied_to(PlantInput {
            voltage_v: output.voltage_v,
            ..PlantInput::default()
        });
        let last = k == self.periods;
        let fell = state.tilt_rad.abs() > self.fall_limit_rad;
        let motor = if self.delay.line.is_empty() {
            input
        } else {
            // as the simulator's queue: a non-finite command travels as 0 V
            let v = if input.voltage_v.is_finite() {
                input.voltage_v
            } else {
                0.0
            };
            PlantInput {
                voltage_v: self.delay.pass(k, v),
                ..input
            }
        };
        let (applied, rejected, saturated) = condition(motor, self.voltage_limit_v);
        let applied_v = if last {
            input.voltage_v
        } else {
            applied.voltage_v
        };
        self.tilt.push(state.tilt_rad);
        self.position.push(state.position_m);
        self.voltage.push(applied_v);
        if let Some(rows) = &mut self.rows {
            rows.push(Row {
                time_s,
                state,
                commanded_voltage_v: output.voltage_v,
                applied_voltage_v: applied_v,
                disturbance: value,
                controller_saturated: output.saturated,
                plant_saturated: !last && saturated,
                rejected_non_finite_input: !last && rejected,
            });
        }
        self.k += 1;
        self.last_input = applied;
        if last || fell {
            Step::Done { fell }
        } else {
            Step::Continue(applied)
        }
    }

    /// What the plant applied over the last row's interval (the scalar path's simulator).
    fn applied(&mut self, voltage_v: f64, saturated: bool) {
        if let Some(v) = self.voltage.last_mut() {
            *v = voltage_v;
        }
        if let Some(row) = self.rows.as_mut().and_then(|r| r.last_mut()) {
            row.applied_voltage_v = voltage_v;
            row.plant_saturated = saturated;
        }
    }

    fn outcome(&self, fell: bool) -> Outcome {
        let tilt = metrics::response(&self.tilt, self.period_s, self.onset_s);
        let position = metrics::response(&self.position, self.period_s, self.onset_s);
        let voltage = metrics::effort(&self.voltage, self.period_s, self.voltage_limit_v);
        let metrics = tilt.zip(position).map(|(tilt, position)| Metrics {
            tilt,
            position,
            voltage,
        });
        let settled = metrics.is_some_and(|m| m.tilt.settling_time_s.is_some());
        Outcome {
            survived: !fell && settled,
            fell_at_s: fell.then(|| 0.0 + (self.tilt.len() - 1) as f64 * self.period_s),
            rows: self.tilt.len(),
            metrics,
        }
    }
}

/// A worker's built controllers, by key, ready to restart.
#[derive(Default)]
pub struct Pool {
    idle: HashMap<String, Vec<Supervisor>>,
}

/// Keys kept before the pool is emptied (a sweep over controller gains has a key per point).
const POOL_KEYS: usize = 64;

impl Pool {
    fn take(&mut self, run: &Prepared, configurator: &Configurator) -> Result<Supervisor, String> {
        if let Some(mut s) = self.idle.get_mut(&run.controller_key).and_then(Vec::pop) {
            s.restart();
            return Ok(s);
        }
        build_supervisor(run, configurator)
    }

    fn give(&mut self, key: String, supervisor: Supervisor) {
        if self.idle.len() >= POOL_KEYS && !self.idle.contains_key(&key) {
            self.idle.clear();
        }
        self.idle.entry(key).or_default().push(supervisor);
    }
}

/// A freshly built supervisor for the run (as `balancebot::scenario::execute` builds it, on the
/// nominal design model).
pub fn build_supervisor(run: &Prepared, configurator: &Configurator) -> Result<Supervisor, String> {
    let switching = SwitchingController::for_strategy(
        run.config.controller.clone(),
        run.strategy,
        *configurator.design_model(),
        BUMPLESS_TIME_CONSTANT_S,
    )
    .map_err(|e| format!("controller: {e}"))?;
    Ok(Supervisor::new(switching))
}

fn activate(
    slot: usize,
    run: &Prepared,
    supervisor: Supervisor,
    record_rows: bool,
    delay_periods: usize,
) -> Result<Active, String> {
    let (disturbance, onset_s) = disturbance(&run.config)?;
    let period_s = run.config.controller.control_period_s;
    let periods = (run.config.duration_s / period_s).round() as usize;
    Ok(Active {
        slot,
        supervisor,
        key: run.controller_key.clone(),
        disturbance,
        onset_s,
        period_s,
        periods,
        fall_limit_rad: run.config.controller.safety.fall_tilt_limit_rad,
        voltage_limit_v: run.config.plant.voltage_limit(),
        sensor: Sensor::new(run.config.lab.sensor, run.sample),
        delay: Delay::new(delay_periods),
        k: 0,
        last_input: PlantInput::default(),
        tilt: Vec::with_capacity(periods + 1),
        position: Vec::with_capacity(periods + 1),
        voltage: Vec::with_capacity(periods + 1),
        rows: record_rows.then(|| Vec::with_capacity(periods + 1)),
    })
}

/// The shape every run of a SIMD batch shares: the nonlinear plant, the control period, and
/// the substeps per period; an input delay of whole periods (within the simulator's 1e-9).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Shape {
    period_s: f64,
    substeps: usize,
    substep_s: f64,
}

fn shape(run: &Prepared) -> Option<Shape> {
    let plant = &run.config.plant;
    if plant.model != PlantModel::Nonlinear {
        return None;
    }
    let period_s = run.config.controller.control_period_s;
    delay_periods(plant.input_delay_s, period_s)?;
    let (substeps, substep_s) = substeps(period_s, plant.integration_step_s);
    Some(Shape {
        period_s,
        substeps,
        substep_s,
    })
}

/// `delay_s` in whole periods, when it is that (to well within the simulator's tolerance).
fn delay_periods(delay_s: f64, period_s: f64) -> Option<usize> {
    let periods = (delay_s / period_s).round();
    ((delay_s - periods * period_s).abs() <= 1e-12 && periods <= 1e6).then_some(periods as usize)
}

/// Runs `runs` and returns their outcomes in order (an error for a run that could not be
/// built). Lanes are refilled as runs end, so a falling run frees its lane early.
pub fn run_batch(
    runs: &[Prepared],
    configurator: &Configurator,
    pool: &mut Pool,
) -> Vec<Result<Outcome, String>> {
    let mut results: Vec<Option<Result<Outcome, String>>> = vec![None; runs.len()];
    let batch_shape = runs.iter().find_map(shape);
    let mut simd = Vec::new();
    for (i, run) in runs.iter().enumerate() {
        if batch_shape.is_some() && shape(run) == batch_shape {
            simd.push(i);
        } else {
            results[i] = Some(run_scalar(run, configurator, pool, false).map(|(o, _)| o));
        }
    }
    if let Some(shape) = batch_shape {
        run_lanes(
            runs,
            &simd,
            shape,
            configurator,
            pool,
            false,
            &mut |slot, result, _| {
                results[slot] = Some(result);
            },
        );
    }
    results
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err("not run".into())))
        .collect()
}

/// One run, exactly as in a batch, with every row: for replaying it.
pub fn replay(run: &Prepared, configurator: &Configurator) -> Result<(Outcome, Vec<Row>), String> {
    let mut pool = Pool::default();
    match shape(run) {
        None => run_scalar(run, configurator, &mut pool, true),
        Some(shape) => {
            let mut out = None;
            run_lanes(
                std::slice::from_ref(run),
                &[0],
                shape,
                configurator,
                &mut pool,
                true,
                &mut |_, result, rows| out = Some(result.map(|o| (o, rows))),
            );
            out.unwrap_or_else(|| Err("not run".into()))
        }
    }
}

type Finish<'a> = dyn FnMut(usize, Result<Outcome, String>, Vec<Row>) + 'a;

fn run_lanes(
    runs: &[Prepared],
    order: &[usize],
    shape: Shape,
    configurator: &Configurator,
    pool: &mut Pool,
    record_rows: bool,
    finish: &mut Finish<'_>,
) {
    let mut next = 0;
    let mut lanes: [Option<Active>; LANES] = Default::default();
    let mut plants = Plants::default();
    let mut states = States::default();
    let mut inputs = Inputs::default();
    // idle lanes integrate a harmless copy of the first plant at rest
    if let Some(&first) = order.first() {
        let c = Coefficients::of(&runs[first].config.plant);
        for lane in 0..LANES {
            plants.set(lane, &c);
        }
    }
    loop {
        // fill free lanes
        for lane in 0..LANES {
            while lanes[lane].is_none() && next < order.len() {
                let slot = order[next];
                next += 1;
                let run = &runs[slot];
                let started = pool.take(run, configurator).and_then(|s| {
                    let d = delay_periods(run.config.plant.input_delay_s, shape.period_s);
                    activate(slot, run, s, record_rows, d.unwrap_or(0))
                });
                match started {
                    Ok(active) => {
                        plants.set(lane, &Coefficients::of(&run.config.plant));
                        let s = run.config.plant.initial_state.to_state();
                        for (i, v) in [s.position_m, s.velocity_m_s, s.tilt_rad, s.tilt_rate_rad_s]
                            .into_iter()
                            .enumerate()
                        {
                            states.0[i].0[lane] = v;
                        }
                        lanes[lane] = Some(active);
                    }
                    Err(e) => finish(slot, Err(e), Vec::new()),
                }
            }
        }
        if lanes.iter().all(Option::is_none) {
            break;
        }
        // the controllers, lane by lane
        for lane in 0..LANES {
            let Some(active) = &mut lanes[lane] else {
                continue;
            };
            let state = State {
                position_m: states.0[0].0[lane],
                velocity_m_s: states.0[1].0[lane],
                tilt_rad: states.0[2].0[lane],
                tilt_rate_rad_s: states.0[3].0[lane],
            };
            match active.step(state) {
                Step::Continue(input) => {
                    inputs.voltage_v.0[lane] = input.voltage_v;
                    inputs.body_force_n.0[lane] = input.body_force_n;
                    inputs.pitch_torque_n_m.0[lane] = input.pitch_torque_n_m;
                }
                Step::Done { fell } => {
                    let mut done = lanes[lane].take().expect("the lane is active");
                    let outcome = done.outcome(fell);
                    let rows = done.rows.take().unwrap_or_default();
                    pool.give(std::mem::take(&mut done.key), done.supervisor);
                    finish(done.slot, Ok(outcome), rows);
                    for i in 0..4 {
                        states.0[i].0[lane] = 0.0;
                    }
                    inputs.voltage_v.0[lane] = 0.0;
                    inputs.body_force_n.0[lane] = 0.0;
                    inputs.pitch_torque_n_m.0[lane] = 0.0;
                }
            }
        }
        if lanes.iter().all(Option::is_none) {
            continue;
        }
        // the plants, four at once
        let before = states;
        states = integrate_lanes(&plants, &states, &inputs, shape.substep_s, shape.substeps);
        for lane in 0..LANES {
            if lanes[lane].is_some() && !(0..4).all(|i| states.0[i].lane_finite(lane)) {
                // as the simulator: a non-finite result leaves the state where it was
                for i in 0..4 {
                    states.0[i].0[lane] = before.0[i].0[lane];
                }
            }
        }
    }
}

/// One run through `plant_sim::Simulator` (the scalar runner's plant).
pub fn run_scalar(
    run: &Prepared,
    configurator: &Configurator,
    pool: &mut Pool,
    record_rows: bool,
) -> Result<(Outcome, Vec<Row>), String> {
    let mut simulator =
        Simulator::from_config(&run.config.plant).map_err(|e| format!("plant_sim: {e}"))?;
    let supervisor = pool.take(run, configurator)?;
    // the simulator delays the input itself
    let mut active = activate(0, run, supervisor, record_rows, 0)?;
    let fell = loop {
        match active.step(simulator.state()) {
            Step::Continue(input) => {
                let report = simulator.advance(input, active.period_s);
                // the simulator's input delay decides what reached the motor
                active.applied(report.applied_voltage_v, report.saturated);
            }
            Step::Done { fell } => {
                if fell && active.k <= active.periods {
                    // the fall's row: what the (delaying) plant would apply over its interval
                    let report = simulator.advance(active.last_input, active.period_s);
                    active.applied(report.applied_voltage_v, report.saturated);
                }
                break fell;
            }
        }
    };
    let outcome = active.outcome(fell);
    let rows = active.rows.take().unwrap_or_default();
    pool.give(std::mem::take(&mut active.key), active.supervisor);
    Ok((outcome, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ziggurat_draws_standard_normal_numbers() {
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        let n = 2_000_000;
        let (mut sum, mut sq, mut beyond2, mut beyond35) = (0.0, 0.0, 0u32, 0u32);
        for _ in 0..n {
            let x = normal(&mut rng);
            sum += x;
            sq += x * x;
            beyond2 += u32::from(x.abs() > 2.0);
            beyond35 += u32::from(x.abs() > 3.5);
        }
        let n = n as f64;
        let (mean, var) = (sum / n, sq / n - (sum / n).powi(2));
        assert!(mean.abs() < 3e-3, "mean {mean}");
        assert!((var - 1.0).abs() < 4e-3, "variance {var}");
        // P(|X| > 2) = 0.04550, P(|X| > 3.5) = 4.653e-4 (the tail beyond R = 3.44 included)
        assert!((f64::from(beyond2) / n - 0.04550).abs() < 6e-4, "{beyond2}");
        assert!(
            (f64::from(beyond35) / n - 4.653e-4).abs() < 8e-5,
            "{beyond35}"
        );
    }
}

//! Benchmark: the MPC's update time when the voltage limit shapes the plan (every update solves
//! the QP), per horizon, on the Table-1 plant's linearisation with a 12 V limit.
//!
//! `cargo bench -p controller --bench mpc_solve [-- --updates N]`. The states are those of a
//! robot recovering from a 0.25 rad lean under the LQR law (so the limit is active), visited
//! in order, each update timed alone; the figures are the median, 99th percentile and maximum
//! of those times (of all updates, and of the ones that solved the QP), the mean number of
//! interior-point iterations per solve (independent of the machine's speed), and how many
//! updates solved the QP, fell back, or needed no solve.

use controller::Controller;
use controller::mpc::{Mpc, MpcConfig};
use plant_sim::State;
use plant_sim::linearize::linearize_upright;
use plant_sim::params::PlantConfig;
use std::hint::black_box;
use std::time::Instant;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let mut updates = 2000usize;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        if arg == "--updates" {
            updates = args
                .next()
                .and_then(|n| n.parse().ok())
                .expect("--updates N");
        }
    }
    let plant = PlantConfig::default().build_plant().expect("Table-1 plant");
    let model = linearize_upright(plant.as_ref());
    // States along a saturated recovery, from the linear model under a clipped LQR law.
    let states: Vec<State> = {
        let k = [-31.6, -35.1, 111.4, 7.9];
        let mut x = [0.0, 0.0, 0.25, 0.0];
        let dt = 0.0005;
        (0..updates)
            .map(|_| {
                let s = State {
                    position_m: x[0],
                    velocity_m_s: x[1],
                    tilt_rad: x[2],
                    tilt_rate_rad_s: x[3],
                };
                let u = -(k[0] * x[0] + k[1] * x[1] + k[2] * x[2] + k[3] * x[3]);
                let u = u.clamp(-12.0, 12.0);
                let dx = model.a * nalgebra::Vector4::from(x) + model.b * u;
                for i in 0..4 {
                    x[i] += dt * dx[i];
                }
                s
            })
            .collect()
    };
    println!("MPC update time with the 12 V limit active, {updates} updates per horizon");
    println!(
        "| horizon N × step | updates: median (µs) | p99 (µs) | QP solves: median (µs) | p99 (µs) | max (µs) | QP solves | mean iterations | fallbacks | no solve |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (horizon, step) in [(20, 0.025), (20, 0.01), (30, 0.02), (50, 0.02)] {
        let config = MpcConfig {
            horizon,
            prediction_step_s: step,
            q_diagonal: [1000.0, 0.0, 15.0, 1.0],
            r: 1.0,
            // generous: the figure is the time a solve takes, not whether it fits a budget
            solver_time_limit_s: 0.1,
            solver_max_iterations: 200,
        };
        let mut mpc = Mpc::new(&config, &model, 12.0).expect("MPC");
        let mut times = Vec::with_capacity(states.len());
        let mut solve_times = Vec::new();
        let mut iterations = 0u64;
        for s in &states {
            let solves_before = mpc.stats().solves;
            let start = Instant::now();
            black_box(mpc.update(black_box(s), 0.001));
            let micros = start.elapsed().as_secs_f64() * 1e6;
            times.push(micros);
            if mpc.stats().solves > solves_before {
                solve_times.push(micros);
                iterations += u64::from(mpc.stats().last_iterations);
            }
        }
        times.sort_by(f64::total_cmp);
        solve_times.sort_by(f64::total_cmp);
        let stats = mpc.stats();
        println!(
            "| {horizon} × {step} s | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {} | {:.1} | {} | {} |",
            percentile(&times, 0.5),
            percentile(&times, 0.99),
            percentile(&solve_times, 0.5),
            percentile(&solve_times, 0.99),
            solve_times[solve_times.len() - 1],
            stats.solves,
            iterations as f64 / stats.solves.max(1) as f64,
            stats.fallbacks,
            stats.unconstrained
        );
    }
}

//! Benchmark: the in-process paper scenario (10 s, 1 kHz control, 1 ms RK4, nonlinear plant)
//! for each controller, as whole runs per second on one thread.
//!
//! `cargo bench -p balancebot --bench paper_scenario [-- --runs N]`. Each figure is the median
//! of N timed runs (after warm-up runs), with the minimum and maximum beside it. Controllers are
//! designed once (LQR solve, FLC lookup surface) and reset before each run. The LQR costs four
//! multiplications per period, so its row is close to the bound the plant integration sets.

use balancebot::runner;
use balancebot::scenario;
use balancebot::setup::{self, Choices};
use controller::Controller as _;
use controller::supervisor::Supervisor;
use controller::switching::SwitchingController;
use plant_sim::params::PlantModel;
use plant_sim::simulator::Simulator;
use std::hint::black_box;
use std::time::{Duration, Instant};

fn median(mut samples: Vec<Duration>) -> (Duration, Duration, Duration) {
    samples.sort();
    (
        samples[0],
        samples[samples.len() / 2],
        samples[samples.len() - 1],
    )
}

fn time_runs(runs: usize, mut one_run: impl FnMut() -> usize) -> (Duration, Duration, Duration) {
    for _ in 0..runs.div_ceil(10).max(3) {
        black_box(one_run());
    }
    let samples = (0..runs)
        .map(|_| {
            let start = Instant::now();
            black_box(one_run());
            start.elapsed()
        })
        .collect();
    median(samples)
}

fn main() {
    let mut runs = 200;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        if arg == "--runs" {
            runs = args.next().and_then(|n| n.parse().ok()).expect("--runs N");
        }
    }
    let choices = Choices {
        plant: Some(PlantModel::Nonlinear),
        scenario: Some("paper-impulse".into()),
        ..Choices::default()
    };
    let setup = setup::load(&choices).expect("built-in configuration loads");
    let model = balancebot::model::linear_model(&setup).expect("model");
    let (disturbance, _) = scenario::disturbance(&setup).expect("disturbance");
    let period_s = setup.controller.control_period_s;
    let duration_s = setup.run.duration_s;
    println!(
        "paper scenario: {duration_s} s, control period {period_s} s, RK4 step {} s, plant {}, preset {}; {runs} timed runs each",
        setup.plant.integration_step_s,
        setup.plant.model.name(),
        setup.preset
    );
    println!("| controller | median ms/run | min | max | runs/s (median) |");
    println!("|---|---|---|---|---|");
    let report = |name: &str, (min, med, max): (Duration, Duration, Duration)| {
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        println!(
            "| {name} | {:.3} | {:.3} | {:.3} | {:.0} |",
            ms(med),
            ms(min),
            ms(max),
            1.0 / med.as_secs_f64()
        );
    };
    for strategy in controller::registry::strategies() {
        // Built once and reset per run: a batch of runs designs the controller (LQR solve, FLC
        // lookup surface, MPC condensing) once, and the figure is about running the scenario.
        // Through the supervisor (safety gate, switching), as `balancebot sim` runs it.
        let switching =
            SwitchingController::for_strategy(setup.controller.clone(), strategy, model, 0.1)
                .expect("controller");
        let mut controller = Supervisor::new(switching);
        let timing = time_runs(runs, || {
            let mut simulator = Simulator::from_config(&setup.plant).expect("plant");
            controller.reset();
            let trajectory = runner::run_closed_loop(
                &mut simulator,
                &mut controller,
                disturbance.as_ref(),
                period_s,
                duration_s,
            );
            trajectory.samples.len()
        });
        report(strategy.name(), timing);
    }
}

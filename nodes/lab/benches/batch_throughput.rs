//! Benchmark: the 10 s paper scenario on the nonlinear plant (`nonlinear-12v`, 1 kHz, 1 ms RK4,
//! the 1.05 N push), as whole runs per second, side by side in one invocation:
//!
//! - `scalar`: the lab's scalar path, one run at a time through `plant_sim::Simulator` (the
//!   loop of `balancebot sim`, equal to it bit for bit: `nodes/balancebot/tests/lab.rs`);
//! - `batch`: the same runs four at a time across SIMD lanes (`lab::batch::run_batch`), one
//!   thread;
//! - `engine ×1`, `engine ×2`: the engine (configuration per run, metrics, records) on one and
//!   on two threads, on a Monte Carlo of `config/uncertainty/default.yaml`.
//!
//! `cargo bench -p lab --bench batch_throughput [-- --runs N --repeats R]`: each figure is the
//! median of R repeats of N runs (rounds interleaved, so the VM's noise hits every variant).

use lab::batch::{Pool, Prepared, run_batch, run_scalar};
use lab::config::Configurator;
use lab::engine::{self, Control, prepare};
use lab::job::Job;
use lab::uncertainty::Uncertainty;
use params::ParameterSet;
use std::time::Instant;

fn base_set() -> ParameterSet {
    let mut set = ParameterSet::new();
    if let Some(defaults) = controller::registry::defaults_file("controller") {
        set.load_str(&defaults, "defaults").unwrap();
    }
    let preset = balancebot_config::preset("nonlinear-12v").unwrap();
    let scenario = balancebot_config::SCENARIOS[0];
    for file in [balancebot_config::ROBOT, preset, scenario] {
        set.load_str(file.text, file.path).unwrap();
    }
    set
}

/// This process's CPU time, s (user + system, all threads): on the shared VM, runs per CPU
/// second is the figure other processes disturb least.
fn cpu_s() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let mut runs = 400usize;
    let mut repeats = 5usize;
    let mut mc_runs = 2000u64;
    // `--only lqr`: one controller (for profiling)
    let mut only: Option<String> = None;
    // `--profile-batch`: the batch variant alone, for perf
    let mut profile_batch = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--runs" => runs = args.next().and_then(|n| n.parse().ok()).expect("--runs N"),
            "--repeats" => {
                repeats = args
                    .next()
                    .and_then(|n| n.parse().ok())
                    .expect("--repeats R")
            }
            "--mc-runs" => {
                mc_runs = args
                    .next()
                    .and_then(|n| n.parse().ok())
                    .expect("--mc-runs N")
            }
            "--only" => only = args.next(),
            "--profile-batch" => profile_batch = true,
            _ => {}
        }
    }
    let configurator = Configurator::new(base_set()).expect("configuration");
    println!(
        "paper scenario, nonlinear plant, 10 s at 1 kHz; {runs} runs × {repeats} repeats per figure (median); engine: Monte Carlo of {mc_runs} samples × 1 controller per repeat"
    );
    println!(
        "| controller | scalar runs/s (per CPU s) | batch runs/s, 1 thread (per CPU s) | batch / scalar (CPU) | engine ×1 runs/s | engine ×2 runs/s | ×2 / ×1 (wall) |"
    );
    println!("|---|---|---|---|---|---|---|");
    let uncertainty = Uncertainty::parse(
        balancebot_config::UNCERTAINTY.text,
        balancebot_config::UNCERTAINTY.path,
        &configurator,
    )
    .expect("uncertainty");
    for name in ["pd", "lqr", "smc", "flc"] {
        if only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        let run: Prepared = prepare(&configurator, name, 0, &[]).expect("run");
        let many: Vec<Prepared> = vec![run.clone(); runs];
        let mut pool = Pool::default();
        // warm up (builds the controllers)
        run_batch(&many[..8], &configurator, &mut pool);
        run_scalar(&run, &configurator, &mut pool, false).unwrap();
        if profile_batch {
            let t = Instant::now();
            for chunk in many.chunks(32) {
                std::hint::black_box(run_batch(chunk, &configurator, &mut pool));
            }
            println!(
                "{name}: batch {:.0} runs/s",
                runs as f64 / t.elapsed().as_secs_f64()
            );
            continue;
        }
        let job = Job::monte_carlo(
            vec![name.to_string()],
            mc_runs,
            1,
            uncertainty.clone(),
            "default".into(),
        )
        .unwrap();
        let (mut scalar, mut batch, mut one, mut two) = (vec![], vec![], vec![], vec![]);
        let (mut scalar_cpu, mut batch_cpu) = (vec![], vec![]);
        for _ in 0..repeats {
            let (t, c) = (Instant::now(), cpu_s());
            for r in &many {
                std::hint::black_box(run_scalar(r, &configurator, &mut pool, false).unwrap());
            }
            scalar.push(runs as f64 / t.elapsed().as_secs_f64());
            scalar_cpu.push(runs as f64 / (cpu_s() - c));
            let (t, c) = (Instant::now(), cpu_s());
            for chunk in many.chunks(32) {
                std::hint::black_box(run_batch(chunk, &configurator, &mut pool));
            }
            batch.push(runs as f64 / t.elapsed().as_secs_f64());
            batch_cpu.push(runs as f64 / (cpu_s() - c));
            for (threads, out) in [(1, &mut one), (2, &mut two)] {
                let t = Instant::now();
                let mut n = 0;
                engine::execute(
                    &job,
                    &configurator,
                    0..job.total(),
                    Some(threads),
                    &Control::none(),
                    &mut |records| {
                        n += records.len();
                        Ok(())
                    },
                )
                .unwrap();
                assert_eq!(n as u64, job.total());
                out.push(n as f64 / t.elapsed().as_secs_f64());
            }
        }
        let (s, b, e1, e2) = (median(scalar), median(batch), median(one), median(two));
        let (sc, bc) = (median(scalar_cpu), median(batch_cpu));
        println!(
            "| {name} | {s:.0} ({sc:.0}) | {b:.0} ({bc:.0}) | {:.2}× | {e1:.0} | {e2:.0} | {:.2}× |",
            bc / sc,
            e2 / e1
        );
    }
}

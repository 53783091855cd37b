//! Readers that stop acknowledging, against the wall-clock goals of issue 14 (part 1): with a
//! reliable reader of `state` and one of `voltage_command` SIGSTOPped, then SIGKILLed, mid-run,
//! each loop node's longest publish call ≤ 1 ms and its missed deadlines ≤ the baseline's + 1 %
//! of its cycles.
//!
//! One invocation runs, for each plant side (plant_sim realtime, hw_bridge on
//! `mcu_emulator`'s pty; each with the controller), three columns side by side, interleaved in
//! every round so that the shared VM's drift hits all of them:
//! - *baseline*: the readers stay up;
//! - *fault*: the readers are stopped 2 s into the run and killed 3 s later, with the nodes'
//!   default send window (65,536 samples: the stopped readers never fill it);
//! - *fault, window 1,000*: the same with `BALANCEBOT_RELIABLE_SEND_WINDOW=1000`, which they
//!   fill about once a second, so the writer is replaced (what `tests/tests/loop_stalls.rs`
//!   asserts on).
//!
//! The table gives, per node and column, the median over the rounds of the longest publish
//! call that was not preempted, the longest that waited inside DDS, and the missed deadlines
//! (% of cycles), with the drops and replacements summed, and the share of the machine's CPU
//! time the hypervisor stole during the runs (`/proc/stat`): where it is high, every column
//! measures the VM. Runs are the test's (balancebot_e2e::stalls).
//!
//! ```sh
//! cargo build --release --workspace --bins
//! cargo bench -p balancebot_e2e --bench reader_stalls -- [--rounds 3] [--seconds 10] \
//!     [--only plant_sim,hw_bridge] [--domain 175] [--priority 80]
//! ```
//!
//! `--priority P` runs the loop nodes with `run.realtime_priority:=P run.lock_memory:=true`
//! (needs root or CAP_SYS_NICE + CAP_IPC_LOCK); the readers keep the default scheduling.

use balancebot_e2e::stalls::{PlantSide, StallReports, StallRun, run};
use rosnode::rt::TimingReport;
use std::time::Duration;

const USAGE: &str = "reader_stalls [--rounds N (3)] [--seconds S (10)] [--only plant_sim,hw_bridge] [--domain D (175)] [--priority P (0: default scheduling)]";

struct Options {
    rounds: usize,
    seconds: f64,
    sides: Vec<PlantSide>,
    domain: u16,
    /// SCHED_FIFO priority of the loop nodes (with mlockall); 0: default scheduling.
    priority: u32,
}

fn parse_options() -> Result<Options, String> {
    let mut options = Options {
        rounds: 3,
        seconds: 10.0,
        sides: vec![PlantSide::Simulated, PlantSide::Bridge],
        domain: 175,
        priority: 0,
    };
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = |name: &str| args.next().ok_or(format!("{name} needs a value"));
        match arg.as_str() {
            // what `cargo bench` adds
            "--bench" => {}
            "--rounds" => {
                options.rounds = value("--rounds")?
                    .parse()
                    .ok()
                    .filter(|&n| n >= 1)
                    .ok_or("--rounds: a whole number ≥ 1")?
            }
            "--seconds" => {
                options.seconds = value("--seconds")?
                    .parse()
                    .ok()
                    .filter(|&s: &f64| s >= 6.0 && s.is_finite())
                    .ok_or("--seconds: a number of seconds ≥ 6 (the readers are killed 5 s in)")?
            }
            "--domain" => {
                options.domain = value("--domain")?
                    .parse()
                    .ok()
                    .filter(|&d| d <= 222)
                    .ok_or("--domain: a ROS domain id in 0..=222 (runs use it and the next 9)")?
            }
            "--priority" => {
                options.priority = value("--priority")?
                    .parse()
                    .ok()
                    .filter(|&p| p <= 99)
                    .ok_or("--priority: a SCHED_FIFO priority in 1..=99, or 0 for none")?
            }
            "--only" => {
                options.sides = value("--only")?
                    .split(',')
                    .map(|name| match name.trim() {
                        "plant_sim" => Ok(PlantSide::Simulated),
                        "hw_bridge" => Ok(PlantSide::Bridge),
                        other => Err(format!("--only: {other:?} is not plant_sim or hw_bridge")),
                    })
                    .collect::<Result<_, _>>()?
            }
            "--help" | "-h" => return Err(USAGE.to_string()),
            other => return Err(format!("unknown argument {other:?}\n{USAGE}")),
        }
    }
    Ok(options)
}

/// The columns: (name, stop the readers, send window).
const COLUMNS: [(&str, bool, Option<u32>); 3] = [
    ("baseline", false, None),
    ("fault", true, None),
    ("fault, window 1,000", true, Some(1_000)),
];

/// One node's figures in one run.
#[derive(Clone, Copy, Default)]
struct Figures {
    longest_unpreempted_us: f64,
    longest_waited_us: f64,
    missed_pct: f64,
    dropped: u64,
    renewed: u64,
}

impl Figures {
    fn of(report: &TimingReport) -> Figures {
        Figures {
            longest_unpreempted_us: report.longest_unpreempted_publish_us(),
            longest_waited_us: report.longest_blocked_publish_us(),
            missed_pct: 100.0 * report.missed as f64 / report.cycles.max(1) as f64,
            dropped: report.publishers.iter().map(|p| p.dropped).sum(),
            renewed: report.publishers.iter().map(|p| p.renewed).sum(),
        }
    }
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    }
}

fn main() {
    let options = parse_options().unwrap_or_else(|e| {
        eprintln!("reader_stalls: {e}");
        std::process::exit(2)
    });
    let scratch =
        std::env::temp_dir().join(format!("balancebot-reader-stalls-{}", std::process::id()));
    // results[side][column][node] = one Figures per round
    let mut results = vec![vec![[Vec::new(), Vec::new()]; COLUMNS.len()]; options.sides.len()];
    // steal[side][column] = the hypervisor's share of the machine's CPU time, % per round
    let mut steal = vec![vec![Vec::new(); COLUMNS.len()]; options.sides.len()];
    let total = options.rounds * options.sides.len() * COLUMNS.len();
    let mut done = 0;
    for round in 0..options.rounds {
        for (s, &side) in options.sides.iter().enumerate() {
            for k in 0..COLUMNS.len() {
                // the order of the columns turns every round, so that none always runs first
                let c = (k + round) % COLUMNS.len();
                let (column, fault, send_window) = COLUMNS[c];
                let StallReports {
                    plant,
                    controller,
                    steal_percent: steal_pct,
                } = run(&StallRun {
                    side,
                    fault,
                    run_s: options.seconds,
                    stop_at: Duration::from_secs(2),
                    kill_after: Duration::from_secs(3),
                    send_window,
                    realtime_priority: (options.priority > 0).then_some(options.priority),
                    // a domain per run: a killed reader's participant is not in the next one's
                    domain: options.domain + (done % 10) as u16,
                    dir: scratch.join(format!("{}-{c}-{round}", side.label())),
                });
                done += 1;
                let (p, k) = (Figures::of(&plant), Figures::of(&controller));
                eprintln!(
                    "[{done}/{total}] round {} {} {column}: longest publish {:.0}/{:.0} µs, missed {:.2}/{:.2} % (plant side/controller), steal {steal_pct:.1} %",
                    round + 1,
                    side.label(),
                    p.longest_unpreempted_us,
                    k.longest_unpreempted_us,
                    p.missed_pct,
                    k.missed_pct
                );
                results[s][c][0].push(p);
                results[s][c][1].push(k);
                steal[s][c].push(steal_pct);
            }
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    println!(
        "| node set | node | column | longest publish, not preempted (µs) | longest wait in DDS (µs) | missed deadlines (% of cycles) | over baseline (points) | dropped | replaced | steal (%) |"
    );
    println!("|---|---|---|---:|---:|---:|---:|---:|---:|---:|");
    for (s, side) in options.sides.iter().enumerate() {
        for (n, node) in [side.label(), "controller"].iter().enumerate() {
            let baseline_missed = median(results[s][0][n].iter().map(|f| f.missed_pct).collect());
            for (c, (column, _, _)) in COLUMNS.iter().enumerate() {
                let runs = &results[s][c][n];
                let med = |f: fn(&Figures) -> f64| median(runs.iter().map(f).collect());
                let missed = med(|f| f.missed_pct);
                println!(
                    "| {} | {node} | {column} | {:.0} | {:.0} | {missed:.2} | {} | {} | {} | {:.1} |",
                    side.label(),
                    med(|f| f.longest_unpreempted_us),
                    med(|f| f.longest_waited_us),
                    if c == 0 {
                        "".to_string()
                    } else {
                        format!("{:+.2}", missed - baseline_missed)
                    },
                    runs.iter().map(|f| f.dropped).sum::<u64>(),
                    runs.iter().map(|f| f.renewed).sum::<u64>(),
                    median(steal[s][c].clone())
                );
            }
        }
    }
    println!(
        "\nmedians over {} rounds of {} s, loop nodes {}; goals: longest publish ≤ 1,000 µs, missed ≤ baseline + 1 point",
        options.rounds,
        options.seconds,
        if options.priority > 0 {
            format!("at SCHED_FIFO {} with mlockall", options.priority)
        } else {
            "at default scheduling".to_string()
        }
    );
}

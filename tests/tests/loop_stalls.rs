//! A reliable subscriber that stops acknowledging cannot stall a control loop (issue 14, part 1).
//!
//! For each loop node set — plant_sim (realtime, 1 kHz) with the controller (realtime), and
//! hw_bridge (1 kHz on `mcu_emulator`'s pty) with the controller — one run over loopback DDS
//! with two reliable `rosnode_echo` readers of the loop topics (`state`, `voltage_command`),
//! SIGSTOPped 2 s into the run and SIGKILLed 3 s later (balancebot_e2e::stalls). The loop nodes
//! run with a send window of 1,000 samples, so that the stopped readers fill it about 1 s
//! after the stop, well inside the run and the readers' lease: the path a full window takes is
//! what runs, not only a window too large to fill.
//!
//! What holds on any machine, and is asserted:
//! - no sample dropped and no publish failed, on any loop publisher;
//! - the full window's writer was replaced (`renewed` ≥ 1) on the plant side's `state` and
//!   the controller's `voltage_command`: the readers did fill it;
//! - no publish call waited inside DDS for 50 ms or more. The wait a reader causes is the
//!   reliable writer's wait for room, 100 ms a call (ros2-client's default when full; 100–1,155
//!   ms measured before the fix); short waits on a lock of RustDDS's own thread are not it.
//!
//! Each fails with the old behaviour: `BALANCEBOT_RELIABLE_PUBLISH=wait` (blocking writes)
//! drops samples and waits 100 ms a call; `BALANCEBOT_RELIABLE_PUBLISH=drop` (full writers
//! kept) drops every sample once the window is full.
//!
//! And the wall-clock goals, on each loop node: the longest publish call that was not
//! preempted ≤ 1 ms, and missed deadlines ≤ 1 % of the cycles (the goal is the baseline's
//! plus 1 %; a baseline misses ≥ 0, so this bound is at least as strict and needs no
//! baseline run). They are judged only in a run where the hypervisor took at most 1 % of the machine's
//! CPU time (`/proc/stat` steal, [`StallReports::steal_percent`]): a stolen virtual CPU stops
//! every thread on it for milliseconds, and CI once measured 1 kHz baselines with 5–12 % of
//! deadlines missed and 13.7 ms publish calls with no reader stopped. At 0.0–0.1 % steal the
//! bench (`cargo bench -p balancebot_e2e --bench reader_stalls`, BENCHMARKS.md "Readers that
//! stop acknowledging") measured at most 414 µs and 0.11 % in fault runs.
//!
//! An attempt is repeated, up to 3, when a wall-clock bound breaks (the 50 ms one included)
//! or when the steal was too high to judge; the test fails when no attempt was clean and at
//! least one broke a bound at low steal, and says that the wall-clock goals were not judged
//! when every attempt had more steal than that.
//!
//! Needs the release binaries: `cargo build --release --workspace --bins`.

use balancebot_e2e::stalls::{PlantSide, StallReports, StallRun, run};
use rosnode::rt::TimingReport;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Duration;

/// Timing runs one at a time: two 1 kHz node sets at once on 2 cores would starve each other.
static SERIAL: Mutex<()> = Mutex::new(());

const RUN_S: f64 = 10.0;
const STOP_AT: Duration = Duration::from_secs(2);
const KILL_AFTER: Duration = Duration::from_secs(3);
/// Samples a stopped reader may owe before the window is full: 1 s at 1 kHz.
const SEND_WINDOW: u32 = 1_000;
/// A wait inside DDS this long is the writer waiting for room, µs.
const READER_WAIT_US: f64 = 50_000.0;
const ATTEMPTS: u32 = 3;
/// The goal for the longest publish call (not preempted), µs.
const LONGEST_PUBLISH_US: f64 = 1_000.0;
/// Missed deadlines allowed, % of the cycles.
const MISSED_PERCENT: f64 = 1.0;
/// Above this steal, % of the machine's CPU time, a run's wall clock measures the host.
const STEAL_LIMIT_PERCENT: f64 = 1.0;

/// A domain per test, away from the other suites' (derived from the pid the same way).
fn domain(offset: u32) -> u16 {
    (190 + (std::process::id() * 3 + offset) % 30) as u16
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("balancebot-stalls-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Panics on what no machine excuses; `Err` names a wait of the reader's kind (repeat).
fn judge(node: &str, report: &TimingReport, renewed_topic: &str) -> Result<(), String> {
    assert!(
        report.cycles > 1_000,
        "{node}: only {} cycles",
        report.cycles
    );
    for p in &report.publishers {
        assert_eq!(
            (p.dropped, p.failed),
            (0, 0),
            "{node}: {} dropped {} and failed {} samples while the readers were stopped: {:?}",
            p.topic,
            p.dropped,
            p.failed,
            report.publishers
        );
    }
    let renewed = report
        .publishers
        .iter()
        .find(|p| p.topic.trim_start_matches('/') == renewed_topic)
        .unwrap_or_else(|| {
            panic!(
                "{node}: no {renewed_topic} publisher: {:?}",
                report.publishers
            )
        });
    assert!(
        renewed.renewed >= 1,
        "{node}: the stopped readers never filled the {SEND_WINDOW}-sample window of {renewed_topic} (renewed 0): {:?}",
        report.publishers
    );
    let waited = report.longest_blocked_publish_us();
    if waited >= READER_WAIT_US {
        return Err(format!(
            "{node}: a publish call waited {waited:.0} µs inside DDS: {:?}",
            report.publishers
        ));
    }
    Ok(())
}

/// The wall-clock goals of one node in a run with little steal: `Err` names what broke.
fn judge_wall_clock(node: &str, report: &TimingReport) -> Result<(), String> {
    let longest = report.longest_unpreempted_publish_us();
    let missed = 100.0 * report.missed as f64 / report.cycles.max(1) as f64;
    let mut broken = Vec::new();
    if longest > LONGEST_PUBLISH_US {
        broken.push(format!(
            "longest publish not preempted {longest:.0} µs > {LONGEST_PUBLISH_US} µs"
        ));
    }
    if missed > MISSED_PERCENT {
        broken.push(format!(
            "missed {missed:.2} % of {} cycles > {MISSED_PERCENT} %",
            report.cycles
        ));
    }
    if broken.is_empty() {
        Ok(())
    } else {
        Err(format!("{node}: {}", broken.join(", ")))
    }
}

/// One line of a node's run: per publisher its drops, replacements and longest calls.
fn summary(report: &TimingReport) -> String {
    let publishers: Vec<String> = report
        .publishers
        .iter()
        .map(|p| {
            format!(
                "{} dropped {} renewed {} longest waited {:.0} µs, not preempted {:.0} µs",
                p.topic, p.dropped, p.renewed, p.longest_blocked_us, p.longest_unpreempted_us
            )
        })
        .collect();
    format!(
        "{} missed {} of {} cycles; {}",
        report.node,
        report.missed,
        report.cycles,
        publishers.join(", ")
    )
}

fn stopped_readers_do_not_stall(side: PlantSide, offset: u32) {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let label = side.label();
    let mut reasons = Vec::new();
    let mut steals = Vec::new();
    let mut broken_at_low_steal = false;
    for attempt in 1..=ATTEMPTS {
        let dir = scratch(&format!("{label}-{attempt}"));
        let StallReports {
            plant,
            controller,
            steal_percent,
        } = run(&StallRun {
            side,
            fault: true,
            run_s: RUN_S,
            stop_at: STOP_AT,
            kill_after: KILL_AFTER,
            send_window: Some(SEND_WINDOW),
            realtime_priority: None,
            domain: domain(offset + attempt),
            dir: dir.clone(),
        });
        eprintln!(
            "{label} attempt {attempt}: {}; controller {}; steal {steal_percent:.1} %",
            summary(&plant),
            summary(&controller)
        );
        steals.push(steal_percent);
        let waits: Vec<String> = [
            judge(label, &plant, "state"),
            judge("controller", &controller, "voltage_command"),
        ]
        .into_iter()
        .filter_map(Result::err)
        .collect();
        if !waits.is_empty() {
            broken_at_low_steal |= steal_percent <= STEAL_LIMIT_PERCENT;
            reasons.push(format!("attempt {attempt}: {}", waits.join(" | ")));
            continue;
        }
        if steal_percent > STEAL_LIMIT_PERCENT {
            reasons.push(format!(
                "attempt {attempt}: steal {steal_percent:.1} % > {STEAL_LIMIT_PERCENT} %, wall clock not judged"
            ));
            continue;
        }
        let broken: Vec<String> = [
            judge_wall_clock(label, &plant),
            judge_wall_clock("controller", &controller),
        ]
        .into_iter()
        .filter_map(Result::err)
        .collect();
        if broken.is_empty() {
            let _ = std::fs::remove_dir_all(&dir);
            return;
        }
        broken_at_low_steal = true;
        reasons.push(format!(
            "attempt {attempt} (steal {steal_percent:.1} %): {}",
            broken.join(" | ")
        ));
    }
    if !broken_at_low_steal {
        // what holds on any machine held in every attempt; the wall clock measured the host
        eprintln!(
            "{label}: the wall-clock goals were NOT judged: the hypervisor took {steals:.1?} % of the CPU time in the {ATTEMPTS} attempts (limit {STEAL_LIMIT_PERCENT} %):\n{}",
            reasons.join("\n")
        );
        return;
    }
    panic!(
        "{label}: no attempt of {ATTEMPTS} kept the bounds:\n{}",
        reasons.join("\n")
    );
}

#[test]
fn stopped_then_killed_reliable_readers_stall_neither_plant_sim_nor_the_controller() {
    stopped_readers_do_not_stall(PlantSide::Simulated, 0);
}

#[test]
fn stopped_then_killed_reliable_readers_stall_neither_hw_bridge_nor_the_controller() {
    stopped_readers_do_not_stall(PlantSide::Bridge, 10);
}

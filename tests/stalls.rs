//! One run of a loop node set beside reliable readers that stop acknowledging (issue 14,
//! part 1), shared by `tests/tests/loop_stalls.rs` (nothing dropped, the full window's writer
//! replaced, no wait inside DDS of the length a reader causes, and the wall-clock goals when
//! the hypervisor lets them be judged) and `benches/reader_stalls.rs` (the wall-clock figures,
//! baseline beside fault, against the goals: longest publish ≤ 1 ms, missed deadlines ≤
//! baseline + 1 %).
//!
//! A run: the plant side (plant_sim realtime at 1 kHz, or hw_bridge at 1 kHz on
//! `mcu_emulator`'s pty) for `run_s` once connected, the controller (realtime), and two reliable
//! `rosnode_echo` readers, one of the plant side's `state`, one of the controller's
//! `voltage_command`. In a fault run both readers are SIGSTOPped `stop_at` after the plant side
//! is ready, then SIGKILLed `kill_after` later: a laptop whose Foxglove freezes and then
//! leaves, never acknowledging again, while its participant's lease outlives the stop.

use crate::{NodeProcess, binary};
use rosnode::rt::TimingReport;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Which plant side a run has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlantSide {
    Simulated,
    Bridge,
}

impl PlantSide {
    /// The plant side's node name, as its timing line and the tables call it.
    pub fn label(self) -> &'static str {
        match self {
            PlantSide::Simulated => "plant_sim",
            PlantSide::Bridge => "hw_bridge",
        }
    }
}

/// What one run is.
#[derive(Clone, Debug)]
pub struct StallRun {
    pub side: PlantSide,
    /// Stop, then kill, the readers.
    pub fault: bool,
    /// How long the plant side runs once ready, s.
    pub run_s: f64,
    pub stop_at: Duration,
    pub kill_after: Duration,
    /// `BALANCEBOT_RELIABLE_SEND_WINDOW` for the plant side and the controller (None: the
    /// nodes' default, 65,536 samples).
    pub send_window: Option<u32>,
    /// `run.realtime_priority` (SCHED_FIFO) of the plant side and the controller, with
    /// `run.lock_memory` (None: default scheduling); the readers keep the default.
    pub realtime_priority: Option<u32>,
    /// ROS domain of the run's nodes.
    pub domain: u16,
    /// Where the nodes' logs go.
    pub dir: PathBuf,
}

/// The timing reports of one run's two loop nodes.
#[derive(Clone, Debug)]
pub struct StallReports {
    pub plant: TimingReport,
    pub controller: TimingReport,
    /// The share of the machine's CPU time the hypervisor took for other guests while the run's
    /// nodes ran, % (`/proc/stat` steal). A stolen virtual CPU stops every thread on it, which
    /// no thread inside can tell from its own work: the wall-clock figures of a run with steal
    /// measure the host, not the nodes (BENCHMARKS.md measured missed deadlines ≈ 0.6–0.7 ×
    /// the steal at 12–27 % steal, and 0.00–0.11 % missed at 0.0–0.1 %).
    pub steal_percent: f64,
}

/// The machine's CPU time so far: (stolen by the hypervisor, all), in clock ticks
/// (`/proc/stat`, its first line: user nice system idle iowait irq softirq steal).
fn cpu_times() -> (u64, u64) {
    let stat = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    let fields: Vec<u64> = stat
        .lines()
        .next()
        .unwrap_or("")
        .split_whitespace()
        .skip(1)
        .take(8)
        .filter_map(|f| f.parse().ok())
        .collect();
    (fields.get(7).copied().unwrap_or(0), fields.iter().sum())
}

fn ros_args(pairs: &[String]) -> Vec<String> {
    let mut args = vec!["--ros-args".to_string()];
    for pair in pairs {
        args.push("-p".into());
        args.push(pair.clone());
    }
    args
}

fn readers(dir: &Path, domain: u16) -> Vec<NodeProcess> {
    [
        ("state-estimate", "/state"),
        ("voltage-command", "/voltage_command"),
    ]
    .iter()
    .enumerate()
    .map(|(i, (kind, topic))| {
        let args = [
            "--type",
            kind,
            "--input",
            topic,
            "--qos",
            "reliable",
            "--timeout",
            "600",
        ];
        NodeProcess::spawn(
            &binary("rosnode_echo"),
            &format!("reader{i}"),
            dir,
            domain,
            &args,
        )
    })
    .collect()
}

/// Runs `run` and returns its loop nodes' timing reports; panics (with the node's stderr) on a
/// node that fails, does not stop cleanly or prints no timing line.
pub fn run(run: &StallRun) -> StallReports {
    let dir = &run.dir;
    std::fs::create_dir_all(dir).unwrap();
    let env: Vec<(&str, String)> = run
        .send_window
        .map(|w| ("BALANCEBOT_RELIABLE_SEND_WINDOW", w.to_string()))
        .into_iter()
        .collect();
    let realtime: Vec<String> = run
        .realtime_priority
        .map(|p| {
            vec![
                format!("run.realtime_priority:={p}"),
                "run.lock_memory:=true".to_string(),
            ]
        })
        .unwrap_or_default();
    let loop_args = |pairs: &[String]| ros_args(&[pairs, &realtime[..]].concat());
    let (steal_before, all_before) = cpu_times();
    let mut readers = readers(dir, run.domain);
    let mut emulator = None;
    let mut plant = match run.side {
        PlantSide::Simulated => NodeProcess::spawn_with_env(
            &binary("plant_sim"),
            "plant",
            dir,
            run.domain,
            &loop_args(&[
                "run.time_mode:=realtime".into(),
                "run.control_period_s:=0.001".into(),
                format!("run.duration_s:={}", run.run_s),
            ]),
            &env,
        ),
        PlantSide::Bridge => {
            let link = dir.join("tty");
            let args = vec!["--link".to_string(), link.display().to_string()];
            // the emulator speaks no DDS: the domain is only NodeProcess's environment
            let mut mcu =
                NodeProcess::spawn(&binary("mcu_emulator"), "mcu_emulator", dir, 0, &args);
            mcu.wait_for_line("mcu_emulator-ready", Duration::from_secs(10));
            emulator = Some(mcu);
            NodeProcess::spawn_with_env(
                &binary("hw_bridge"),
                "plant",
                dir,
                run.domain,
                &loop_args(&[
                    format!("port:={}", link.display()),
                    "arm_on_start:=true".into(),
                    "run.control_period_s:=0.001".into(),
                    format!("run.duration_s:={}", run.run_s),
                ]),
                &env,
            )
        }
    };
    let mut controller = NodeProcess::spawn_with_env(
        &binary("controller"),
        "controller",
        dir,
        run.domain,
        &loop_args(&["run.time_mode:=realtime".into()]),
        &env,
    );
    plant.wait_for_line("balancebot-ready", Duration::from_secs(60));
    if run.fault {
        std::thread::sleep(run.stop_at);
        for reader in &readers {
            reader.signal("STOP");
        }
        std::thread::sleep(run.kill_after);
        for reader in &mut readers {
            reader.signal("KILL");
            let _ = reader.wait(Duration::from_secs(10));
        }
    }
    let status = plant.wait(Duration::from_secs_f64(run.run_s + 60.0));
    assert!(status.success(), "plant side: {status}\n{}", plant.stderr());
    assert!(
        controller.interrupt(Duration::from_secs(10)),
        "the controller did not stop cleanly:\n{}",
        controller.stderr()
    );
    if let Some(mut mcu) = emulator {
        mcu.interrupt(Duration::from_secs(10));
    }
    let (steal_after, all_after) = cpu_times();
    let steal_percent = 100.0 * steal_after.saturating_sub(steal_before) as f64
        / all_after.saturating_sub(all_before).max(1) as f64;
    let report = |node: &NodeProcess| {
        TimingReport::parse(&node.stdout()).unwrap_or_else(|| {
            panic!(
                "{}: no balancebot-timing line\nstdout:\n{}\nstderr:\n{}",
                node.name,
                node.stdout(),
                node.stderr()
            )
        })
    };
    StallReports {
        plant: report(&plant),
        controller: report(&controller),
        steal_percent,
    }
}

//! A reliable subscriber that stops acknowledging cannot stall a control loop (issue 14, part 1).
//!
//! For each loop node — plant_sim (realtime, 1 kHz), the controller (realtime) and hw_bridge
//! (1 kHz against `mcu_emulator` on a pty) — two runs of the same node set over loopback DDS,
//! each with two reliable `rosnode_echo` readers of the node's loop topics:
//! - *baseline*: the readers stay up;
//! - *fault*: both readers are SIGSTOPped 2 s into the run, then SIGKILLed 3 s later (a laptop
//!   whose Foxglove freezes and then leaves: it never acknowledges again, and its participant
//!   lease outlives the run).
//!
//! Each node prints its `balancebot-timing` line when it stops (rosnode::rt::TimingReport).
//! The fault run must keep, on every node:
//! - no sample dropped (the send window outlasts the dead reader; RustDDS's reliable writer
//!   used to wait up to 100 ms for acknowledgements and then drop: `BALANCEBOT_RELIABLE_PUBLISH=wait`
//!   brings that back, and this test then fails on its first attempt);
//! - its longest publish call that was not preempted ≤ 1 ms (wall clock, waits inside DDS
//!   included; a call during which the scheduler gave the core to another thread holds that
//!   thread's time, and is counted apart), or ≤ the baseline's own longest when that was
//!   longer (a call that neither waited nor was preempted is slow only when the hypervisor
//!   stopped the VM: seen in CI at 08:54 UTC, 1,015–1,154 µs in fault runs against
//!   876–1,621 µs in their baselines, no call waiting over 103 µs), and no call that waited
//!   longer than 1 ms (what a reader can cause: ros2-client's wait blocked 100–1,155 ms);
//! - its missed deadlines ≤ the baseline's + 1 % of its cycles.
//!
//! The last two are wall-clock figures, which this VM's stalls of whole processes (tens of
//! ms, seen by every process at once) can spoil without any fault of the code — a publish
//! call that waits on a lock RustDDS's own thread holds while the machine has stopped that
//! thread counts as a wait too. An attempt spoiled only in those is repeated, up to 3; the
//! test fails if none keeps them.
//!
//! Needs the release binaries: `cargo build --release --workspace --bins`.

use balancebot_e2e::{NodeProcess, binary};
use rosnode::rt::TimingReport;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;

/// Timing tests one at a time: three 1 kHz loops at once on 2 cores would measure the machine.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// Long enough after the stop for the old send window of RustDDS's default 8,192 samples to
/// fill at 1 kHz (8.2 s), so that the old behaviour shows.
const RUN_S: f64 = 14.0;
const STOP_AT: Duration = Duration::from_secs(2);
const KILL_AFTER: Duration = Duration::from_secs(3);
const ATTEMPTS: u32 = 3;
/// The longest a publish call may take, µs.
const PUBLISH_LIMIT_US: f64 = 1_000.0;

/// A domain per test, away from the other suites' (derived from the pid the same way).
fn domain(offset: u32) -> u16 {
    (190 + (std::process::id() * 3 + offset) % 30) as u16
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("balancebot-stalls-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn spawn(name: &str, tag: &str, dir: &Path, domain: u16, args: &[String]) -> NodeProcess {
    NodeProcess::spawn(&binary(name), tag, dir, domain, args)
}

fn ros_args(pairs: &[String]) -> Vec<String> {
    let mut args = vec!["--ros-args".to_string()];
    for pair in pairs {
        args.push("-p".into());
        args.push(pair.clone());
    }
    args
}

/// Two reliable readers that will be stopped: one of the plant side's `state`, one of the
/// controller's `voltage_command` (each loop node publishes one of them).
fn readers(dir: &Path, domain: u16) -> Vec<NodeProcess> {
    [
        ("state-estimate", "/state"),
        ("voltage-command", "/voltage_command"),
    ]
    .iter()
    .enumerate()
    .map(|(i, (kind, topic))| {
        let args: Vec<String> = [
            "--type",
            kind,
            "--input",
            topic,
            "--qos",
            "reliable",
            "--timeout",
            "600",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        spawn("rosnode_echo", &format!("reader{i}"), dir, domain, &args)
    })
    .collect()
}

/// Which plant side a run has.
#[derive(Clone, Copy, PartialEq)]
enum PlantSide {
    Simulated,
    Bridge,
}

/// One run: the plant side for `RUN_S` s once connected, the controller, two reliable readers
/// (stopped, then killed, when `fault`); the timing reports of the plant side and the
/// controller.
fn run(side: PlantSide, fault: bool, domain: u16, dir: &Path) -> (TimingReport, TimingReport) {
    std::fs::create_dir_all(dir).unwrap();
    let mut readers = readers(dir, domain);
    let mut emulator = None;
    let mut plant = match side {
        PlantSide::Simulated => spawn(
            "plant_sim",
            "plant",
            dir,
            domain,
            &ros_args(&[
                "run.time_mode:=realtime".into(),
                "run.control_period_s:=0.001".into(),
                format!("run.duration_s:={RUN_S}"),
            ]),
        ),
        PlantSide::Bridge => {
            let link = dir.join("tty");
            let args: Vec<String> = vec!["--link".into(), link.display().to_string()];
            // the emulator speaks no DDS: the domain is only NodeProcess's environment
            let mut mcu = spawn("mcu_emulator", "mcu_emulator", dir, 0, &args);
            mcu.wait_for_line("mcu_emulator-ready", Duration::from_secs(10));
            emulator = Some(mcu);
            spawn(
                "hw_bridge",
                "plant",
                dir,
                domain,
                &ros_args(&[
                    format!("port:={}", link.display()),
                    "arm_on_start:=true".into(),
                    "run.control_period_s:=0.001".into(),
                    format!("run.duration_s:={RUN_S}"),
                ]),
            )
        }
    };
    let mut controller = spawn(
        "controller",
        "controller",
        dir,
        domain,
        &ros_args(&["run.time_mode:=realtime".into()]),
    );
    plant.wait_for_line("balancebot-ready", Duration::from_secs(60));
    if fault {
        std::thread::sleep(STOP_AT);
        for reader in &readers {
            reader.signal("STOP");
        }
        std::thread::sleep(KILL_AFTER);
        for reader in &mut readers {
            reader.signal("KILL");
            let _ = reader.wait(Duration::from_secs(10));
        }
    }
    let status = plant.wait(Duration::from_secs_f64(RUN_S + 60.0));
    assert!(status.success(), "plant side: {status}\n{}", plant.stderr());
    assert!(
        controller.interrupt(Duration::from_secs(10)),
        "the controller did not stop cleanly:\n{}",
        controller.stderr()
    );
    if let Some(mut mcu) = emulator {
        mcu.interrupt(Duration::from_secs(10));
    }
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
    (report(&plant), report(&controller))
}

/// The verdict on one node's fault run against its baseline: `Err` names a wall-clock figure
/// out of bounds (repeat the attempt); a drop panics.
fn judge(node: &str, baseline: &TimingReport, fault: &TimingReport) -> Result<(), String> {
    let blocked = fault.longest_blocked_publish_us();
    assert_eq!(
        fault.dropped(),
        0,
        "{node}: samples dropped while a reader was stopped: {:?}",
        fault.publishers
    );
    assert!(fault.cycles > 1_000, "{node}: only {} cycles", fault.cycles);
    let longest = fault.longest_unpreempted_publish_us();
    // the machine's own floor in this attempt: the baseline ran the same nodes without readers
    let floor = PUBLISH_LIMIT_US.max(baseline.longest_unpreempted_publish_us());
    let allowed_missed = baseline.missed + fault.cycles / 100;
    let mut spoiled = Vec::new();
    if longest > floor || blocked > PUBLISH_LIMIT_US {
        spoiled.push(format!(
            "longest publish that was not preempted {longest:.0} µs (allowed {floor:.0}), the longest that waited {blocked:.0} µs: {:?}",
            fault.publishers
        ));
    }
    if fault.missed > allowed_missed {
        spoiled.push(format!(
            "{} missed deadlines of {} cycles, baseline {} (+1 % allowed: {allowed_missed}); wake-up latency {}",
            fault.missed, fault.cycles, baseline.missed, fault.wake_latency
        ));
    }
    if spoiled.is_empty() {
        Ok(())
    } else {
        Err(format!("{node}: {}", spoiled.join("; ")))
    }
}

fn stopped_readers_do_not_stall(side: PlantSide, label: &str, offset: u32) {
    let _serial = serial();
    let mut reasons = Vec::new();
    for attempt in 1..=ATTEMPTS {
        let dir = scratch(&format!("{label}-{attempt}"));
        let domain = domain(offset + attempt);
        let (plant_base, controller_base) = run(side, false, domain, &dir.join("baseline"));
        let (plant_fault, controller_fault) = run(side, true, domain, &dir.join("fault"));
        let verdicts = [
            judge(label, &plant_base, &plant_fault),
            judge("controller", &controller_base, &controller_fault),
        ];
        eprintln!(
            "{label} attempt {attempt}: plant side longest publish {:.0} µs not preempted, {:.0} µs in all (baseline {:.0}, {:.0}), missed {} (baseline {}); controller longest publish {:.0} µs not preempted, {:.0} µs in all (baseline {:.0}, {:.0}), missed {} (baseline {})",
            plant_fault.longest_unpreempted_publish_us(),
            plant_fault.longest_publish_us(),
            plant_base.longest_unpreempted_publish_us(),
            plant_base.longest_publish_us(),
            plant_fault.missed,
            plant_base.missed,
            controller_fault.longest_unpreempted_publish_us(),
            controller_fault.longest_publish_us(),
            controller_base.longest_unpreempted_publish_us(),
            controller_base.longest_publish_us(),
            controller_fault.missed,
            controller_base.missed
        );
        let spoiled: Vec<String> = verdicts.into_iter().filter_map(Result::err).collect();
        if spoiled.is_empty() {
            let _ = std::fs::remove_dir_all(&dir);
            return;
        }
        reasons.push(format!("attempt {attempt}: {}", spoiled.join(" | ")));
    }
    panic!(
        "{label}: no attempt of {ATTEMPTS} kept the wall-clock bounds:\n{}",
        reasons.join("\n")
    );
}

#[test]
fn stopped_then_killed_reliable_readers_stall_neither_plant_sim_nor_the_controller() {
    stopped_readers_do_not_stall(PlantSide::Simulated, "plant_sim", 0);
}

#[test]
fn stopped_then_killed_reliable_readers_stall_neither_hw_bridge_nor_the_controller() {
    stopped_readers_do_not_stall(PlantSide::Bridge, "hw_bridge", 10);
}

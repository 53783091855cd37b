//! Hardware-in-the-loop over real processes: controller ↔ DDS (loopback) ↔ hw_bridge ↔
//! pseudo-terminal ↔ mcu_emulator (the nonlinear plant behind the serial protocol, with sensor
//! noise, bias, quantisation and latency).
//!
//! 1. `balancebot run --hw <pty>` balances the emulated robot with each of the
//!    four controllers under the paper impulse (forwarded to the emulator as the HIL-only
//!    frame), records the run, and `balancebot analyze` reads that bag as it reads a
//!    simulation's;
//! 2. one controller process and one disturbance process, started once and never touched,
//!    close the loop first with `plant_sim` and then with `hw_bridge` + emulator: the plant side
//!    swaps, nothing else changes.
//!
//! The emulator's truth CSV (its true state, not the bridge's estimate) is what the
//! assertions judge. Needs the release binaries: `cargo build --release --workspace --bins`.

use balancebot_e2e::{NodeProcess, binary, loopback_command};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::Duration;

/// The tests measure a 1 kHz loop in real time: one at a time on a 2-core machine.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// A domain of its own per test, away from the other suites' (derived from the pid the same way).
fn domain(offset: u32) -> u16 {
    (40 + (std::process::id() * 5 + offset) % 40) as u16
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("balancebot-hil-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Starts `mcu_emulator` on a pty linked at `link` (logs `dir/<tag>.err`) and waits for its
/// ready line.
fn start_emulator(dir: &Path, tag: &str, link: &Path, truth_csv: &Path, seed: u64) -> NodeProcess {
    let args: [std::ffi::OsString; 6] = [
        "--link".into(),
        link.into(),
        "--truth-csv".into(),
        truth_csv.into(),
        "--seed".into(),
        seed.to_string().into(),
    ];
    // the emulator speaks no DDS: the domain is only NodeProcess's environment
    let mut emulator = NodeProcess::spawn(&binary("mcu_emulator"), tag, dir, 0, &args);
    emulator.wait_for_line("mcu_emulator-ready", Duration::from_secs(10));
    emulator
}

/// The forwarded pushes the emulator applied that began at or after `after_s`: (onset, how
/// long it was on within 0.5 s of the onset), s in the emulator's time, from its log lines
/// `external input F N, T N·m at t = S s (HIL)`. Summed, because on a loaded machine a gap in
/// the disturbance stream longer than the bridge's watchdog splits one push into pieces.
fn pushes(emulator_log: &str, after_s: f64) -> Vec<(f64, f64)> {
    let changes: Vec<(f64, f64)> = emulator_log
        .lines()
        .filter(|l| l.contains("external input"))
        .filter_map(|line| {
            let force_n = line.split("external input ").nth(1)?.split(' ').next()?;
            let t_s = line.split("at t = ").nth(1)?.split(' ').next()?;
            Some((t_s.parse().ok()?, force_n.parse().ok()?))
        })
        .collect();
    let mut found: Vec<(f64, f64)> = Vec::new();
    for pair in changes.windows(2) {
        let ((t0, f0), (t1, _)) = (pair[0], pair[1]);
        if f0 == 0.0 || t0 < after_s {
            continue;
        }
        match found.last_mut() {
            Some((onset, on_s)) if t0 < *onset + 0.5 => *on_s += t1 - t0,
            _ => found.push((t0, t1 - t0)),
        }
    }
    found
}

/// The emulator's truth CSV: (t, x, θ, voltage) per row.
struct Truth {
    rows: Vec<[f64; 4]>,
}

impl Truth {
    fn read(path: &Path) -> Truth {
        let text = std::fs::read_to_string(path)
            .unwrap_or_else(|e| panic!("truth CSV {}: {e}", path.display()));
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("t,x,x_dot,theta,theta_dot,voltage"));
        let rows = lines
            .map(|line| {
                let v: Vec<f64> = line.split(',').map(|f| f.parse().unwrap()).collect();
                [v[0], v[1], v[3], v[5]]
            })
            .collect();
        Truth { rows }
    }

    /// Rows from the first to the last one where the motors were driven: the robot is held
    /// until armed, and once the run ends the bridge zeroes the motors and the robot falls
    /// while the test has not yet stopped the emulator (up to 0.9 s of rows measured on a
    /// loaded machine; judging those failed CI once).
    fn released(&self) -> &[[f64; 4]] {
        let first = self
            .rows
            .iter()
            .position(|r| r[3] != 0.0)
            .expect("the motors were driven at some point");
        let last = self.rows.iter().rposition(|r| r[3] != 0.0).unwrap_or(first);
        &self.rows[first..=last]
    }

    fn max_abs_tilt(rows: &[[f64; 4]]) -> f64 {
        rows.iter().map(|r| r[2].abs()).fold(0.0, f64::max)
    }

    /// Largest |θ(t) − θ(from)| over `[from, to]`, rad.
    fn excursion(&self, from_s: f64, to_s: f64) -> f64 {
        let window: Vec<f64> = self
            .rows
            .iter()
            .filter(|r| r[0] >= from_s && r[0] <= to_s)
            .map(|r| r[2])
            .collect();
        let start = window.first().copied().unwrap_or(0.0);
        window.iter().map(|t| (t - start).abs()).fold(0.0, f64::max)
    }

    /// The robot's answer to a push over `[onset, onset + 0.6 s]` against how much it moved in
    /// the 0.5 s before: (answer, before), rad.
    fn push_response(&self, onset_s: f64) -> (f64, f64) {
        (
            self.excursion(onset_s, onset_s + 0.6),
            self.excursion(onset_s - 0.5, onset_s),
        )
    }
}

/// Checks that a forwarded push reached the emulated robot and moved it: the first push that
/// began at least 1.5 s after the robot was released (its release transient dies out by then).
fn assert_push_arrived(label: &str, emulator_log: &str, truth: &Truth) {
    let released_s = truth.released()[0][0];
    let (onset_s, width_s) = pushes(emulator_log, released_s + 1.5)
        .first()
        .copied()
        .unwrap_or_else(|| {
            panic!(
                "{label}: the emulator applied no push 1.5 s after the release at {released_s} s; its log:\n{emulator_log}"
            )
        });
    assert!(
        (0.1..0.3).contains(&width_s),
        "{label}: the push lasted {width_s} s, the scenario's is 0.2 s"
    );
    let (answer, before) = truth.push_response(onset_s);
    eprintln!(
        "{label}: released at {released_s:.3} s, push at {onset_s:.3} s for {width_s:.3} s; tilt excursion {answer:.4} rad after, {before:.4} rad in the 0.5 s before"
    );
    assert!(
        answer > PUSH_TILT_RAD && answer > 1.5 * before,
        "{label}: the push moved θ by {answer} rad (before it: {before} rad)"
    );
}

/// Watchdog limits for a shared, loaded 2-core machine: a 50–100 ms scheduling stall there
/// trips the defaults (estimate 0.05 s, link 0.1 s, 5 stale periods), which are meant for a
/// robot's own computer; the faults themselves are tested in nodes/hw_bridge_node/tests.
const RELAXED_BRIDGE: [&str; 2] = [
    "safety.estimate_timeout_s:=0.25",
    "safety.link_timeout_s:=0.25",
];
const RELAXED_CONTROLLER: &str = "run.stale_state_periods:=30";

/// Largest |θ| the emulated robot may reach: the paper impulse tilts it ~0.014–0.024 rad in
/// simulation (`balancebot sim --plant nonlinear`), and the 0.6 rad tilt cutoff is far away.
const MAX_TILT_RAD: f64 = 0.1;

/// The push must show in the true tilt: 80 % of the smallest simulated peak (SMC, 0.0126 rad),
/// and 1.5× what the robot moved in the 0.5 s before it. Measured on the emulator: 0.016–0.039
/// rad after a push, 0.002–0.008 rad in the half second before one (sensor noise, the release).
const PUSH_TILT_RAD: f64 = 0.01;

/// Largest |θ| in the last 0.5 s the motors were driven, some 3 s after the push: at most
/// 0.0037 rad over 68 runs of the four controllers here (sensor noise, PD's slow x loop).
const SETTLED_TILT_RAD: f64 = 0.01;

#[test]
fn all_four_controllers_balance_the_emulated_robot_through_hw_bridge_and_the_bag_analyzes() {
    let _serial = serial();
    let dir = scratch("four");
    for (index, controller) in ["pd", "lqr", "smc", "flc"].into_iter().enumerate() {
        for attempt in 1..=ATTEMPTS {
            if run_balanced(&dir, index, controller, attempt) {
                break;
            }
            assert!(
                attempt < ATTEMPTS,
                "{controller}: every one of {ATTEMPTS} attempts was spoiled by a stall of the machine"
            );
        }
    }
}

/// How many times a controller's run is tried when a machine stall spoils it.
const ATTEMPTS: u32 = 3;

/// A bridge watchdog of the relaxed 0.25 s ([`RELAXED_BRIDGE`]) fires only when the bridge or
/// the emulator went unscheduled that long: the loop is then disarmed and the emulated robot,
/// whose MCU zeroes its motors, falls while the bridge reconnects (seen in a CI-like run:
/// 8 emulator pauses, an IMU gap of 454 ms, the robot down 0.8 s later). Such a run says
/// nothing about the controllers; the lines that mark it, from the bridge's log.
const STALL_MARKS: [&str; 2] = ["link watchdog: no valid frame", "tilt estimate stale"];

/// One run of `controller` through the bridge and its checks; false when a machine stall
/// spoiled it (a bridge watchdog fired), in which case nothing else was judged.
fn run_balanced(dir: &Path, index: usize, controller: &str, attempt: u32) -> bool {
    let link = dir.join(format!("tty-{controller}-{attempt}"));
    let truth_csv = dir.join(format!("truth-{controller}-{attempt}.csv"));
    let emulator_tag = format!("emulator-{controller}-{attempt}");
    let mut emulator = start_emulator(dir, &emulator_tag, &link, &truth_csv, 11 + index as u64);
    let run_dir = dir.join(format!("run-{controller}-{attempt}"));
    let out = loopback_command("balancebot", domain(index as u32))
        .args(["run", "--hw"])
        .arg(&link)
        .args(["--hil-disturbance", "--controller", controller])
        .args(["--scenario", "paper-impulse", "--format", "json"])
        // the push 2.5 s after the loop closed, once the release transient (the robot is held
        // until armed) has died out; 3.5 s to settle: the test runs in real time
        .args([
            "-p",
            "disturbance.start_s:=2.5",
            "-p",
            "balancebot.duration_s:=6.0",
        ])
        .args(
            RELAXED_BRIDGE
                .iter()
                .flat_map(|p| ["-p".to_string(), format!("hw_bridge.{p}")]),
        )
        .args(["-p", &format!("controller.{RELAXED_CONTROLLER}")])
        .arg("--run-dir")
        .arg(&run_dir)
        .output()
        .expect("balancebot run starts");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(emulator.interrupt(Duration::from_secs(10)));
    let bridge_log = std::fs::read_to_string(run_dir.join("hw_bridge.log")).unwrap_or_default();
    if let Some(mark) = bridge_log
        .lines()
        .find(|l| STALL_MARKS.iter().any(|m| l.contains(m)))
    {
        let pauses = emulator
            .stderr()
            .lines()
            .find(|l| l.contains("pauses"))
            .unwrap_or("")
            .to_string();
        eprintln!(
            "{controller}: attempt {attempt} spoiled by a machine stall, tried again: {mark} ({pauses})"
        );
        return false;
    }
    assert!(
        out.status.success(),
        "{controller}: balancebot run --hw failed ({}):\n{stderr}",
        out.status
    );
    let truth = Truth::read(&truth_csv);
    let free = truth.released();
    // 6 s of run at 1 kHz; the emulator stops its world while it is not scheduled, so a
    // loaded machine leaves fewer rows
    assert!(
        free.len() > 3000,
        "{controller}: only {} truth rows after release",
        free.len()
    );
    let peak = Truth::max_abs_tilt(free);
    assert!(peak < MAX_TILT_RAD, "{controller}: |θ| reached {peak} rad");
    assert_push_arrived(controller, &emulator.stderr(), &truth);
    let tail = &free[free.len() - 500..];
    let tail_peak = Truth::max_abs_tilt(tail);
    assert!(
        tail_peak < SETTLED_TILT_RAD,
        "{controller}: still |θ| = {tail_peak} rad in the last 0.5 s"
    );

    // the bag of the run reads like a simulation's
    let bag = run_dir.join("bag");
    let analyzed = Command::new(binary("balancebot"))
        .arg("analyze")
        .arg(&bag)
        .args(["--format", "json"])
        .output()
        .expect("balancebot analyze starts");
    assert!(
        analyzed.status.success(),
        "{controller}: analyze failed:\n{}",
        String::from_utf8_lossy(&analyzed.stderr)
    );
    let info = Command::new(binary("balancebot"))
        .args(["bag", "info"])
        .arg(&bag)
        .output()
        .expect("balancebot bag info starts");
    let info = String::from_utf8_lossy(&info.stdout);
    let status_count: u64 = info
        .lines()
        .find(|l| l.starts_with("| /hw_bridge/status |"))
        .and_then(|l| {
            l.trim_end_matches('|')
                .rsplit('|')
                .next()?
                .trim()
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("{controller}: no /hw_bridge/status in the bag:\n{info}"));
    // 20 Hz over a 6 s run, plus one per fault
    assert!(
        status_count > 50,
        "{controller}: {status_count} bridge status messages in the bag"
    );
    let rows: serde_json::Value = serde_json::from_slice(&analyzed.stdout).unwrap();
    let rows = rows
        .as_array()
        .expect("a JSON array of (bag, signal) objects");
    let theta = rows
        .iter()
        .find(|row| row["signal"] == "theta")
        .unwrap_or_else(|| panic!("{controller}: no theta signal in {rows:?}"));
    assert_eq!(theta["controller"], controller);
    let peak_from_bag = theta["peak_deviation"]
        .as_f64()
        .map(f64::abs)
        .unwrap_or_else(|| panic!("{controller}: no peak_deviation in {theta}"));
    // the bag holds the bridge's estimate: it sees the push too, within the filter's error
    assert!(
        peak_from_bag > PUSH_TILT_RAD / 2.0 && peak_from_bag < MAX_TILT_RAD,
        "{controller}: the estimated peak {peak_from_bag} rad does not match the push"
    );
    true
}

/// Writes a parameter file `node:\n  ros__parameters:\n    <lines>`.
fn params_file(dir: &Path, node: &str, lines: &[&str]) -> PathBuf {
    let path = dir.join(format!("{node}.params.yaml"));
    let mut text = format!("{node}:\n  ros__parameters:\n");
    for line in lines {
        text.push_str(&format!("    {line}\n"));
    }
    std::fs::write(&path, text).unwrap();
    path
}

fn start_node(name: &str, dir: &Path, domain: u16, params: &Path) -> NodeProcess {
    let args: [&std::ffi::OsStr; 3] = [
        "--ros-args".as_ref(),
        "--params-file".as_ref(),
        params.as_ref(),
    ];
    NodeProcess::spawn(&binary(name), name, dir, domain, &args)
}

/// Waits until a plant side with `run.duration_s` exits by itself; true when it exited 0.
fn finished_cleanly(node: &mut NodeProcess) -> bool {
    node.wait(Duration::from_secs(60)).success()
}

fn trajectory_tilts(path: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("trajectory {}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|line| line.split(',').nth(3).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn the_same_controller_and_disturbance_processes_close_the_loop_with_plant_sim_then_hw_bridge() {
    let _serial = serial();
    let dir = scratch("swap");
    let domain = domain(17);
    // pushes every 2.5 s for as long as the test runs, so both plant sides get some
    let disturbance_params = params_file(
        &dir,
        "disturbance",
        &[
            "profile: pulse-train",
            "injection: body-force",
            "amplitude: 1.05",
            "start_s: 1.0",
            "width_s: 0.2",
            "period_s: 2.5",
            "count: 40",
            "run:",
            "  time_mode: realtime",
        ],
    );
    let controller_params = params_file(
        &dir,
        "controller",
        &[
            "strategy: lqr",
            "run:",
            "  time_mode: realtime",
            &format!(
                "  {}",
                RELAXED_CONTROLLER.replace(":=", ": ").replace("run.", "")
            ),
        ],
    );
    let mut controller = start_node("controller", &dir, domain, &controller_params);
    let mut disturbance = start_node("disturbance", &dir, domain, &disturbance_params);
    let (controller_pid, disturbance_pid) = (controller.child.id(), disturbance.child.id());

    // 1. plant_sim closes the loop for 4 s
    let sim_csv = dir.join("plant_sim.csv");
    let sim_params = params_file(
        &dir,
        "plant_sim",
        &[
            "run:",
            "  time_mode: realtime",
            "  duration_s: 4.0",
            &format!("  trajectory_csv: '{}'", sim_csv.display()),
        ],
    );
    let mut plant_sim = start_node("plant_sim", &dir, domain, &sim_params);
    assert!(
        finished_cleanly(&mut plant_sim),
        "plant_sim did not finish its 4 s run cleanly; log:\n{}",
        plant_sim.stderr()
    );
    let sim_tilts = trajectory_tilts(&sim_csv);
    // 4 s at 1 kHz; a loaded machine makes plant_sim integrate missed periods in one cycle
    assert!(
        sim_tilts.len() > 2000,
        "plant_sim: {} samples",
        sim_tilts.len()
    );
    let sim_peak = sim_tilts.iter().map(|t| t.abs()).fold(0.0, f64::max);
    assert!(sim_peak < MAX_TILT_RAD, "plant_sim: |θ| reached {sim_peak}");

    // 2. the same two processes, now with hw_bridge and the emulated robot for 6 s
    assert!(controller.is_running() && disturbance.is_running());
    let link = dir.join("tty");
    let truth_csv = dir.join("truth.csv");
    let mut emulator = start_emulator(&dir, "emulator", &link, &truth_csv, 5);
    let bridge_csv = dir.join("hw_bridge.csv");
    let bridge_params = params_file(
        &dir,
        "hw_bridge",
        &[
            &format!("port: '{}'", link.display()),
            "arm_on_start: true",
            "hil:",
            "  forward_disturbance: true",
            "safety:",
            &format!(
                "  {}",
                RELAXED_BRIDGE[0].replace(":=", ": ").replace("safety.", "")
            ),
            &format!(
                "  {}",
                RELAXED_BRIDGE[1].replace(":=", ": ").replace("safety.", "")
            ),
            "run:",
            "  time_mode: realtime",
            "  duration_s: 6.0",
            &format!("  trajectory_csv: '{}'", bridge_csv.display()),
        ],
    );
    let mut bridge = start_node("hw_bridge", &dir, domain, &bridge_params);
    assert!(
        finished_cleanly(&mut bridge),
        "hw_bridge did not finish its 6 s run cleanly; log:\n{}",
        bridge.stderr()
    );
    assert!(emulator.interrupt(Duration::from_secs(10)));
    let truth = Truth::read(&truth_csv);
    let free = truth.released();
    assert!(
        free.len() > 3000,
        "emulator: {} rows after release",
        free.len()
    );
    let peak = Truth::max_abs_tilt(free);
    assert!(peak < MAX_TILT_RAD, "hw_bridge: |θ| reached {peak} rad");
    assert_push_arrived("swap, hw_bridge", &emulator.stderr(), &truth);
    assert!(!trajectory_tilts(&bridge_csv).is_empty());

    // the very same processes served both plant sides
    assert!(controller.is_running() && disturbance.is_running());
    assert_eq!(
        (controller.child.id(), disturbance.child.id()),
        (controller_pid, disturbance_pid)
    );
    assert!(controller.interrupt(Duration::from_secs(10)));
    assert!(disturbance.interrupt(Duration::from_secs(10)));
}

//! Hardware-in-the-loop tests with real processes: `mcu_emulator` on a real pseudo-terminal,
//! `hw_bridge` on the other end, the real `controller` binary over loopback DDS.
//!
//! 1. closed loop: LQR through the bridge keeps the emulated robot up from a 0.05 rad start and
//!    under the paper's impulse (1.05 N for 0.2 s), forwarded to the emulator as the HIL-only
//!    ExternalInput frame (`hil.forward_disturbance`);
//! 2. the emulator goes silent (SIGSTOP): the link watchdog disarms within its period; then it
//!    is SIGKILLed (the pty closes): the bridge faults the link at once,
//!    reports it on `hw_bridge/status` and `/rosout`, reconnects to a new emulator on the same
//!    `--link` path (backoff), calibrates and streams `state` again, and re-arms on request
//!    (with the complementary filter; the other tests run the Kalman filter);
//! 3. the controller is SIGKILLed: the motors get 0 V within the command watchdog (the
//!    emulator's truth CSV shows the voltage the firmware drove);
//! 4. the robot tilts past the cutoff (the motors too weak to hold it): the bridge disarms
//!    before the controller's own 0.8 rad cutoff, and the firmware's voltage is 0 from then on.
//!
//! Each test has its own ROS_DOMAIN_ID (150–159) and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST;
//! children are killed on every path (drop guard) and every wait has a timeout. The tests take
//! a process-wide lock: three 1 kHz processes per test on a shared 2-core machine are enough.
//!
//! Timing on a shared, loaded machine: a process here is sometimes not scheduled for tens of
//! milliseconds. The tests therefore relax, on the command line, what such a stall trips
//! although nothing is wrong with the robot: the bridge's stale-estimate and link timeouts
//! (0.05 s and 0.1 s by default: 0.25 s here) and the controller's stale-state limit (5
//! periods: 30 here). The watchdogs under test keep their defaults.
//!
//! Needs the controller binary: `cargo build --release -p controller_node`
//! (`BALANCEBOT_BIN_DIR` overrides where it is looked for).

use balancebot_e2e::{NodeProcess, Pusher, peer};
use balancebot_msgs::std_srvs::{Trigger, TriggerRequest, TriggerResponse};
use balancebot_msgs::{BridgeStatus, StateEstimate};
use rosnode::{Client, qos, topics};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const READY_TIMEOUT: Duration = Duration::from_secs(60);
const EXIT_TIMEOUT: Duration = Duration::from_secs(30);
/// The bridge's relaxed timeouts (see the module doc).
const RELAXED: [&str; 2] = [
    "safety.estimate_timeout_s:=0.25",
    "safety.link_timeout_s:=0.25",
];
const LINK_TIMEOUT_S: f64 = 0.25;
/// The bridge's default command watchdog, kept.
const COMMAND_TIMEOUT_S: f64 = 0.05;

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The real controller node, from the workspace's release build (`cargo test` builds only
/// this package's binaries).
fn controller_binary() -> PathBuf {
    balancebot_e2e::binary("controller")
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

fn emulator(dir: &Path, tag: &str, link: &Path, extra: &[&str]) -> NodeProcess {
    let mut args = strings(&["--link", link.to_str().unwrap(), "--seed", "7"]);
    args.extend(strings(extra));
    let mut proc = NodeProcess::spawn(
        Path::new(env!("CARGO_BIN_EXE_mcu_emulator")),
        tag,
        dir,
        0,
        &args,
    );
    proc.wait_for_line("mcu_emulator-ready", Duration::from_secs(10));
    proc
}

/// The emulated robot tilted `initial_tilt_rad` on a pty linked at `dir/tty`, writing its true
/// state to `dir/truth.csv`: (link, truth CSV, emulator).
fn emulated_robot(dir: &Path, initial_tilt_rad: &str) -> (PathBuf, PathBuf, NodeProcess) {
    let link = dir.join("tty");
    let truth = dir.join("truth.csv");
    let args = [
        "--initial-tilt-rad",
        initial_tilt_rad,
        "--truth-csv",
        truth.to_str().unwrap(),
    ];
    let emulator = emulator(dir, "emulator", &link, &args);
    (link, truth, emulator)
}

fn bridge(dir: &Path, domain: u16, link: &Path, extra: &[&str]) -> NodeProcess {
    let mut args = strings(&["--ros-args", "-p"]);
    args.push(format!("port:={}", link.display()));
    for param in RELAXED.iter().chain(extra) {
        args.push("-p".into());
        args.push(param.to_string());
    }
    NodeProcess::spawn(
        Path::new(env!("CARGO_BIN_EXE_hw_bridge")),
        "hw_bridge",
        dir,
        domain,
        &args,
    )
}

fn controller(dir: &Path, domain: u16) -> NodeProcess {
    let args = strings(&[
        "--ros-args",
        "-p",
        "run.time_mode:=realtime",
        "-p",
        "strategy:=lqr",
        "-p",
        "run.stale_state_periods:=30",
    ]);
    NodeProcess::spawn(&controller_binary(), "controller", dir, domain, &args)
}

/// `t, x, x_dot, theta, theta_dot, voltage` rows of a trajectory or truth CSV.
fn rows(path: &Path) -> Vec<[f64; 6]> {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("csv {}: {e}", path.display()));
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,x,x_dot,theta,theta_dot,voltage"));
    lines
        .filter_map(|line| {
            let values: Vec<f64> = line.split(',').filter_map(|v| v.parse().ok()).collect();
            values.try_into().ok()
        })
        .collect()
}

/// Collects `hw_bridge/status` and `state` messages with their arrival instants, on a thread.
struct Watcher {
    statuses: Arc<Mutex<Vec<(Instant, BridgeStatus)>>>,
    states: Arc<Mutex<Vec<(Instant, StateEstimate)>>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Watcher {
    fn new(domain: u16) -> Watcher {
        let statuses = Arc::new(Mutex::new(Vec::new()));
        let states = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (statuses_t, states_t, stop_t) = (
            Arc::clone(&statuses),
            Arc::clone(&states),
            Arc::clone(&stop),
        );
        let thread = std::thread::spawn(move || {
            let mut node = peer("hil_watcher", domain);
            let status = node
                .subscription::<BridgeStatus>("hw_bridge/status", qos::status())
                .unwrap();
            let state = node
                .subscription::<StateEstimate>(topics::STATE, qos::reliable())
                .unwrap();
            while !stop_t.load(Ordering::Relaxed) {
                while let Ok(Some((message, _))) = status.take() {
                    statuses_t.lock().unwrap().push((Instant::now(), message));
                }
                while let Ok(Some((message, _))) = state.take() {
                    states_t.lock().unwrap().push((Instant::now(), message));
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        Watcher {
            statuses,
            states,
            stop,
            thread: Some(thread),
        }
    }

    /// The first status after `since` that satisfies `pred`, waiting up to `timeout`.
    fn status_where(
        &self,
        since: Instant,
        timeout: Duration,
        pred: impl Fn(&BridgeStatus) -> bool,
    ) -> Option<(Instant, BridgeStatus)> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(found) = self
                .statuses
                .lock()
                .unwrap()
                .iter()
                .find(|(at, s)| *at >= since && pred(s))
            {
                return Some(found.clone());
            }
            if Instant::now() > deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    fn states_since(&self, since: Instant) -> usize {
        self.states
            .lock()
            .unwrap()
            .iter()
            .filter(|(at, _)| *at >= since)
            .count()
    }

    fn any_status(&self, pred: impl Fn(&BridgeStatus) -> bool) -> bool {
        self.statuses.lock().unwrap().iter().any(|(_, s)| pred(s))
    }
}

impl Drop for Watcher {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The paper impulse on `disturbance` once [`Pusher::start`] is called: a body force of 1.05 N
/// every 5 ms for 0.2 s, then zeros for 0.1 s (as the disturbance node's profile does).
fn impulse_pusher(domain: u16) -> Pusher {
    Pusher::new(domain, "hil_pusher", "pulse", |t_s| {
        (t_s < 0.3).then_some(if t_s < 0.2 { 1.05 } else { 0.0 })
    })
}

fn call_arm(client: &Client<TriggerRequest, TriggerResponse>) -> TriggerResponse {
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        // Re-sent until answered: a request written before the service matched is lost.
        client
            .send_request(TriggerRequest::default())
            .expect("send request");
        let sent = Instant::now();
        while sent.elapsed() < Duration::from_secs(1) {
            if let Ok(Some((_id, response))) = client.receive_response() {
                return response;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    panic!("no hw_bridge/arm response within 30 s");
}

/// Index of the first row at which the firmware drove a voltage (the robot was released when
/// armed, the first command follows at once).
fn first_driven(rows: &[[f64; 6]]) -> usize {
    rows.iter()
        .position(|r| r[5] != 0.0)
        .expect("the firmware never drove the motors")
}

// ---------------------------------------------------------------------------------------------

#[test]
fn lqr_balances_the_emulated_robot_through_the_bridge() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let domain = 150;
    let (link, truth, mut emu) = emulated_robot(dir.path(), "0.05");
    let estimate = dir.path().join("estimate.csv");
    let pusher = impulse_pusher(domain);
    let mut hw = bridge(
        dir.path(),
        domain,
        &link,
        &[
            "arm_on_start:=true",
            "run.duration_s:=5.0",
            "hil.forward_disturbance:=true",
            &format!("run.trajectory_csv:={}", estimate.display()),
        ],
    );
    let mut ctl = controller(dir.path(), domain);
    hw.wait_for_line(topics::READY_LINE_PREFIX, READY_TIMEOUT);
    // after the start tilt's transient (~1.5 s), so that the push's own response stands out
    std::thread::sleep(Duration::from_millis(2500));
    pusher.start();
    let exit = hw.wait(EXIT_TIMEOUT);
    assert!(exit.success(), "hw_bridge: {exit}\n{}", hw.stderr());
    ctl.signal("INT");
    ctl.wait(EXIT_TIMEOUT);
    emu.signal("INT");
    let exit = emu.wait(EXIT_TIMEOUT);
    assert!(exit.success(), "mcu_emulator: {exit}\n{}", emu.stderr());
    assert!(
        !link.exists(),
        "the emulator removes its link when it stops"
    );

    let truth = rows(&truth);
    let start = first_driven(&truth);
    let t0 = truth[start][0];
    let held: Vec<&[f64; 6]> = truth[start..]
        .iter()
        .take_while(|r| r[0] <= t0 + 4.5)
        .collect();
    let span = held.last().unwrap()[0] - t0;
    assert!(span >= 4.0, "only {span} s of emulated time after release");
    let worst = held.iter().map(|r| r[3].abs()).fold(0.0, f64::max);
    let last = held.last().unwrap();
    // The push, located in emulated time by the emulator's log line, shows in the tilt: compare
    // its peak in the second after the push with the settled 0.3 s before it.
    let push_t = emu
        .stderr()
        .lines()
        .find_map(|l| {
            l.strip_prefix("mcu_emulator: external input 1.050 N, 0.000 N·m at t = ")
                .and_then(|rest| rest.split(' ').next())
                .and_then(|t| t.parse::<f64>().ok())
        })
        .unwrap_or_else(|| panic!("the push never reached the emulator:\n{}", emu.stderr()));
    let peak = |from: f64, to: f64| {
        truth
            .iter()
            .filter(|r| (from..to).contains(&r[0]))
            .map(|r| r[3].abs())
            .fold(0.0, f64::max)
    };
    let (quiet_rad, pushed_rad) = (peak(push_t - 0.3, push_t), peak(push_t, push_t + 1.0));
    eprintln!(
        "push at t = {push_t:.3} s: peak |θ| {quiet_rad:.4} rad before, {pushed_rad:.4} rad after"
    );
    assert!(
        pushed_rad > 0.005 && pushed_rad > 3.0 * quiet_rad,
        "the forwarded push did not tilt the robot: {pushed_rad} rad after vs {quiet_rad} rad before"
    );
    eprintln!(
        "closed loop: max |θ| {worst:.4} rad over {span:.2} s, final θ {:.4} rad",
        last[3]
    );
    assert!(
        worst < 0.2,
        "|θ| reached {worst} rad: the robot was not held"
    );
    assert!(last[3].abs() < 0.05, "θ ended at {} rad", last[3]);
    assert!(
        held.iter().all(|r| r[5].abs() <= 12.0 + 1e-9),
        "voltage beyond the 12 V limit"
    );

    // The bridge's own CSV is the launcher's format, readable as a trajectory, and its estimate
    // saw the same robot: upright, and never far from the truth's range.
    let text = std::fs::read_to_string(&estimate).unwrap();
    let trajectory = plant_sim::trajectory::Trajectory::from_csv(&text, "estimate.csv").unwrap();
    assert!(
        trajectory.samples.len() > 2500,
        "{} rows in 5 s at 1 kHz",
        trajectory.samples.len()
    );
    let est_worst = trajectory
        .samples
        .iter()
        .map(|s| s.state.tilt_rad.abs())
        .fold(0.0, f64::max);
    assert!(
        est_worst < worst + 0.05,
        "estimated |θ| {est_worst} vs true {worst}"
    );
    assert!(
        trajectory
            .samples
            .iter()
            .any(|s| s.applied_voltage_v != 0.0),
        "the estimate CSV carries the applied voltage"
    );
}

#[test]
fn killing_the_emulator_faults_the_link_and_the_bridge_reconnects() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let domain = 151;
    let link = dir.path().join("tty");
    let watcher = Watcher::new(domain);
    let mut arm_node = peer("hil_arm_client", domain);
    let arm = arm_node.client::<Trigger>("hw_bridge/arm").unwrap();
    let mut first = emulator(
        dir.path(),
        "emulator-1",
        &link,
        &["--initial-tilt-rad", "0.02"],
    );
    // the complementary filter here, the Kalman filter in the other tests
    let mut hw = bridge(
        dir.path(),
        domain,
        &link,
        &["arm_on_start:=true", "estimator:=complementary"],
    );
    let _ctl = controller(dir.path(), domain);
    hw.wait_for_line(topics::READY_LINE_PREFIX, READY_TIMEOUT);
    std::thread::sleep(Duration::from_millis(1000));
    assert!(
        watcher.any_status(|s| s.armed && s.link == "up"),
        "armed with the link up before the kill"
    );

    // A silent MCU first (SIGSTOP: the pty stays open, no frame comes): the link watchdog.
    first.signal("STOP");
    let stopped_at = Instant::now();
    let (seen_at, status) = watcher
        .status_where(stopped_at, Duration::from_secs(5), |s| {
            s.faults & BridgeStatus::FAULT_LINK_TIMEOUT != 0
        })
        .expect("no status reporting the link watchdog");
    let watchdog_s = (seen_at - stopped_at).as_secs_f64();
    eprintln!("link watchdog on hw_bridge/status {watchdog_s:.3} s after SIGSTOP");
    assert!(
        watchdog_s <= LINK_TIMEOUT_S + 0.25,
        "link watchdog reported {watchdog_s} s after the MCU went silent"
    );
    assert!(!status.armed && status.voltage == 0.0, "{status:?}");
    first.signal("CONT");
    watcher
        .status_where(Instant::now(), Duration::from_secs(20), |s| {
            s.link == "up" && s.estimator == "complementary"
        })
        .expect("the link did not come back after SIGCONT");

    first.signal("KILL");
    let killed_at = Instant::now();
    first.wait(EXIT_TIMEOUT);
    let (seen_at, status) = watcher
        .status_where(killed_at, Duration::from_secs(5), |s| {
            !s.armed
                && s.link != "up"
                && s.faults & (BridgeStatus::FAULT_LINK_CLOSED | BridgeStatus::FAULT_LINK_TIMEOUT)
                    != 0
        })
        .expect("no status reporting the lost link");
    let detected_s = (seen_at - killed_at).as_secs_f64();
    eprintln!("link loss on hw_bridge/status {detected_s:.3} s after SIGKILL: {status:?}");
    // the watchdog's period, plus DDS delivery and scheduling on a loaded machine
    assert!(
        detected_s <= LINK_TIMEOUT_S + 0.25,
        "link loss reported {detected_s} s after the kill"
    );
    assert!(
        status.voltage == 0.0,
        "voltage {} after the link loss",
        status.voltage
    );
    assert!(
        hw.stderr().contains("serial link lost") || hw.stderr().contains("link watchdog"),
        "the link fault is logged:\n{}",
        hw.stderr()
    );

    // A new MCU on the same link: the bridge reopens it (backoff), calibrates, streams again.
    std::thread::sleep(Duration::from_millis(500));
    let second_started = Instant::now();
    let mut second = emulator(
        dir.path(),
        "emulator-2",
        &link,
        &["--initial-tilt-rad", "0.02"],
    );
    let (_, back) = watcher
        .status_where(second_started, Duration::from_secs(20), |s| {
            s.link == "up" && s.estimator == "complementary"
        })
        .expect("the bridge did not reconnect and calibrate");
    assert!(back.reconnects >= 1, "{back:?}");
    eprintln!(
        "reconnected and calibrated {:.3} s after the new emulator started ({} reconnect attempts)",
        second_started.elapsed().as_secs_f64(),
        back.reconnects
    );
    assert!(!back.armed, "a reconnect never re-arms by itself");
    let streaming_from = Instant::now();
    std::thread::sleep(Duration::from_millis(500));
    let states = watcher.states_since(streaming_from);
    assert!(
        states > 200,
        "only {states} states in 0.5 s after reconnecting"
    );

    let response = call_arm(&arm);
    assert!(response.success, "re-arm refused: {}", response.message);
    assert!(
        watcher
            .status_where(Instant::now(), Duration::from_secs(5), |s| s.armed)
            .is_some(),
        "armed after the request"
    );
    hw.signal("INT");
    let exit = hw.wait(EXIT_TIMEOUT);
    assert!(exit.success(), "hw_bridge: {exit}\n{}", hw.stderr());
    second.signal("INT");
    second.wait(EXIT_TIMEOUT);
}

#[test]
fn killing_the_controller_zeroes_the_motors_within_the_command_watchdog() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let domain = 152;
    let (link, truth, mut emu) = emulated_robot(dir.path(), "0.03");
    let watcher = Watcher::new(domain);
    let mut hw = bridge(dir.path(), domain, &link, &["arm_on_start:=true"]);
    let mut ctl = controller(dir.path(), domain);
    hw.wait_for_line(topics::READY_LINE_PREFIX, READY_TIMEOUT);
    std::thread::sleep(Duration::from_millis(1500));
    ctl.signal("KILL");
    let killed_at = Instant::now();
    ctl.wait(EXIT_TIMEOUT);
    let (_, status) = watcher
        .status_where(killed_at, Duration::from_secs(5), |s| {
            s.faults & BridgeStatus::FAULT_COMMAND_TIMEOUT != 0
        })
        .expect("no status reporting the command timeout");
    assert!(status.armed, "a command timeout zeroes, it does not disarm");
    std::thread::sleep(Duration::from_millis(500));
    emu.signal("INT");
    emu.wait(EXIT_TIMEOUT);
    hw.signal("INT");
    assert!(hw.wait(EXIT_TIMEOUT).success());
    assert!(hw.stderr().contains("command watchdog"), "{}", hw.stderr());

    let rows = rows(&truth);
    let voltage = |r: &[f64; 6]| r[5];
    let first = first_driven(&rows);
    let last = rows.iter().rposition(|r| voltage(r) != 0.0).unwrap();
    assert!(
        last > first + 500,
        "the controller drove for more than 0.5 s"
    );
    // The last command, held: the run of identical voltages ending at `last`. While the
    // controller runs, sensor noise makes every command differ.
    let mut held_from = last;
    while held_from > first && voltage(&rows[held_from - 1]) == voltage(&rows[last]) {
        held_from -= 1;
    }
    let held_s = rows[last][0] - rows[held_from][0];
    eprintln!("last command held {held_s:.4} s, then 0 V");
    // watchdog + one period + the MCU's actuation latency + a scheduling margin
    assert!(
        held_s <= COMMAND_TIMEOUT_S + 0.03,
        "the last command was held {held_s} s (watchdog {COMMAND_TIMEOUT_S} s)"
    );
    assert!(
        rows[last + 1..].iter().all(|r| voltage(r) == 0.0),
        "0 V after the watchdog, to the end"
    );
    assert!(
        rows.len() > last + 200,
        "the emulator ran on after the zero"
    );
}

#[test]
fn tilting_past_the_cutoff_disarms() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let domain = 153;
    let (link, truth, mut emu) = emulated_robot(dir.path(), "0.1");
    let watcher = Watcher::new(domain);
    // 1 V cannot hold 0.1 rad: the robot falls under a controller that keeps trying.
    let mut hw = bridge(
        dir.path(),
        domain,
        &link,
        &["arm_on_start:=true", "safety.voltage_limit_v:=1.0"],
    );
    let _ctl = controller(dir.path(), domain);
    let (_, status) = watcher
        .status_where(Instant::now(), READY_TIMEOUT, |s| {
            s.faults & BridgeStatus::FAULT_TILT_CUTOFF != 0
        })
        .unwrap_or_else(|| panic!("no tilt cutoff reported:\n{}", hw.stderr()));
    assert!(!status.armed, "disarmed by the cutoff");
    assert_eq!(status.voltage, 0.0);
    std::thread::sleep(Duration::from_millis(500));
    emu.signal("INT");
    emu.wait(EXIT_TIMEOUT);
    hw.signal("INT");
    assert!(hw.wait(EXIT_TIMEOUT).success());
    assert!(hw.stderr().contains("tilt cutoff"), "{}", hw.stderr());

    let rows = rows(&truth);
    let first = first_driven(&rows);
    assert!(
        rows[first..].iter().all(|r| r[5].abs() <= 1.0 + 1e-9),
        "the bridge's 1 V limit"
    );
    let last_driven = rows.iter().rposition(|r| r[5] != 0.0).unwrap();
    let tilt_at_disarm = rows[last_driven][3];
    eprintln!("motors stopped at true θ = {tilt_at_disarm:.4} rad");
    // the bridge's 0.6 rad, not the controller's 0.8 rad, ended it (estimate lag allowed)
    assert!(
        (0.5..0.8).contains(&tilt_at_disarm.abs()),
        "the motors stopped at θ = {tilt_at_disarm} rad"
    );
    let fell_past_cutoff = rows.iter().any(|r| r[3].abs() > 1.0);
    assert!(fell_past_cutoff, "the robot fell (no floor in the model)");
}

//! Faults of the real node processes over loopback DDS, in realtime mode (wall clock, 1 kHz):
//!
//! 1. the controller is SIGKILLed while it is controlling: the plant holds its last command
//!    for `run.command_timeout_s`, then zeroes the voltage and says so on stderr (bounded in
//!    plant time whatever the machine's stalls; an attempt in which a stall had already made
//!    the controller command 0 V is repeated, up to 3);
//! 2. PD → LQR → SMC → FLC switched through `controller/set_strategy` in one run, under a
//!    sinusoidal push (see [`sinusoidal_pusher`] for why not from an initial tilt): the robot
//!    stays up and no voltage step near a switch exceeds the documented bumpless bound (plus
//!    the law's own step, measured away from the switches); an attempt in which a machine
//!    stall of ≥ 50 ms preceded a fall, or a 0 V hold covered a switch, is repeated, up to 3;
//! 3. a peer publishes non-finite voltage commands: the plant rejects them, logs it, and its
//!    state stays finite while the loop goes on;
//! 4. a tilted plant started 1.5 s before its controller holds its initial state until the
//!    first command, and the controller catches it from there (an attempt in which a stall of
//!    ≥ 50 ms preceded a fall is repeated, up to 3).
//!
//! Every test has a ROS_DOMAIN_ID of its own and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; the
//! children are killed on every path (drop guard) and every wait has a timeout. The tests take
//! a process-wide lock: they measure timing, and three 1 kHz loop pairs at once on a shared
//! 2-core machine would measure the machine instead.
//!
//! Needs the release binaries: `cargo build --release --workspace --bins`
//! (`BALANCEBOT_BIN_DIR` overrides where they are looked for).

use balancebot_e2e::{NodeProcess, Pusher, peer};
use balancebot_msgs::{
    ControllerStatus, SetStrategy, SetStrategyRequest, SetStrategyResponse, StateEstimate,
    VoltageCommand,
};
use rosnode::{Client, RosNode, qos, topics};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const PERIOD_S: f64 = 0.001;
/// Discovery plus start-up on a loaded machine.
const READY_TIMEOUT: Duration = Duration::from_secs(60);
const EXIT_TIMEOUT: Duration = Duration::from_secs(30);

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A domain per test, away from 0 and from the ranges the other suites derive from their pid
/// in the same way (they may run at the same time as this binary).
fn domain(offset: u32) -> u16 {
    (100 + (std::process::id() * 7 + 3 + offset) % 120) as u16
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("balancebot-faults-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A node binary of the workspace as a [`NodeProcess`] on loopback in `domain`.
fn spawn_node(binary: &str, dir: &Path, domain: u16, args: &[&str]) -> NodeProcess {
    NodeProcess::spawn(&balancebot_e2e::binary(binary), binary, dir, domain, args)
}

/// `t, x, x_dot, theta, theta_dot, voltage` rows of the plant's trajectory CSV.
fn rows(path: &Path) -> Vec<[f64; 6]> {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("trajectory {}: {e}", path.display()));
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,x,x_dot,theta,theta_dot,voltage"));
    lines
        .map(|line| {
            let values: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
            values.try_into().unwrap()
        })
        .collect()
}

fn plant_args(csv: &Path, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = [
        "--ros-args",
        "-p",
        "run.time_mode:=realtime",
        "-p",
        "run.control_period_s:=0.001",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.push("-p".into());
    args.push(format!("run.trajectory_csv:={}", csv.display()));
    for arg in extra {
        args.push("-p".into());
        args.push(arg.to_string());
    }
    args
}

fn refs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

/// Keeps the robot busy: a 1 Hz sinusoidal body force of `amplitude_n` on `disturbance` every
/// 5 ms once [`Pusher::start`] is called (the realtime plant holds a disturbance for its
/// watchdog time). Why: a realtime plant integrates from its start, before any controller is
/// connected, so a run cannot start tilted (0.05 rad falls past the controller's 0.8 rad limit
/// in ~0.2 s, discovery takes ~0.5-1 s); it starts upright, where every law commands exactly
/// 0 V, and this force gives the controller something to do.
fn sinusoidal_pusher(domain: u16, amplitude_n: f64) -> Pusher {
    Pusher::new(domain, "pusher", "", move |t_s| {
        Some(amplitude_n * (2.0 * std::f64::consts::PI * t_s).sin())
    })
}

fn epoch_s(at: SystemTime) -> f64 {
    at.duration_since(UNIX_EPOCH).unwrap().as_secs_f64()
}

// ---------------------------------------------------------------------------------------------
// 1. watchdog

/// Why an attempt of a realtime test could not judge what it tests (the machine, not the
/// code under test); anything the code itself got wrong panics instead.
struct Inconclusive(String);

/// Attempts of a realtime test run one after another until one is conclusive (it passed, or
/// it panicked); fails with every reason if none of `ATTEMPTS` was.
fn until_conclusive(what: &str, attempt: impl Fn(u32) -> Result<(), Inconclusive>) {
    const ATTEMPTS: u32 = 3;
    let mut inconclusive = Vec::new();
    for n in 0..ATTEMPTS {
        match attempt(n) {
            Ok(()) => return,
            Err(Inconclusive(why)) => {
                eprintln!("attempt {}: cannot judge {what}: {why}", n + 1);
                inconclusive.push(why);
            }
        }
    }
    panic!(
        "none of {ATTEMPTS} attempts could judge {what}:\n{}",
        inconclusive.join("\n")
    );
}

/// The plant's watchdog time: a longer gap in its rows is a loop the machine opened.
const STALL_S: f64 = 0.05;

/// The verdict on a run that went wrong (`what`): inconclusive when a stall of at least
/// [`STALL_S`] came before the first row with |tilt| ≥ `limit_rad` (all rows if none); a
/// failure otherwise. A realtime plant that was not scheduled skips the periods it missed, so a
/// gap between rows is a stretch in which nobody closed the loop.
fn fell_after_a_stall(rows: &[[f64; 6]], limit_rad: f64, what: &str) -> Inconclusive {
    let fall = rows
        .iter()
        .position(|r| r[3].abs() >= limit_rad)
        .unwrap_or(rows.len());
    let (stall_at_s, stall_s) = rows[..fall]
        .windows(2)
        .map(|w| (w[0][0], w[1][0] - w[0][0]))
        .fold((0.0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    let what = format!(
        "{what}; longest stall before the fall {:.0} ms at t = {stall_at_s:.3} s",
        stall_s * 1e3
    );
    assert!(stall_s >= STALL_S, "{what}");
    Inconclusive(what)
}

#[test]
fn killing_the_controller_makes_the_plant_zero_the_voltage_within_the_watchdog_period() {
    let _serial = serial();
    // The watchdog can only be judged when the controller was really controlling at the kill.
    // This VM now and then stops both node processes for 50-100 ms: the controller then
    // commands 0 V for stale state, and a robot left open-loop that long can fall (CI saw it:
    // 0 V from 0.4 s before the kill, the fall latch). Such an attempt is repeated; a wrong
    // hold fails at once, in any attempt.
    until_conclusive("the watchdog", watchdog_attempt);
}

fn watchdog_attempt(attempt: u32) -> Result<(), Inconclusive> {
    const TIMEOUT_S: f64 = 0.05;
    // CSV times are sums of periods printed in shortest form: compare with a hair of slack.
    const ROUNDING_S: f64 = 1e-9;
    let dir = scratch(&format!("watchdog-{attempt}"));
    let domain = domain(10 + attempt);
    let csv = dir.join("plant.csv");
    let pusher = sinusoidal_pusher(domain, 1.0);
    let mut watcher = peer("command_watcher", domain);
    let commands = watcher
        .subscription::<VoltageCommand>(topics::VOLTAGE_COMMAND, qos::reliable())
        .unwrap();
    let args = plant_args(&csv, &[&format!("run.command_timeout_s:={TIMEOUT_S}")]);
    let mut plant = spawn_node("plant_sim", &dir, domain, &refs(&args));
    let mut controller = spawn_node(
        "controller",
        &dir,
        domain,
        &["--ros-args", "-p", "run.time_mode:=realtime"],
    );
    plant.wait_for_line(topics::READY_LINE_PREFIX, READY_TIMEOUT);
    pusher.start();
    let kill_after = Instant::now() + Duration::from_millis(1500);
    // Kill (SIGKILL, no `kill` process in between) right after a non-zero command: the
    // controller is answering states then, not holding 0 V.
    let mut last_command = None;
    let give_up = kill_after + Duration::from_secs(2);
    loop {
        match rosnode::receive(&commands, Duration::from_millis(100)) {
            Ok(Some(command)) => {
                let voltage = command.voltage;
                last_command = Some(command);
                if voltage != 0.0 && Instant::now() >= kill_after {
                    break;
                }
            }
            Ok(None) => {}
            Err(e) => panic!("voltage command did not decode: {e:?}"),
        }
        if Instant::now() >= give_up {
            break;
        }
    }
    controller.child.kill().expect("SIGKILL the controller");
    let killed = controller.wait(EXIT_TIMEOUT);
    assert!(!killed.success(), "the controller was SIGKILLed: {killed}");
    // What it sent before it died and is still on its way.
    while let Ok(Some(command)) = rosnode::receive(&commands, Duration::from_millis(200)) {
        last_command = Some(command);
    }
    std::thread::sleep(Duration::from_millis(1000));
    plant.signal("INT");
    let exit = plant.wait(EXIT_TIMEOUT);
    assert!(exit.success(), "plant_sim: {exit}\n{}", plant.stderr());
    let last_command = last_command.expect("the controller never sent a command");
    if last_command.voltage == 0.0 {
        let cutoff = controller
            .stderr()
            .lines()
            .rfind(|l| l.contains("commanding 0 V"))
            .unwrap_or("(no cutoff logged)")
            .to_string();
        return Err(Inconclusive(format!(
            "its last command was 0 V; its last cutoff line: {cutoff}"
        )));
    }

    let rows = rows(&csv);
    let voltage = |r: &[f64; 6]| r[5];
    let first = rows
        .iter()
        .position(|r| voltage(r) != 0.0)
        .expect("the controller never commanded a non-zero voltage");
    let last = rows.iter().rposition(|r| voltage(r) != 0.0).unwrap();
    assert_eq!(
        voltage(&rows[last]),
        last_command.voltage,
        "the plant's last non-zero voltage is not the controller's last command"
    );
    // The last command held: the run of identical voltages that ends at `last`. While the
    // controller runs, every period brings a new state and so a new command.
    let mut held_from = last;
    while held_from > first && voltage(&rows[held_from - 1]) == voltage(&rows[last]) {
        held_from -= 1;
    }
    assert!(
        rows.len() > last + 2,
        "the plant stopped right after the last command"
    );
    let t = |r: usize| rows[r][0];
    let controlled_s = t(held_from) - t(first);
    eprintln!(
        "first command at t = {:.4} s, last at {:.4} s (controlled {controlled_s:.3} s), \
         held over rows {:.4}..={:.4} s, zero from {:.4} s (next row {:.4} s) to {:.4} s",
        t(first),
        t(held_from),
        t(held_from),
        t(last),
        t(last + 1),
        t(last + 2),
        t(rows.len() - 1)
    );

    // Before the kill the loop really was closed: non-zero, changing voltages for ~1.5 s
    // (otherwise a zero voltage afterwards would prove nothing). The first non-zero command
    // answers the first push, which follows the ready line by the pusher's discovery, so a
    // little less than 1.5 s is fine. Stale-state holds (0 V) and periods in which a stalled
    // controller had not answered yet (same voltage) are what the margins allow for.
    assert!(
        (0.8..4.0).contains(&controlled_s),
        "the last command came {controlled_s} s after the first; the kill was 1.5 s after it"
    );
    let before = &rows[first..held_from];
    let non_zero = before.iter().filter(|r| voltage(r) != 0.0).count();
    assert!(
        non_zero as f64 >= 0.8 * before.len() as f64,
        "{non_zero} of {} rows non-zero before the kill",
        before.len()
    );
    let changes = before.windows(2).filter(|w| w[0][5] != w[1][5]).count();
    assert!(
        changes as f64 >= 0.5 * before.len() as f64,
        "the voltage changed in only {changes} of {} periods before the kill",
        before.len()
    );
    // The watchdog: the last command is held for the timeout (not zeroed early, not held on).
    // In plant time a row's command is polled at or after the row's own deadline and before
    // the next row's (a row after a stall starts later: the plant skips the missed periods),
    // so the wall-clock hold lies strictly between these two spans, whatever the stalls.
    let shortest_s = t(last) - t(held_from + 1);
    let longest_s = t(last + 2) - t(held_from);
    assert!(
        shortest_s < TIMEOUT_S + ROUNDING_S,
        "the last command was still applied {:.1} ms after it arrived, watchdog {:.0} ms",
        shortest_s * 1e3,
        TIMEOUT_S * 1e3
    );
    assert!(
        longest_s > TIMEOUT_S - ROUNDING_S,
        "the voltage was zeroed at most {:.1} ms after the last command arrived, watchdog {:.0} ms",
        longest_s * 1e3,
        TIMEOUT_S * 1e3
    );
    // ... and the plant went on at zero volts until it was stopped ~1 s later.
    assert!(rows[last + 1..].iter().all(|r| voltage(r) == 0.0));
    let zero_for_s = t(rows.len() - 1) - t(last + 1);
    assert!(zero_for_s > 0.5, "only {zero_for_s} s at zero volts");
    assert!(rows.iter().flatten().all(|v| v.is_finite()));
    let stderr = plant.stderr();
    assert!(
        stderr.contains("watchdog: no command for") && stderr.contains("voltage zeroed"),
        "plant_sim stderr:\n{stderr}"
    );
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// 2. bumpless switching in realtime

/// What the controller node documents (nodes/controller_node/src/switching.rs, "Bumpless
/// transfer"): after a switch the transfer adds at most |c|·(1 − exp(−T/τ)) to the new law's
/// own per-period step, with |c| ≤ 2·voltage_limit_v. T = 1 ms, τ = 0.1 s (the node's default
/// run.bumpless_time_constant_s), 12 V: 0.239 V.
fn documented_transfer_bound_v() -> f64 {
    2.0 * 12.0 * (1.0 - (-PERIOD_S / 0.1f64).exp())
}

struct SwitchPeer {
    _node: RosNode,
    client: Client<SetStrategyRequest, SetStrategyResponse>,
    status: rosnode::Subscription<ControllerStatus>,
    states: rosnode::Subscription<StateEstimate>,
}

impl SwitchPeer {
    fn call(&mut self, strategy: &str) -> SetStrategyResponse {
        let deadline = Instant::now() + Duration::from_secs(30);
        while Instant::now() < deadline {
            // Re-sent until answered: a request written before the service matched is lost.
            self.client
                .send_request(SetStrategyRequest {
                    strategy: strategy.to_string(),
                })
                .expect("send request");
            let sent = Instant::now();
            while sent.elapsed() < Duration::from_secs(1) {
                if let Ok(Some((_id, response))) = self.client.receive_response() {
                    return response;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        panic!("no SetStrategy response for {strategy} within 30 s");
    }

    /// The first status that reports `strategy` active (no safety cutoff), within 10 s; the
    /// newest cutoff reason otherwise.
    fn status_with(&mut self, strategy: &str) -> Result<ControllerStatus, String> {
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut newest = None;
        while Instant::now() < deadline {
            match rosnode::receive(&self.status, Duration::from_millis(50)) {
                Ok(Some(status)) if status.strategy == strategy && status.active => {
                    return Ok(status);
                }
                Ok(Some(status)) => newest = Some(status),
                Ok(None) => {}
                Err(e) => panic!("status did not decode: {e:?}"),
            }
        }
        Err(format!(
            "no active /controller/status with strategy {strategy} within 10 s (newest: {newest:?})"
        ))
    }
}

#[test]
fn switching_pd_lqr_smc_flc_in_realtime_keeps_the_robot_up_without_a_voltage_step() {
    let _serial = serial();
    // This VM now and then stops both node processes for 0.1-0.25 s (2 of 12 idle runs at
    // 17:47 UTC, 2026-12-12: the robot fell 0.1-0.5 s after a 185 ms and a 236 ms gap in the
    // plant's rows). No law catches a robot left open-loop that long, so such an attempt is
    // repeated; a fall without such a stall, or a voltage step past the bound, fails at once.
    until_conclusive("the switching", switching_attempt);
}

fn switching_attempt(attempt: u32) -> Result<(), Inconclusive> {
    const TILT_LIMIT_RAD: f64 = 0.2;
    let dir = scratch(&format!("switching-{attempt}"));
    let domain = domain(20 + attempt);
    let csv = dir.join("plant.csv");
    let args = plant_args(
        &csv,
        &[
            "model:=nonlinear",
            "voltage_saturation:=true",
            "voltage_limit_v:=12.0",
            "run.command_timeout_s:=0.05",
        ],
    );
    // 0.3 N: enough to keep every law working (non-zero, changing voltages at each switch),
    // small enough that the FLC rides out the stale-state holds a loaded machine causes
    // (with 1 N it fell once in three runs, ~0.8 s after a 66 ms command gap).
    let pusher = sinusoidal_pusher(domain, 0.3);
    let mut node = peer("switch_test", domain);
    let client = node.client::<SetStrategy>(topics::SET_STRATEGY).unwrap();
    let status = node
        .subscription::<ControllerStatus>(topics::CONTROLLER_STATUS, qos::status())
        .unwrap();
    let states = node
        .subscription::<StateEstimate>(topics::STATE, qos::reliable())
        .unwrap();
    let mut peer = SwitchPeer {
        _node: node,
        client,
        status,
        states,
    };
    let mut plant = spawn_node("plant_sim", &dir, domain, &refs(&args));
    // The nonlinear-12v preset is the controller's built-in default; PD first.
    let mut controller = spawn_node(
        "controller",
        &dir,
        domain,
        &[
            "--ros-args",
            "-p",
            "run.time_mode:=realtime",
            "-p",
            "strategy:=pd",
            "-p",
            "run.service_framing:=enhanced",
        ],
    );
    let ready = plant.wait_for_line(topics::READY_LINE_PREFIX, READY_TIMEOUT);
    pusher.start();
    let mut trouble = peer.status_with("pd").err();
    // One state sample ties the plant's time (CSV) to the system time: its stamp is the
    // plant's start time plus its plant time, and its tilt identifies its CSV row.
    let anchor = match rosnode::receive(&peer.states, Duration::from_secs(10)) {
        Ok(Some(state)) => state,
        Ok(None) => panic!("no state from plant_sim"),
        Err(e) => panic!("state did not decode: {e:?}"),
    };
    let mut switches = Vec::new();
    for (i, strategy) in ["lqr", "smc", "flc"].into_iter().enumerate() {
        if trouble.is_some() {
            break;
        }
        let at = ready + Duration::from_secs(i as u64 + 1);
        std::thread::sleep(at.saturating_duration_since(Instant::now()));
        let sent = epoch_s(SystemTime::now());
        let response = peer.call(strategy);
        let answered = epoch_s(SystemTime::now());
        assert!(response.success, "{strategy}: {}", response.message);
        trouble = peer.status_with(strategy).err();
        switches.push((strategy, sent, answered));
    }
    if trouble.is_none() {
        std::thread::sleep(Duration::from_millis(1000));
        match peer.status_with("flc") {
            Ok(status) => assert_eq!(status.rejected_inputs, 0, "{status:?}"),
            Err(why) => trouble = Some(why),
        }
    }
    // The plant first, so that the controller's 0 V at its exit never reaches the CSV.
    drop(pusher);
    plant.signal("INT");
    assert!(plant.wait(EXIT_TIMEOUT).success(), "{}", plant.stderr());
    controller.signal("TERM");
    assert!(controller.wait(EXIT_TIMEOUT).success());

    let rows = rows(&csv);
    let anchor_row = rows
        .iter()
        .find(|r| {
            r[3].to_bits() == anchor.tilt.to_bits() && r[1].to_bits() == anchor.position.to_bits()
        })
        .expect("the anchor state is a row of the CSV");
    let start_epoch_s = anchor.header.stamp.as_secs_f64() - anchor_row[0];
    let first = rows.iter().position(|r| r[5] != 0.0).expect("no command");
    let max_tilt = rows.iter().map(|r| r[3].abs()).fold(0.0, f64::max);
    if trouble.is_some() || max_tilt >= TILT_LIMIT_RAD {
        let what = format!(
            "|tilt| reached {max_tilt:.3} rad; {}",
            trouble.as_deref().unwrap_or("statuses fine")
        );
        return Err(fell_after_a_stall(&rows, TILT_LIMIT_RAD, &what));
    }
    assert!(rows.iter().flatten().all(|v| v.is_finite()));

    // The voltage step per control period between consecutive rows (a row after a missed
    // plant deadline spans several periods; its step is shared out over them).
    let step = |r: usize| {
        let periods = ((rows[r][0] - rows[r - 1][0]) / PERIOD_S).round().max(1.0);
        (rows[r][5] - rows[r - 1][5]).abs() / periods
    };
    // Around a switch: from just before the request went out to one transfer time constant
    // after its answer (the offset has decayed to 1/e by then).
    let windows: Vec<(f64, f64)> = switches
        .iter()
        .map(|&(_, sent, answered)| (sent - start_epoch_s - 0.005, answered - start_epoch_s + 0.1))
        .collect();
    let in_window = |t: f64| windows.iter().any(|&(a, b)| (a..=b).contains(&t));
    // Exact 0 V rows are safety holds, not a law's output: the controller's stale-state
    // cutoff (newest state > 5 periods old) and the plant's watchdog, both of which a loaded
    // shared machine triggers now and then. Steps into or out of them are left out (counted
    // and printed), and so is the τ after one: from the baseline after any hold (after a
    // controller hold the law restarts bumplessly from 0 V: transfer, not the law's own step),
    // from the switch windows after a long one (≥ 5 ms, the plant's watchdog after a stall:
    // the controller never knew, and its command comes back from wherever the law is by then).
    let zero_times: Vec<f64> = rows[first..]
        .iter()
        .filter(|r| r[5] == 0.0)
        .map(|r| r[0])
        .collect();
    let long_hold_ends: Vec<f64> = (first + 1..rows.len())
        .filter(|&r| rows[r][5] != 0.0 && rows[r - 1][5] == 0.0)
        .filter(|&r| {
            let hold_start = (first..r).rev().take_while(|&z| rows[z][5] == 0.0).last();
            hold_start.is_some_and(|z| rows[r][0] - rows[z][0] >= 0.005)
        })
        .map(|r| rows[r][0])
        .collect();
    let holds = |r: usize| rows[r][5] == 0.0 || rows[r - 1][5] == 0.0;
    let within_tau_after = |ends: &[f64], t: f64| ends.iter().any(|&z| (z..=z + 0.1).contains(&t));
    let after_hold = |t: f64| within_tau_after(&zero_times, t);
    let after_long_hold = |t: f64| within_tau_after(&long_hold_ends, t);
    // The law's own step: away from the switches and holds, after the first 0.2 s of control.
    let settled_from = rows[first][0] + 0.2;
    let baseline_v = (first + 1..rows.len())
        .filter(|&r| rows[r][0] >= settled_from && !in_window(rows[r][0]))
        .filter(|&r| !holds(r) && !after_hold(rows[r][0]))
        .map(step)
        .fold(0.0, f64::max);
    eprintln!(
        "{} rows, {} of them 0 V holds after the first command",
        rows.len(),
        zero_times.len()
    );
    // The docs bound the transfer's addition to the new law's own step, so the two add up.
    // The baseline is doubled because the plant and controller loops are not phase-locked:
    // with jitter one plant period can take in two controller periods' change (and the
    // transfer's term twice); the 10 % is measurement margin.
    let transfer_v = documented_transfer_bound_v();
    let limit_v = 1.1 * 2.0 * (baseline_v + transfer_v);
    eprintln!(
        "max |tilt| {max_tilt:.4} rad; per-period step away from switches {:.4} V, transfer bound {transfer_v:.4} V, limit {limit_v:.4} V",
        baseline_v
    );
    for (&(strategy, _, _), &(from, to)) in switches.iter().zip(&windows) {
        let in_switch = |r: &usize| (from..=to).contains(&rows[*r][0]);
        let judged = |r: &usize| !holds(*r) && !after_long_hold(rows[*r][0]);
        let left_out = (first + 1..rows.len())
            .filter(in_switch)
            .filter(|r| !judged(r))
            .count();
        // The switch itself (request to answer, plus 10 ms) must be judged, or this attempt
        // says nothing about it.
        let answer_window = from..=(to - 0.1 + 0.01);
        if !(first + 1..rows.len())
            .filter(|r| answer_window.contains(&rows[*r][0]))
            .any(|r| judged(&r))
        {
            return Err(Inconclusive(format!(
                "the switch to {strategy} (plant t ≈ {from:.3} s) came during or just after a 0 V hold"
            )));
        }
        let (worst_r, worst_v) = (first + 1..rows.len())
            .filter(in_switch)
            .filter(judged)
            .map(|r| (r, step(r)))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        assert!(worst_r > 0, "{strategy}: no CSV rows around the switch");
        eprintln!(
            "switch to {strategy} at plant t ≈ {from:.3}..{to:.3} s: largest step {worst_v:.4} V/period at t = {:.4} s (voltage {:.3} V); {left_out} rows into, out of or within τ after 0 V holds left out",
            rows[worst_r][0], rows[worst_r][5]
        );
        assert!(
            worst_v <= limit_v,
            "switch to {strategy}: a {worst_v} V step at t = {} s exceeds {limit_v} V",
            rows[worst_r][0]
        );
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// 3. a malformed input

#[test]
fn non_finite_voltage_commands_are_rejected_and_the_plant_goes_on() {
    let _serial = serial();
    let dir = scratch("non-finite");
    let domain = domain(2);
    let csv = dir.join("plant.csv");
    let args = plant_args(&csv, &[]);
    let mut node = peer("bad_commander", domain);
    let commands = node
        .publisher::<VoltageCommand>(topics::VOLTAGE_COMMAND, qos::reliable())
        .unwrap();
    let states = node
        .subscription::<StateEstimate>(topics::STATE, qos::reliable())
        .unwrap();
    let mut plant = spawn_node("plant_sim", &dir, domain, &refs(&args));
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    let mut sent = 0usize;
    let publish_bad = |sent: &mut usize| {
        let command = VoltageCommand {
            voltage: bad[*sent % bad.len()],
            ..VoltageCommand::default()
        };
        commands.publish(command).expect("publish");
        *sent += 1;
    };
    // Until the plant takes the first one (discovery), then for one more second.
    let deadline = Instant::now() + READY_TIMEOUT;
    while !plant.stdout().contains(topics::READY_LINE_PREFIX) {
        assert!(Instant::now() < deadline, "plant_sim never took a command");
        assert!(
            plant.child.try_wait().unwrap().is_none(),
            "{}",
            plant.stderr()
        );
        publish_bad(&mut sent);
        std::thread::sleep(Duration::from_millis(10));
    }
    let flood_started = Instant::now();
    let mut states_seen = 0;
    while flood_started.elapsed() < Duration::from_secs(1) {
        publish_bad(&mut sent);
        while let Ok(Some(state)) = rosnode::receive(&states, Duration::ZERO) {
            assert!(
                [state.position, state.velocity, state.tilt, state.tilt_rate]
                    .iter()
                    .all(|v| v.is_finite()),
                "non-finite state published: {state:?}"
            );
            states_seen += 1;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    plant.signal("INT");
    assert!(plant.wait(EXIT_TIMEOUT).success(), "{}", plant.stderr());
    assert!(
        states_seen > 100,
        "only {states_seen} states during the flood"
    );
    let stderr = plant.stderr();
    assert!(
        stderr.contains("non-finite input") && stderr.contains("rejected"),
        "plant_sim stderr:\n{stderr}"
    );
    let rows = rows(&csv);
    assert!(rows.iter().flatten().all(|v| v.is_finite()));
    assert!(
        rows.iter().all(|r| r[5] == 0.0),
        "a non-finite command was applied"
    );
    // The loop went on through the flood: rows up to the stop, about one per period.
    let span = rows.last().unwrap()[0] - rows[0][0];
    assert!(span > 1.0, "the plant ran {span} s");
    assert!(
        rows.len() as f64 > 0.5 * span / PERIOD_S,
        "{} rows in {span} s",
        rows.len()
    );
}

// ---------------------------------------------------------------------------------------------
// 4. a tilted start waits for its controller

#[test]
fn a_realtime_plant_holds_a_tilted_start_until_the_first_command() {
    let _serial = serial();
    // A machine stall while the controller catches the lean can drop the robot (as in the
    // switching test): such an attempt is repeated.
    until_conclusive("the catch after the hold", hold_attempt);
}

fn hold_attempt(attempt: u32) -> Result<(), Inconclusive> {
    const TILT_RAD: f64 = 0.05;
    const LEAN_LIMIT_RAD: f64 = 0.2;
    // Free, a 0.05 rad lean falls past the fall limit well within this.
    const CONTROLLER_LATE: Duration = Duration::from_millis(1500);
    // Domains 178–180: this test's own (the brief's range for new tests, 170–189).
    let domain = 178 + attempt as u16;
    let dir = scratch(&format!("hold-{attempt}"));
    let csv = dir.join("plant.csv");
    let args = plant_args(&csv, &[&format!("initial_state.tilt_rad:={TILT_RAD}")]);
    let mut plant = spawn_node("plant_sim", &dir, domain, &refs(&args));
    std::thread::sleep(CONTROLLER_LATE);
    assert!(
        !plant.stdout().contains(topics::READY_LINE_PREFIX),
        "ready without any controller"
    );
    let _controller = spawn_node(
        "controller",
        &dir,
        domain,
        &["--ros-args", "-p", "run.time_mode:=realtime"],
    );
    plant.wait_for_line(topics::READY_LINE_PREFIX, READY_TIMEOUT);
    std::thread::sleep(Duration::from_millis(1500));
    plant.signal("INT");
    let exit = plant.wait(EXIT_TIMEOUT);
    assert!(exit.success(), "plant_sim: {exit}\n{}", plant.stderr());

    let rows = rows(&csv);
    assert!(rows.len() > 500, "only {} rows", rows.len());
    // The first row is the plant's time 0 at the first command: the initial state, untouched
    // by the discovery time before it.
    assert_eq!(rows[0][0], 0.0);
    assert_eq!(
        rows[0][3], TILT_RAD,
        "the tilt moved before the first command"
    );
    assert_eq!((rows[0][1], rows[0][2], rows[0][4]), (0.0, 0.0, 0.0));
    // ... and the controller catches it from there.
    let worst_rad = rows.iter().map(|r| r[3].abs()).fold(0.0, f64::max);
    eprintln!("largest lean after the hold: {worst_rad:.4} rad");
    if worst_rad >= LEAN_LIMIT_RAD {
        let what = format!("the robot leaned to {worst_rad} rad");
        return Err(fell_after_a_stall(&rows, LEAN_LIMIT_RAD, &what));
    }
    let summary = plant.stdout();
    assert!(
        summary.contains("initial state held"),
        "plant_sim stdout:\n{summary}"
    );
    Ok(())
}

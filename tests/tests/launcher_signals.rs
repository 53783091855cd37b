//! No node outlives its launcher, and a node left alone does not flood its log.
//!
//! - `balancebot run` (realtime, recorded) is sent SIGTERM mid-run, as `kill`, `timeout` or a
//!   service manager would: every node of the run is gone 2 s after the launcher, and the bag
//!   opens as it is.
//! - The launcher is SIGKILLed mid-run: the nodes notice (the kernel's parent-death signal) and
//!   stop; 2 s later none is left, and the bag opens (after `bag recover` if need be).
//! - A realtime controller whose plant went away writes a bounded number of log lines in 30 s
//!   (it wrote one per control period, 1,000 a second, before throttling).
//!
//! A process "of the run" is any whose command line names the run's folder: the launcher hands
//! every node a parameter file from there. Every test has a ROS domain of its own and
//! ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.

use balancebot_e2e::{NodeProcess, binary, loopback_command};
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

fn domain(offset: u32) -> u16 {
    (100 + (std::process::id() * 11 + 5 + offset) % 120) as u16
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("balancebot-signals-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// PIDs of the processes whose command line mentions `needle`.
fn processes_naming(needle: &str) -> Vec<(u32, String)> {
    let mut found = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return found;
    };
    for entry in entries.flatten() {
        let Some(pid) = entry
            .file_name()
            .to_str()
            .and_then(|s| s.parse::<u32>().ok())
        else {
            continue;
        };
        if pid == std::process::id() {
            continue;
        }
        let Ok(raw) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let line = String::from_utf8_lossy(&raw).replace('\0', " ");
        if line.contains(needle) {
            found.push((pid, line));
        }
    }
    found
}

/// A realtime, recorded `balancebot run` whose launcher has printed that its nodes connected.
struct Launched {
    launcher: Child,
    stderr: PathBuf,
    run_dir: PathBuf,
    bag: PathBuf,
}

impl Launched {
    fn start(name: &str, domain: u16) -> Launched {
        let dir = scratch(name);
        let run_dir = dir.join("run");
        let bag = dir.join("bag");
        let stderr = dir.join("launcher.err");
        let launcher = loopback_command("balancebot", domain)
            .args(["run", "--controller", "lqr", "--scenario", "paper-impulse"])
            .args(["--time", "realtime", "--run-dir"])
            .arg(&run_dir)
            .arg("--bag")
            .arg(&bag)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .spawn()
            .expect("start balancebot run");
        let mut launched = Launched {
            launcher,
            stderr,
            run_dir,
            bag,
        };
        launched.wait_connected();
        launched
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    fn wait_connected(&mut self) {
        let deadline = Instant::now() + Duration::from_secs(60);
        while !self.stderr().contains("nodes connected") {
            if let Some(status) = self.launcher.try_wait().unwrap() {
                panic!(
                    "balancebot run ended ({status}) before its nodes connected:\n{}",
                    self.stderr()
                );
            }
            assert!(
                Instant::now() < deadline,
                "no connection within 60 s:\n{}",
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The launcher's exit status, waiting at most `timeout`.
    fn wait_launcher(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.launcher.try_wait().unwrap() {
                return status;
            }
            if Instant::now() > deadline {
                let _ = self.launcher.kill();
                panic!(
                    "the launcher did not exit within {timeout:?}:\n{}",
                    self.stderr()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Asserts that no process of the run is left `within` after now, and kills any that is
    /// (so a failing test does not leave them behind).
    fn assert_no_process_left(&self, within: Duration) {
        let needle = self.run_dir.display().to_string();
        let deadline = Instant::now() + within;
        let mut left = processes_naming(&needle);
        while !left.is_empty() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(50));
            left = processes_naming(&needle);
        }
        for (pid, _) in &left {
            let _ = std::process::Command::new("kill")
                .args(["-KILL", &pid.to_string()])
                .status();
        }
        assert!(
            left.is_empty(),
            "{} process(es) of the run still running {within:?} after the launcher ended:\n{}",
            left.len(),
            left.iter()
                .map(|(pid, line)| format!("  {pid}: {line}"))
                .collect::<Vec<_>>()
                .join("\n")
        );
    }
}

impl Drop for Launched {
    /// The run's files go with a passing test; a failing one leaves them to read.
    fn drop(&mut self) {
        let _ = self.launcher.kill();
        let _ = self.launcher.wait();
        if !std::thread::panicking()
            && let Some(dir) = self.run_dir.parent()
        {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

fn bag_command(args: &[&str], bag: &Path) -> std::process::Output {
    std::process::Command::new(binary("balancebot"))
        .args(["bag"])
        .args(args)
        .arg(bag)
        .output()
        .expect("run balancebot bag")
}

/// `/state` messages the bag holds, from `bag info`'s table.
fn state_messages(info: &str) -> u64 {
    info.lines()
        .find(|l| l.starts_with("| /state |"))
        .and_then(|l| l.trim_end_matches('|').rsplit('|').next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or(0)
}

#[test]
fn sigterm_to_the_launcher_stops_every_node_and_finishes_the_bag() {
    let mut run = Launched::start("sigterm", domain(1));
    std::thread::sleep(Duration::from_secs(2)); // mid-run: the scenario lasts 10 s
    let sent = std::process::Command::new("kill")
        .args(["-TERM", &run.launcher.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let status = run.wait_launcher(Duration::from_secs(40));
    // first, so that a failing run leaves no process behind
    run.assert_no_process_left(Duration::from_secs(2));
    assert_eq!(
        status.code(),
        Some(128 + 15),
        "exit status {status}:\n{}",
        run.stderr()
    );
    assert!(
        run.stderr().contains("stopped by SIGTERM"),
        "{}",
        run.stderr()
    );
    let info = bag_command(&["info"], &run.bag);
    let text = String::from_utf8_lossy(&info.stdout).into_owned();
    assert!(
        info.status.success(),
        "bag info failed: {}",
        String::from_utf8_lossy(&info.stderr)
    );
    assert!(
        run.bag.join("metadata.yaml").is_file(),
        "the recorder did not finish the bag"
    );
    assert!(
        state_messages(&text) > 500,
        "too few /state messages:\n{text}"
    );
}

#[test]
fn a_sigkilled_launcher_takes_its_nodes_along_and_the_bag_opens() {
    let mut run = Launched::start("sigkill", domain(2));
    std::thread::sleep(Duration::from_secs(2));
    run.launcher.kill().expect("SIGKILL the launcher");
    let status = run.wait_launcher(Duration::from_secs(5));
    assert!(!status.success());
    run.assert_no_process_left(Duration::from_secs(2));
    let mut info = bag_command(&["info"], &run.bag);
    if !info.status.success() {
        let recovered = run.bag.with_file_name("bag-recovered");
        let out = std::process::Command::new(binary("balancebot"))
            .args(["bag", "recover"])
            .arg(&run.bag)
            .arg("--output")
            .arg(&recovered)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "bag recover: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        info = bag_command(&["info"], &recovered);
    }
    let text = String::from_utf8_lossy(&info.stdout).into_owned();
    assert!(
        info.status.success(),
        "bag info: {}",
        String::from_utf8_lossy(&info.stderr)
    );
    assert!(
        state_messages(&text) > 500,
        "too few /state messages:\n{text}"
    );
}

#[test]
fn a_realtime_controller_without_its_plant_writes_a_bounded_log() {
    let dir = scratch("alone");
    let domain = domain(3);
    let csv = dir.join("plant.csv");
    let mut plant = NodeProcess::spawn(
        &binary("plant_sim"),
        "plant_sim",
        &dir,
        domain,
        &[
            "--ros-args",
            "-p",
            "run.time_mode:=realtime",
            "-p",
            "run.duration_s:=2.0",
            "-p",
            &format!("run.trajectory_csv:={}", csv.display()),
        ],
    );
    let mut controller = NodeProcess::spawn(
        &binary("controller"),
        "controller",
        &dir,
        domain,
        &["--ros-args", "-p", "run.time_mode:=realtime"],
    );
    plant.wait_for_line(rosnode::topics::READY_LINE_PREFIX, Duration::from_secs(60));
    let exit = plant.wait(Duration::from_secs(30));
    assert!(exit.success(), "plant_sim: {exit}\n{}", plant.stderr());
    // The plant is gone: from here every control period finds a state older than the last.
    std::thread::sleep(Duration::from_secs(30));
    assert!(
        controller.is_running(),
        "the controller stopped:\n{}",
        controller.stderr()
    );
    assert!(
        controller.interrupt(Duration::from_secs(10)),
        "the controller did not stop on SIGINT"
    );
    let log = controller.stderr();
    let lines = log.lines().count();
    assert!(
        log.contains("stale state"),
        "the controller never noticed the plant was gone:\n{log}"
    );
    assert!(
        lines <= 50,
        "{lines} log lines in 30 s without a plant:\n{}",
        tail(&log, 20)
    );
}

fn tail(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

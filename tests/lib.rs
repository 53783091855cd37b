//! Helpers the end-to-end tests share: where the release binaries are, node commands that
//! keep DDS on loopback, a test peer node and a disturbance pusher. The tests themselves live in `tests/tests/*.rs`; the Python interop
//! checks in `tests/python/`.

use balancebot_msgs::AppliedDisturbance;
use rosnode::{DdsConfig, NodeSetup, RosArgs, RosNode, ServiceFraming, qos, topics};
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

pub mod stalls;

/// The folder of the release binaries the tests start as processes: `BALANCEBOT_BIN_DIR`, else
/// `$CARGO_TARGET_DIR/release`, else the workspace's `target/release`.
pub fn bin_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("BALANCEBOT_BIN_DIR") {
        return PathBuf::from(dir);
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace");
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target"))
        .join("release")
}

/// The path of release binary `name`; panics with the build command when it is missing
/// (`cargo test` does not build other packages' binaries).
pub fn binary(name: &str) -> PathBuf {
    let path = bin_dir().join(name);
    assert!(
        path.exists(),
        "{} missing: run `cargo build --release --workspace --bins` first",
        path.display()
    );
    path
}

/// A command of binary `name` whose DDS stays on loopback, in ROS domain `domain`.
pub fn loopback_command(name: &str, domain: u16) -> Command {
    let mut command = Command::new(binary(name));
    command
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("ROS_DOMAIN_ID", domain.to_string());
    command
}

/// A node process on loopback DDS in its own domain, stdout and stderr in files (read back
/// for assertions and failure messages); killed and reaped when dropped, so no test leaves one
/// behind.
pub struct NodeProcess {
    pub name: String,
    pub child: std::process::Child,
    stdout: PathBuf,
    stderr: PathBuf,
}

impl NodeProcess {
    /// Starts `binary` with `args` in ROS domain `domain`, logs as `dir/<tag>.out|.err`. The
    /// environment's RMW choice and static peers are removed so that only loopback discovery
    /// is in play. The node is SIGKILLed by the kernel when the thread that started it ends.
    pub fn spawn<S: AsRef<std::ffi::OsStr>>(
        binary: &Path,
        tag: &str,
        dir: &Path,
        domain: u16,
        args: &[S],
    ) -> NodeProcess {
        NodeProcess::spawn_with_env(binary, tag, dir, domain, args, &[])
    }

    /// [`NodeProcess::spawn`] with `env` added to the process's environment.
    pub fn spawn_with_env<S: AsRef<std::ffi::OsStr>>(
        binary: &Path,
        tag: &str,
        dir: &Path,
        domain: u16,
        args: &[S],
        env: &[(&str, String)],
    ) -> NodeProcess {
        let stdout = dir.join(format!("{tag}.out"));
        let stderr = dir.join(format!("{tag}.err"));
        let mut command = Command::new(binary);
        // The kernel kills the node when the thread that started it ends: a test or bench
        // killed by a signal (no Drop runs) leaves no node behind.
        // SAFETY: prctl is async-signal-safe, and nothing else runs between fork and exec.
        unsafe {
            command.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = command
            .args(args)
            .envs(env.iter().map(|(k, v)| (*k, v.as_str())))
            .env("ROS_DOMAIN_ID", domain.to_string())
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .env_remove("RMW_IMPLEMENTATION")
            .env_remove("ROS_STATIC_PEERS")
            .stdin(std::process::Stdio::null())
            .stdout(std::fs::File::create(&stdout).expect("stdout log"))
            .stderr(std::fs::File::create(&stderr).expect("stderr log"))
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", binary.display()));
        NodeProcess {
            name: tag.to_string(),
            child,
            stdout,
            stderr,
        }
    }

    pub fn stdout(&self) -> String {
        std::fs::read_to_string(&self.stdout).unwrap_or_default()
    }

    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// Waits until stdout has a line starting with `prefix` and returns when it was seen;
    /// panics if the process exits first or the timeout passes.
    pub fn wait_for_line(
        &mut self,
        prefix: &str,
        timeout: std::time::Duration,
    ) -> std::time::Instant {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if self.stdout().lines().any(|l| l.starts_with(prefix)) {
                return std::time::Instant::now();
            }
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                panic!(
                    "{} exited ({status}) before printing '{prefix}':\n{}",
                    self.name,
                    self.stderr()
                );
            }
            assert!(
                std::time::Instant::now() < deadline,
                "{}: no '{prefix}' within {timeout:?}\nstderr:\n{}",
                self.name,
                self.stderr()
            );
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }

    /// Sends `signal` (a `kill` name: INT, KILL, STOP, CONT, …).
    pub fn signal(&self, signal: &str) {
        let sent = Command::new("kill")
            .args([&format!("-{signal}"), &self.child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(sent.success(), "kill -{signal} {}", self.name);
    }

    pub fn is_running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// SIGINT (as `ros2 launch` stops a node), then up to `grace` for it to exit; true when it
    /// exited 0 in time (otherwise it is killed when dropped).
    pub fn interrupt(&mut self, grace: std::time::Duration) -> bool {
        self.signal("INT");
        let deadline = std::time::Instant::now() + grace;
        while std::time::Instant::now() < deadline {
            if let Ok(Some(status)) = self.child.try_wait() {
                return status.success();
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        eprintln!("{} did not stop within {grace:?}", self.name);
        false
    }

    /// Waits for the process to exit; panics (with its stderr) after `timeout`.
    pub fn wait(&mut self, timeout: std::time::Duration) -> std::process::ExitStatus {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                return status;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "{} did not exit within {timeout:?}\nstderr:\n{}",
                self.name,
                self.stderr()
            );
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }
}

impl Drop for NodeProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A ROS node of the test itself on `domain`, discovery on loopback only.
pub fn peer(name: &str, domain: u16) -> RosNode {
    let setup = NodeSetup {
        name: name.to_string(),
        namespace: "/".to_string(),
        dds: DdsConfig::localhost(domain),
        service_framing: ServiceFraming::Enhanced,
        parameters: params::ParameterSet::new(),
    };
    RosNode::new(setup, &RosArgs::default()).expect("test peer node")
}

/// A body force on `disturbance`, every 5 ms from [`Pusher::start`] on, as a realtime
/// disturbance node publishes it: `force_n(t)` at `t` s after the start, until it says `None`
/// or the pusher is dropped.
pub struct Pusher {
    go: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Pusher {
    /// Creates the peer `name` now (discovery runs while the nodes start), idle.
    pub fn new(
        domain: u16,
        name: &str,
        profile: &str,
        force_n: impl Fn(f64) -> Option<f64> + Send + 'static,
    ) -> Pusher {
        let go = Arc::new(AtomicBool::new(false));
        let stop = Arc::new(AtomicBool::new(false));
        let (go_t, stop_t) = (Arc::clone(&go), Arc::clone(&stop));
        let (name, profile) = (name.to_string(), profile.to_string());
        let thread = std::thread::spawn(move || {
            let mut node = peer(&name, domain);
            let publisher = node
                .publisher::<AppliedDisturbance>(topics::DISTURBANCE, qos::reliable())
                .unwrap();
            let mut started = None;
            while !stop_t.load(Ordering::Relaxed) {
                if go_t.load(Ordering::Relaxed) {
                    let t_s = started
                        .get_or_insert_with(Instant::now)
                        .elapsed()
                        .as_secs_f64();
                    let Some(force) = force_n(t_s) else { break };
                    let _ = publisher.publish(AppliedDisturbance {
                        profile: profile.clone(),
                        injection: "body-force".into(),
                        value: force,
                        body_force: force,
                        ..AppliedDisturbance::default()
                    });
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        });
        Pusher {
            go,
            stop,
            thread: Some(thread),
        }
    }

    pub fn start(&self) {
        self.go.store(true, Ordering::Relaxed);
    }
}

impl Drop for Pusher {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

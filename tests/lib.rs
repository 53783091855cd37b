//! Helpers the end-to-end tests share: where the release binaries are, and node commands that
//! keep DDS on loopback. The tests themselves live in `tests/tests/*.rs`; the Python interop
//! checks in `tests/python/`.

use std::path::{Path, PathBuf};
use std::process::Command;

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
    /// is in play.
    pub fn spawn<S: AsRef<std::ffi::OsStr>>(
        binary: &Path,
        tag: &str,
        dir: &Path,
        domain: u16,
        args: &[S],
    ) -> NodeProcess {
        let stdout = dir.join(format!("{tag}.out"));
        let stderr = dir.join(format!("{tag}.err"));
        let child = Command::new(binary)
            .args(args)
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

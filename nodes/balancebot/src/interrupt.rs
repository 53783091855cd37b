//! The launcher's side of stopping: SIGINT, SIGTERM and SIGHUP stop a run (every node is asked
//! to stop as on SIGINT, the recorder last, so the bag is finished), and a node never outlives
//! the launcher that started it, even one killed with SIGKILL.
//!
//! - [`install`] turns the three signals into a flag that the launcher's waits poll
//!   ([`received`]), instead of their default action, which would end the launcher and leave
//!   its nodes running (and writing) with no parent.
//! - [`die_with_parent`] is applied to every node process the launcher starts: Linux's
//!   `PR_SET_PDEATHSIG` sends the node SIGTERM when the launcher's thread that started it ends
//!   for any reason, SIGKILL included. The nodes treat SIGTERM as SIGINT.

use std::os::unix::process::CommandExt as _;
use std::process::Command;
use std::sync::Arc;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

static RECEIVED: OnceLock<Arc<AtomicUsize>> = OnceLock::new();

/// Makes SIGINT, SIGTERM and SIGHUP set the flag [`received`] reads (idempotent).
pub fn install() -> std::io::Result<()> {
    if RECEIVED.get().is_some() {
        return Ok(());
    }
    let flag = Arc::new(AtomicUsize::new(0));
    for signal in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        signal_hook::flag::register_usize(signal, Arc::clone(&flag), signal as usize)?;
    }
    let _ = RECEIVED.set(flag);
    Ok(())
}

/// The last stop signal received since [`install`], if any.
pub fn received() -> Option<i32> {
    let signal = RECEIVED.get()?.load(Ordering::Relaxed);
    (signal != 0).then_some(signal as i32)
}

/// `SIGTERM`, `SIGINT`, … for messages.
pub fn name(signal: i32) -> String {
    match signal {
        signal_hook::consts::SIGINT => "SIGINT".into(),
        signal_hook::consts::SIGTERM => "SIGTERM".into(),
        signal_hook::consts::SIGHUP => "SIGHUP".into(),
        other => format!("signal {other}"),
    }
}

/// The error of a run stopped by a signal; `main` exits with 128 + the signal's number.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Interrupted(pub i32);

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "stopped by {}", name(self.0))
    }
}

/// `Err` once a stop signal has arrived.
pub fn check() -> Result<(), Interrupted> {
    match received() {
        Some(signal) => Err(Interrupted(signal)),
        None => Ok(()),
    }
}

/// Has the kernel send the child SIGTERM when this thread (the launcher) dies. Spawn nodes
/// only from a thread that lives as long as the run: the signal follows the spawning thread.
pub fn die_with_parent(command: &mut Command) {
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: the closure runs in the forked child before exec and only calls prctl, getppid
    // and raise, which are async-signal-safe.
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // the launcher may have died between fork and prctl: then nobody sends the signal
            if libc::getppid() != parent {
                libc::raise(libc::SIGTERM);
            }
            Ok(())
        });
    }
}

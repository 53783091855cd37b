//! SIGINT, SIGTERM and SIGHUP as a flag a node's loop polls, so it can stop cleanly (flush,
//! write, exit 0). SIGHUP is there because a closed terminal sends it to every process of the
//! session, and its default action would end a recorder without finishing its bag; SIGTERM is
//! also what the launcher asks the kernel to send a node when the launcher dies
//! (`PR_SET_PDEATHSIG`).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set once SIGINT, SIGTERM or SIGHUP arrives.
#[derive(Clone, Debug)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Installs the SIGINT/SIGTERM/SIGHUP handlers and returns the flag they set.
pub fn stop_flag() -> std::io::Result<StopFlag> {
    let flag = Arc::new(AtomicBool::new(false));
    for signal in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        signal_hook::flag::register(signal, Arc::clone(&flag))?;
    }
    Ok(StopFlag(flag))
}

//! `balancebot replay`: plays a bag back onto DDS through the `bag_play` node binary, so this
//! crate stays free of DDS (as the launcher starts the other nodes).

use std::path::PathBuf;
use std::process::Command;

/// What `balancebot replay` was asked to do.
#[derive(Clone, Debug)]
pub struct ReplayOptions {
    pub bag: PathBuf,
    pub rate: f64,
    pub start_offset_s: f64,
    pub repeat: bool,
    pub topics: Vec<String>,
    pub clock: bool,
    pub wait_for_subscribers_s: f64,
    /// Ignore the recorded timing; send each `state` once the previous one has been answered
    /// on `voltage_command`, as plant_sim's lockstep does.
    pub lockstep: bool,
    /// Directory holding `bag_play` (default: beside this executable).
    pub bin_dir: PathBuf,
}

impl ReplayOptions {
    /// `bag_play`'s arguments.
    pub fn arguments(&self) -> Vec<String> {
        let mut args = vec![
            self.bag.display().to_string(),
            "--rate".into(),
            self.rate.to_string(),
            "--start-offset".into(),
            self.start_offset_s.to_string(),
            "--wait-for-subscribers-s".into(),
            self.wait_for_subscribers_s.to_string(),
        ];
        if self.repeat {
            args.push("--loop".into());
        }
        if self.clock {
            args.push("--clock".into());
        }
        if self.lockstep {
            args.push("--lockstep".into());
        }
        if !self.topics.is_empty() {
            args.push("--topics".into());
            args.extend(self.topics.iter().cloned());
        }
        args
    }
}

/// Runs `bag_play` in the foreground (Ctrl-C reaches it too, as it shares the terminal's
/// process group) and reports how it ended.
pub fn replay(options: &ReplayOptions) -> Result<(), String> {
    if !(options.rate.is_finite() && options.rate > 0.0) {
        return Err(format!("--rate {}: must be positive", options.rate));
    }
    let binary = options.bin_dir.join("bag_play");
    if !binary.exists() {
        return Err(format!(
            "{} not found (build it: cargo build --release -p recorder_node)",
            binary.display()
        ));
    }
    let mut command = Command::new(&binary);
    command.args(options.arguments());
    if std::env::var_os("ROS_AUTOMATIC_DISCOVERY_RANGE").is_none() {
        command.env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST");
    }
    crate::interrupt::die_with_parent(&mut command);
    let status = command
        .status()
        .map_err(|e| format!("starting {}: {e}", binary.display()))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("bag_play ended with {status}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arguments_carry_every_option() {
        let options = ReplayOptions {
            bag: PathBuf::from("bags/x"),
            rate: 2.0,
            start_offset_s: 0.5,
            repeat: true,
            topics: vec!["/state".into()],
            clock: true,
            wait_for_subscribers_s: 0.0,
            lockstep: true,
            bin_dir: PathBuf::from("."),
        };
        let args = options.arguments();
        assert_eq!(args[0], "bags/x");
        for flag in [
            "--loop",
            "--clock",
            "--lockstep",
            "--topics",
            "/state",
            "2",
            "0.5",
        ] {
            assert!(args.iter().any(|a| a == flag), "{flag} missing in {args:?}");
        }
    }
}

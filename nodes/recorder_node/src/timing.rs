//! Time in recording and playback: which clock stamps a received message, and when a
//! recorded message is due again.

use std::time::Duration;

/// How the recorder stamps `log_time`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogClock {
    /// The newest `/clock` received (0 before the first one).
    Sim,
    /// The receive time, wall clock.
    Wall,
    /// Wall time until a `/clock` arrives, sim time from then on.
    Auto,
}

/// Follows `/clock` and gives each received message its log time.
#[derive(Clone, Debug)]
pub struct LogTimer {
    mode: LogClock,
    newest_clock_ns: Option<i64>,
}

impl LogTimer {
    pub fn new(mode: LogClock) -> LogTimer {
        LogTimer {
            mode,
            newest_clock_ns: None,
        }
    }

    /// Notes a `/clock` sample (the newest wins, even when it goes back: a restarted sim).
    pub fn clock(&mut self, clock_ns: i64) {
        self.newest_clock_ns = Some(clock_ns);
    }

    /// Log time of a message received at wall time `received_ns`.
    pub fn log_time(&self, received_ns: i64) -> u64 {
        let ns = match (self.mode, self.newest_clock_ns) {
            (LogClock::Sim, clock) => clock.unwrap_or(0),
            (LogClock::Auto, Some(clock)) => clock,
            (LogClock::Wall, _) | (LogClock::Auto, None) => received_ns,
        };
        u64::try_from(ns).unwrap_or(0)
    }
}

/// When a message recorded at `log_time_ns` is due, measured from the start of playback:
/// `(log_time - first - start_offset) / rate`; `None` if it lies before the start offset.
pub fn due_after(
    log_time_ns: u64,
    first_ns: u64,
    start_offset: Duration,
    rate: f64,
) -> Option<Duration> {
    let since_first = log_time_ns.saturating_sub(first_ns) as f64 * 1e-9;
    let since_start = since_first - start_offset.as_secs_f64();
    if since_start < -1e-12 {
        return None;
    }
    Some(Duration::from_secs_f64((since_start.max(0.0)) / rate))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_time_follows_the_newest_clock_under_sim_time() {
        let mut sim = LogTimer::new(LogClock::Sim);
        assert_eq!(sim.log_time(5_000), 0);
        sim.clock(10);
        assert_eq!(sim.log_time(5_000), 10);
        let wall = LogTimer::new(LogClock::Wall);
        assert_eq!(wall.log_time(5_000), 5_000);
        let mut auto = LogTimer::new(LogClock::Auto);
        assert_eq!(auto.log_time(5_000), 5_000);
        auto.clock(7);
        assert_eq!(auto.log_time(5_000), 7);
    }

    #[test]
    fn playback_schedule_scales_and_offsets() {
        let at = |t, offset: f64, rate| due_after(t, 1_000, Duration::from_secs_f64(offset), rate);
        assert_eq!(at(1_000, 0.0, 1.0), Some(Duration::ZERO));
        assert_eq!(at(2_000_001_000, 0.0, 2.0), Some(Duration::from_secs(1)));
        assert_eq!(at(1_000_001_000, 1.5, 1.0), None);
        assert_eq!(
            at(2_000_001_000, 1.5, 1.0),
            Some(Duration::from_millis(500))
        );
    }
}

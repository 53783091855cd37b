//! Log throttling, as ROS's `RCLCPP_WARN_THROTTLE`: a message that repeats is written once, then
//! at most once per period, with the number of repeats it stood for.
//!
//! "Repeats" means the same *shape*: the text with every number replaced by `#`, so that
//! `stale state: newest is 3.2 ms old` and `… 4.1 ms old` are one message. A node's loop that
//! hits the same condition every period (a dead plant, a full send window, a NaN state) thus
//! writes a line a period at most once per [`DEFAULT_PERIOD`], however long it lasts: the
//! launcher's log of a controller left alone for 23 minutes held 1,074,045 such lines before
//! this existed.

use std::collections::HashMap;
use std::time::{Duration, Instant};

/// How often one shape of message may be written.
pub const DEFAULT_PERIOD: Duration = Duration::from_secs(2);

/// How many shapes are remembered; beyond that the stalest is forgotten (a forgotten shape is
/// written again when it next comes, so forgetting never hides a message).
const MAX_SHAPES: usize = 256;

/// The text with every run of digits (with its decimal point and sign) replaced by `#`.
pub fn shape(message: &str) -> String {
    let mut out = String::with_capacity(message.len());
    let mut in_number = false;
    for c in message.chars() {
        let numeric = c.is_ascii_digit() || (in_number && (c == '.' || c == 'e'));
        if numeric {
            if !in_number {
                // a sign right before the number belongs to it
                if out.ends_with('-') || out.ends_with('+') {
                    out.pop();
                }
                out.push('#');
            }
            in_number = true;
        } else {
            in_number = false;
            out.push(c);
        }
    }
    out
}

#[derive(Clone, Copy, Debug)]
struct Seen {
    last_written: Instant,
    suppressed: u64,
}

/// Decides, message by message, what gets written.
#[derive(Debug)]
pub struct LogThrottle {
    period: Duration,
    seen: HashMap<String, Seen>,
}

impl Default for LogThrottle {
    fn default() -> Self {
        Self::new(DEFAULT_PERIOD)
    }
}

impl LogThrottle {
    pub fn new(period: Duration) -> Self {
        Self {
            period,
            seen: HashMap::new(),
        }
    }

    /// The line to write for `message` at `now`, or `None` while its shape is throttled. A line
    /// written after suppressed repeats says how many there were.
    pub fn admit(&mut self, message: &str, now: Instant) -> Option<String> {
        let key = shape(message);
        if let Some(seen) = self.seen.get_mut(&key) {
            if now.saturating_duration_since(seen.last_written) < self.period {
                seen.suppressed += 1;
                return None;
            }
            let suppressed = std::mem::take(&mut seen.suppressed);
            seen.last_written = now;
            return Some(if suppressed == 0 {
                message.to_string()
            } else {
                format!(
                    "{message} (repeated {suppressed} times in the last {:.0} s, not shown)",
                    self.period.as_secs_f64().max(1.0)
                )
            });
        }
        if self.seen.len() >= MAX_SHAPES
            && let Some(stalest) = self
                .seen
                .iter()
                .min_by_key(|(_, s)| s.last_written)
                .map(|(k, _)| k.clone())
        {
            self.seen.remove(&stalest);
        }
        self.seen.insert(
            key,
            Seen {
                last_written: now,
                suppressed: 0,
            },
        );
        Some(message.to_string())
    }

    /// Repeats not yet written (for a node's summary at exit).
    pub fn pending(&self) -> u64 {
        self.seen.values().map(|s| s.suppressed).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_do_not_make_a_new_message() {
        assert_eq!(
            shape("stale state: newest is 3.25 ms old (limit 20 periods = 20.0 ms)"),
            shape("stale state: newest is 104.5 ms old (limit 20 periods = 20.0 ms)")
        );
        assert_eq!(shape("tilt -0.81 rad"), "tilt # rad");
        assert_ne!(shape("fallen"), shape("stale state"));
    }

    #[test]
    fn a_message_every_millisecond_is_written_once_per_period_with_its_count() {
        let mut throttle = LogThrottle::new(Duration::from_secs(2));
        let start = Instant::now();
        let mut written = Vec::new();
        for k in 0..30_000u64 {
            let now = start + Duration::from_millis(k);
            if let Some(line) = throttle.admit(&format!("stale state: {k} ms old"), now) {
                written.push(line);
            }
        }
        assert_eq!(written.len(), 15, "{written:?}");
        assert_eq!(written[0], "stale state: 0 ms old");
        assert!(
            written[1].ends_with("(repeated 1999 times in the last 2 s, not shown)"),
            "{}",
            written[1]
        );
        assert_eq!(throttle.pending(), 1999);
    }

    #[test]
    fn different_messages_are_not_throttled_by_each_other() {
        let mut throttle = LogThrottle::default();
        let now = Instant::now();
        assert!(throttle.admit("armed", now).is_some());
        assert!(throttle.admit("disarmed: motors at 0 V", now).is_some());
        assert!(throttle.admit("armed", now).is_none());
    }

    #[test]
    fn the_remembered_shapes_are_bounded() {
        let mut throttle = LogThrottle::default();
        let now = Instant::now();
        for k in 0..1000 {
            let text = format!("message {}", "x".repeat(k % 300));
            throttle.admit(&text, now + Duration::from_nanos(k as u64));
        }
        assert!(throttle.seen.len() <= MAX_SHAPES);
    }
}

//! Rectangular pulses: one pulse, or a train of `count` pulses repeating every `period_s`.

use crate::{Profile, TIME_TOLERANCE_S, reached};

/// `amplitude` on `[start_s, start_s + duration_s)`, zero elsewhere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pulse {
    pub amplitude: f64,
    pub start_s: f64,
    pub duration_s: f64,
}

impl Profile for Pulse {
    fn value(&self, t_s: f64) -> f64 {
        let on = reached(t_s, self.start_s) && !reached(t_s, self.start_s + self.duration_s);
        if on { self.amplitude } else { 0.0 }
    }
}

/// `count` pulses of `width_s`, the `k`-th on `[start_s + k·period_s, start_s + k·period_s + width_s)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PulseTrain {
    pub amplitude: f64,
    pub start_s: f64,
    pub width_s: f64,
    pub period_s: f64,
    pub count: u32,
}

impl Profile for PulseTrain {
    fn value(&self, t_s: f64) -> f64 {
        if !reached(t_s, self.start_s) || self.period_s <= 0.0 {
            return 0.0;
        }
        // the tolerance keeps a sample an ulp before a period boundary in the next period
        let index = ((t_s - self.start_s + TIME_TOLERANCE_S) / self.period_s).floor();
        if index >= f64::from(self.count) {
            return 0.0;
        }
        let pulse_start_s = self.start_s + index * self.period_s;
        if reached(t_s, pulse_start_s + self.width_s) {
            0.0
        } else {
            self.amplitude
        }
    }
}

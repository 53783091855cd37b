//! A ramp: zero before `start_s`, rising at `slope_per_s` until `end_s` (if any), then held or released.

use crate::{Profile, reached};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ramp {
    /// Rate of rise, in the injection's unit per second.
    pub slope_per_s: f64,
    pub start_s: f64,
    /// Where the ramp stops rising; `None` rises for ever.
    pub end_s: Option<f64>,
    /// After `end_s`: keep the value reached (`true`) or drop back to zero (`false`).
    pub hold: bool,
}

impl Profile for Ramp {
    fn value(&self, t_s: f64) -> f64 {
        if !reached(t_s, self.start_s) {
            return 0.0;
        }
        match self.end_s {
            Some(end_s) if reached(t_s, end_s) => {
                if self.hold {
                    self.slope_per_s * (end_s - self.start_s)
                } else {
                    0.0
                }
            }
            // max(0): a sample within the tolerance before start must not give a tiny negative value
            _ => self.slope_per_s * (t_s - self.start_s).max(0.0),
        }
    }
}

//! A step: zero before `start_s`, `amplitude` from then on.

use crate::{Profile, reached};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    pub amplitude: f64,
    pub start_s: f64,
}

impl Profile for Step {
    fn value(&self, t_s: f64) -> f64 {
        if reached(t_s, self.start_s) {
            self.amplitude
        } else {
            0.0
        }
    }
}

//! Seeded random pushes: rectangular pulses at random times with random amplitudes, reproducible from a seed.
//!
//! Push starts form a renewal process: the first push starts `gap₀` after `start_s`, push `k + 1`
//! starts `width_s + gapₖ₊₁` after push `k`, with every gap exponentially distributed with mean
//! `mean_interval_s − width_s`. Pushes therefore never overlap and their starts are, on average,
//! `mean_interval_s` apart. Each push's amplitude is uniform in `[amplitude_min, amplitude_max]`,
//! negated with probability ½ when `random_sign` is set. No push starts at or after `end_s`.
//!
//! The numbers come from PCG64-MCG (`rand_pcg::Pcg64Mcg`, seeded by `seed_from_u64`), three draws
//! per push (gap, amplitude, sign — the sign draw is made even when unused, so that the times
//! and magnitudes do not depend on `random_sign`). Draws become uniforms on `[0, 1)` from their
//! top 53 bits and gaps use `libm`'s pure-Rust `log`, so the schedule is bit-identical on every
//! platform.

use crate::{Profile, reached};
use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// The most pushes one schedule may hold (it is generated up front).
pub const MAX_PUSHES: usize = 1_000_000;

/// One generated push.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Push {
    pub start_s: f64,
    pub width_s: f64,
    pub amplitude: f64,
}

/// The settings a push schedule is generated from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RandomPushSettings {
    pub seed: u64,
    pub start_s: f64,
    pub end_s: f64,
    pub mean_interval_s: f64,
    pub width_s: f64,
    pub amplitude_min: f64,
    pub amplitude_max: f64,
    pub random_sign: bool,
}

/// A push schedule generated once from its settings; `value` looks pushes up by time.
#[derive(Clone, Debug, PartialEq)]
pub struct RandomPushes {
    settings: RandomPushSettings,
    pushes: Vec<Push>,
}

impl RandomPushes {
    /// Generates the schedule. Settings that would not advance time (width ≤ 0, mean interval not
    /// above the width, non-finite values) give an empty schedule; [`crate::DisturbanceConfig`]
    /// rejects them before this point.
    pub fn new(settings: RandomPushSettings) -> RandomPushes {
        let s = settings;
        let mean_gap_s = s.mean_interval_s - s.width_s;
        let usable = [
            s.start_s,
            s.end_s,
            s.mean_interval_s,
            s.width_s,
            s.amplitude_min,
            s.amplitude_max,
        ]
        .iter()
        .all(|v| v.is_finite())
            && s.width_s > 0.0
            && mean_gap_s > 0.0;
        let mut pushes = Vec::new();
        if usable {
            let mut rng = Pcg64Mcg::seed_from_u64(s.seed);
            let mut next_start_s = s.start_s;
            while pushes.len() < MAX_PUSHES {
                let gap_s = -mean_gap_s * libm::log(1.0 - unit_interval(&mut rng));
                let magnitude =
                    s.amplitude_min + unit_interval(&mut rng) * (s.amplitude_max - s.amplitude_min);
                let flip = unit_interval(&mut rng) < 0.5;
                let start_s = next_start_s + gap_s;
                if reached(start_s, s.end_s) {
                    break;
                }
                let amplitude = if s.random_sign && flip {
                    -magnitude
                } else {
                    magnitude
                };
                pushes.push(Push {
                    start_s,
                    width_s: s.width_s,
                    amplitude,
                });
                next_start_s = start_s + s.width_s;
            }
        }
        RandomPushes { settings, pushes }
    }

    pub fn settings(&self) -> &RandomPushSettings {
        &self.settings
    }

    /// The generated pushes, in time order.
    pub fn pushes(&self) -> &[Push] {
        &self.pushes
    }
}

impl Profile for RandomPushes {
    fn value(&self, t_s: f64) -> f64 {
        let started = self.pushes.partition_point(|p| reached(t_s, p.start_s));
        match started.checked_sub(1).map(|i| self.pushes[i]) {
            Some(p) if !reached(t_s, p.start_s + p.width_s) => p.amplitude,
            _ => 0.0,
        }
    }
}

/// A uniform draw on `[0, 1)` from the top 53 bits, independent of any distribution library.
fn unit_interval(rng: &mut Pcg64Mcg) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

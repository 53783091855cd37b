//! Disturbance profiles (pulse, step, ramp, pulse train, seeded random pushes) and where they enter the loop.
//!
//! A disturbance is a [`Profile`] — a pure function of time, `value(t_s)` — applied at an
//! [`Injection`] point. [`DisturbanceConfig`] holds the disturbance node's ROS 2 parameters and
//! builds a [`Disturbance`], whose [`Disturbance::at`] gives the [`Injected`] additions for one
//! instant. Nothing here does I/O or keeps state, so a lockstep runner and the ROS node produce
//! the same samples.
//!
//! # Sampling convention
//! Pulses are "on" on half-open intervals `[start, start + width)`. A runner that samples at
//! `t = k·dt` with `dt` dividing both `start` and `width` therefore sees exactly `width / dt`
//! nonzero samples. Sample times computed as `k as f64 * dt` (or by accumulating `dt`) land
//! an ulp or so off the exact boundary, so every boundary is shifted down by
//! [`TIME_TOLERANCE_S`]: a sample within a nanosecond below an edge counts as past it.
//!
//! # The paper's impulse ("an amplitude of 1 cm for 0.2 s", Fig. 10)
//! The paper says its input is an "impulse wave … of 1 cm for 0.2 s", standing for "the robot's
//! movement when passing a rough surface or the user applied dynamic load", without saying where
//! it enters the Simulink diagram. We reproduce it as a **body-force pulse of 0.2 s** whose
//! amplitude is the push that would move the robot's translational mass `α` by `d = 1 cm` in
//! `T = 0.2 s` if nothing resisted it: `d = ½·(F/α)·T²`, so
//! `F = 2·d·α / T² = 2 · 0.01 m · 2.1 kg / (0.2 s)² = 1.05 N`, with
//! `α = 2·Mw + 2·Iw/r² + Mp = 2.1 kg` from Table 1 ([`DisturbanceConfig::paper_impulse`]).
//!
//! Why a force and not the alternatives:
//! - the paper describes a physical event (a bump, a user's push): an external force on the
//!   body is that event, and it keeps "1 cm" as a length through the conversion above;
//! - a 1 cm pulse on the *position reference* would leave the paper's PD — which feeds back the
//!   tilt alone — completely unmoved, yet Tables 4–5 report a PD response in both `x` and `θ`;
//! - a pulse of "1" on the voltage is not in centimetres at all, and `docs/model.md` shows it
//!   does not reproduce the tables either.
//!
//! The other injection points stay available (`injection:` parameter) so that each reading can
//! be run and compared; none of them reproduces Tables 4–5 exactly (see `docs/model.md`).

mod config;
mod injection;
mod pulse;
mod ramp;
pub mod random;
mod step;

pub use config::{
    AnyProfile, Disturbance, DisturbanceConfig, PAPER_IMPULSE_DISPLACEMENT_M,
    PAPER_IMPULSE_DURATION_S, PAPER_IMPULSE_START_S, ProfileKind, max_magnitude,
};
pub use injection::{Injected, Injection};
pub use pulse::{Pulse, PulseTrain};
pub use ramp::Ramp;
pub use random::{MAX_PUSHES, Push, RandomPushSettings, RandomPushes};
pub use step::Step;

/// How far below an interval edge a sample time may lie and still count as at the edge.
pub const TIME_TOLERANCE_S: f64 = 1e-9;

/// A disturbance signal: a pure function of simulated time, in the unit of its injection point.
pub trait Profile {
    /// The disturbance at time `t_s` (seconds of simulated time).
    fn value(&self, t_s: f64) -> f64;
}

/// True when `t_s` has reached `edge_s`, allowing for rounding in computed sample times.
pub(crate) fn reached(t_s: f64, edge_s: f64) -> bool {
    t_s >= edge_s - TIME_TOLERANCE_S
}

//! Classic fixed-step fourth-order Runge–Kutta for any [`Plant`], input held over the step.
//!
//! The input is a zero-order hold: the same [`PlantInput`] is used at all four stages, which is
//! what a digital controller updating once per period does to the motor. Nothing allocates.

use crate::{Plant, PlantInput};
use nalgebra::Vector4;

/// One RK4 step of length `step_s` from `state`.
#[inline]
pub fn rk4_step<P: Plant + ?Sized>(
    plant: &P,
    state: &Vector4<f64>,
    input: &PlantInput,
    step_s: f64,
) -> Vector4<f64> {
    let half = 0.5 * step_s;
    let k1 = plant.derivative(state, input);
    let k2 = plant.derivative(&(state + k1 * half), input);
    let k3 = plant.derivative(&(state + k2 * half), input);
    let k4 = plant.derivative(&(state + k3 * step_s), input);
    state + (k1 + (k2 + k3) * 2.0 + k4) * (step_s / 6.0)
}

/// `steps` RK4 steps of `step_s` each from `state`, input held throughout.
#[inline]
pub fn rk4_integrate<P: Plant + ?Sized>(
    plant: &P,
    state: &Vector4<f64>,
    input: &PlantInput,
    step_s: f64,
    steps: usize,
) -> Vector4<f64> {
    let mut s = *state;
    for _ in 0..steps {
        s = rk4_step(plant, &s, input, step_s);
    }
    s
}

//! Numerical linearization of any plant at an operating point, and the analysis of the result.

use nalgebra::{Matrix4, Vector4};

/// A continuous-time linear model `ṡ = A·s + B·V` in the project's sign convention.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearModel {
    pub a: Matrix4<f64>,
    pub b: Vector4<f64>,
}

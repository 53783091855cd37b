//! Pole placement: the state feedback `V = −K·x` whose closed loop on the design model has the
//! poles you ask for (Ackermann's formula), clipped to the voltage limit.

use controller::registry::{BuildContext, ControllerSpec, Kind};
use controller::{ControlOutput, Controller, saturate};
use nalgebra::{Matrix4, RowVector4};
use params::{ParamError, Validate};
use plant_sim::State;
use serde::Deserialize;

/// The section `controller.pole-placement` of a parameter file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolePlacementConfig {
    /// The four closed-loop poles, real and negative, rad/s.
    pub poles: [f64; 4],
}

impl Validate for PolePlacementConfig {
    fn validate(&self) -> Result<(), ParamError> {
        for (i, p) in self.poles.iter().enumerate() {
            if !(p.is_finite() && *p < 0.0) {
                return Err(ParamError::new(
                    format!("poles[{i}]"),
                    format!("must be a negative real number, rad/s (got {p})"),
                ));
            }
        }
        Ok(())
    }
}

/// The controller: a gain, designed once.
pub struct PolePlacement {
    gain: RowVector4<f64>,
    voltage_limit_v: f64,
}

impl Controller for PolePlacement {
    fn name(&self) -> &'static str {
        PolePlacementConfig::NAME
    }

    fn update(&mut self, state: &State, _period_s: f64) -> ControlOutput {
        let x = nalgebra::Vector4::new(
            state.position_m,
            state.velocity_m_s,
            state.tilt_rad,
            state.tilt_rate_rad_s,
        );
        saturate(-(self.gain * x)[0], self.voltage_limit_v)
    }

    fn reset(&mut self) {}
}

impl ControllerSpec for PolePlacementConfig {
    const NAME: &'static str = "pole-placement";
    const TITLE: &'static str = "PP";
    const SUMMARY: &'static str =
        "state feedback placing the closed-loop poles (Ackermann's formula)";
    const DEFAULTS: &'static str = "{poles: [-20.0, -15.0, -3.0, -2.5]}";

    fn build(&self, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>, ParamError> {
        self.validate()?;
        let (a, b) = (ctx.model.a, ctx.model.b);
        // Ackermann: K = [0 0 0 1] · C⁻¹ · φ(A), C = [B AB A²B A³B], φ(s) = Π (s − pᵢ)
        let controllability = Matrix4::from_columns(&[b, a * b, a * a * b, a * a * a * b]);
        let inverse = controllability
            .try_inverse()
            .ok_or_else(|| ParamError::new("poles", "the design model is not controllable"))?;
        let mut phi = Matrix4::identity();
        for p in self.poles {
            phi *= a - Matrix4::identity() * p;
        }
        let gain = RowVector4::new(0.0, 0.0, 0.0, 1.0) * inverse * phi;
        Ok(Box::new(PolePlacement {
            gain,
            voltage_limit_v: ctx.voltage_limit_v,
        }))
    }
}

/// The registry entry: hand it to `main_with` / `run_with`.
pub static POLE_PLACEMENT: Kind<PolePlacementConfig> = Kind::new();

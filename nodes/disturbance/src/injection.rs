//! Where a disturbance enters the loop, and the additions it makes there.

use plant_sim::PlantInput;
use serde::{Deserialize, Serialize};

/// The injection point of a disturbance; the profile's value is in this point's unit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Injection {
    /// Horizontal force on the body's centre of mass, N, positive forward.
    #[default]
    BodyForce,
    /// External torque on the body about the axle, N·m, positive tips the body forward.
    PitchTorque,
    /// Added to the controller's motor command, V.
    Voltage,
    /// Added to the position reference the controller regulates to, m.
    PositionOffset,
}

impl Injection {
    /// The unit of values injected here.
    pub fn unit(self) -> &'static str {
        match self {
            Injection::BodyForce => "N",
            Injection::PitchTorque => "N·m",
            Injection::Voltage => "V",
            Injection::PositionOffset => "m",
        }
    }

    /// The additions that `value` makes at this point.
    pub fn inject(self, value: f64) -> Injected {
        let mut injected = Injected::default();
        match self {
            Injection::BodyForce => injected.input.body_force_n = value,
            Injection::PitchTorque => injected.input.pitch_torque_n_m = value,
            Injection::Voltage => injected.input.voltage_v = value,
            Injection::PositionOffset => injected.position_reference_offset_m = value,
        }
        injected
    }
}

/// What a disturbance adds at one instant: to the plant's input, and to the position reference.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Injected {
    /// Added component-wise to the input the controller produced (voltage, force, torque).
    pub input: PlantInput,
    /// Added to the position reference the controller regulates to, m.
    pub position_reference_offset_m: f64,
}

impl Injected {
    /// `input` with these additions applied.
    pub fn applied_to(&self, input: PlantInput) -> PlantInput {
        PlantInput {
            voltage_v: input.voltage_v + self.input.voltage_v,
            body_force_n: input.body_force_n + self.input.body_force_n,
            pitch_torque_n_m: input.pitch_torque_n_m + self.input.pitch_torque_n_m,
        }
    }
}

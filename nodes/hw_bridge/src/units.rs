//! Raw sensor units to SI: IMU full-scale ranges, encoder counts to metres, device-clock unwrapping.
//!
//! The MPU-6050 and the ICM-20948 share the same four accelerometer and gyroscope full-scale
//! ranges and sensitivities (datasheet tables "Accelerometer/Gyroscope Specifications"), so one
//! pair of enums covers both. Conversions use standard gravity for "1 g" because that is what the
//! sensor's sensitivity is specified against; the physics elsewhere may use another `g`.

use serde::{Deserialize, Serialize};

/// Standard gravity, m/s²: the "g" of the accelerometer sensitivity.
pub const STANDARD_GRAVITY_M_S2: f64 = 9.806_65;

/// Accelerometer full-scale range; its code is the `imu_config` low nibble of the protocol.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum AccelRange {
    /// ±2 g, 16384 LSB/g.
    G2,
    /// ±4 g, 8192 LSB/g (the default: a balancing robot rarely exceeds 2 g, but bumps do).
    #[default]
    G4,
    /// ±8 g, 4096 LSB/g.
    G8,
    /// ±16 g, 2048 LSB/g.
    G16,
}

impl AccelRange {
    pub fn lsb_per_g(self) -> f64 {
        match self {
            AccelRange::G2 => 16384.0,
            AccelRange::G4 => 8192.0,
            AccelRange::G8 => 4096.0,
            AccelRange::G16 => 2048.0,
        }
    }

    /// m/s² per LSB.
    pub fn m_s2_per_lsb(self) -> f64 {
        STANDARD_GRAVITY_M_S2 / self.lsb_per_g()
    }

    /// The protocol's code (0–3), also the sensor's `ACCEL_FS_SEL` register value.
    pub fn code(self) -> u8 {
        match self {
            AccelRange::G2 => 0,
            AccelRange::G4 => 1,
            AccelRange::G8 => 2,
            AccelRange::G16 => 3,
        }
    }

    pub fn from_code(code: u8) -> Option<AccelRange> {
        match code {
            0 => Some(AccelRange::G2),
            1 => Some(AccelRange::G4),
            2 => Some(AccelRange::G8),
            3 => Some(AccelRange::G16),
            _ => None,
        }
    }
}

/// Gyroscope full-scale range; its code is the `imu_config` high nibble of the protocol.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GyroRange {
    /// ±250 °/s, 131 LSB/(°/s).
    Dps250,
    /// ±500 °/s, 65.5 LSB/(°/s).
    Dps500,
    /// ±1000 °/s, 32.8 LSB/(°/s) (the default: a fall from the tilt cutoff reaches ~5 rad/s,
    /// ±500 °/s = 8.7 rad/s would leave little margin for bumps).
    #[default]
    Dps1000,
    /// ±2000 °/s, 16.4 LSB/(°/s).
    Dps2000,
}

impl GyroRange {
    pub fn lsb_per_dps(self) -> f64 {
        match self {
            GyroRange::Dps250 => 131.0,
            GyroRange::Dps500 => 65.5,
            GyroRange::Dps1000 => 32.8,
            GyroRange::Dps2000 => 16.4,
        }
    }

    /// rad/s per LSB.
    pub fn rad_s_per_lsb(self) -> f64 {
        (1.0 / self.lsb_per_dps()).to_radians()
    }

    /// The protocol's code (0–3), also the sensor's `GYRO_FS_SEL` register value.
    pub fn code(self) -> u8 {
        match self {
            GyroRange::Dps250 => 0,
            GyroRange::Dps500 => 1,
            GyroRange::Dps1000 => 2,
            GyroRange::Dps2000 => 3,
        }
    }

    pub fn from_code(code: u8) -> Option<GyroRange> {
        match code {
            0 => Some(GyroRange::Dps250),
            1 => Some(GyroRange::Dps500),
            2 => Some(GyroRange::Dps1000),
            3 => Some(GyroRange::Dps2000),
            _ => None,
        }
    }
}

/// An IMU sample in SI units, sensor axes (x forward, y left, z up when upright).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuSampleSi {
    /// Specific force (what an accelerometer measures: acceleration minus gravity), m/s².
    pub accel_m_s2: [f64; 3],
    /// Angular velocity, rad/s, right-hand about each axis.
    pub gyro_rad_s: [f64; 3],
}

/// The full-scale ranges the firmware configured, and the conversions they imply.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImuScale {
    pub accel_range: AccelRange,
    pub gyro_range: GyroRange,
}

impl ImuScale {
    /// The `imu_config` byte of the MCU heartbeat: accel code | gyro code << 4.
    pub fn config_byte(&self) -> u8 {
        self.accel_range.code() | (self.gyro_range.code() << 4)
    }

    /// Inverse of [`ImuScale::config_byte`]; `None` for a code this version does not define.
    pub fn from_config_byte(byte: u8) -> Option<ImuScale> {
        Some(ImuScale {
            accel_range: AccelRange::from_code(byte & 0x0F)?,
            gyro_range: GyroRange::from_code(byte >> 4)?,
        })
    }

    /// Raw LSBs to SI.
    pub fn to_si(&self, accel_lsb: [i16; 3], gyro_lsb: [i16; 3]) -> ImuSampleSi {
        let a = self.accel_range.m_s2_per_lsb();
        let g = self.gyro_range.rad_s_per_lsb();
        ImuSampleSi {
            accel_m_s2: accel_lsb.map(|v| f64::from(v) * a),
            gyro_rad_s: gyro_lsb.map(|v| f64::from(v) * g),
        }
    }

    /// SI to raw LSBs as the sensor's ADC would: rounded, saturated at the i16 limits (a NaN
    /// reads as 0, which a real ADC cannot produce but which keeps this total).
    pub fn quantise(&self, sample: &ImuSampleSi) -> ([i16; 3], [i16; 3]) {
        let a = self.accel_range.m_s2_per_lsb();
        let g = self.gyro_range.rad_s_per_lsb();
        (
            sample.accel_m_s2.map(|v| saturate_i16(v / a)),
            sample.gyro_rad_s.map(|v| saturate_i16(v / g)),
        )
    }
}

fn saturate_i16(lsb: f64) -> i16 {
    // `as` saturates and maps NaN to 0
    lsb.round() as i16
}

/// Wheel encoder geometry: counts per wheel revolution and the wheel radius.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderScale {
    /// Quadrature counts per revolution of the wheel (after the gearbox), e.g. 11 lines × 4
    /// edges × 30:1 gear = 1320.
    pub counts_per_revolution: f64,
    /// Wheel radius, m.
    pub wheel_radius_m: f64,
}

impl Default for EncoderScale {
    fn default() -> Self {
        EncoderScale {
            counts_per_revolution: 1320.0,
            wheel_radius_m: 0.06,
        }
    }
}

impl EncoderScale {
    /// Wheel angle relative to the body, rad, for `counts`.
    pub fn counts_to_rad(&self, counts: i64) -> f64 {
        counts as f64 * std::f64::consts::TAU / self.counts_per_revolution
    }

    /// Arc length rolled for `counts` if the body did not rotate, m (`r·φ`).
    pub fn counts_to_m(&self, counts: i64) -> f64 {
        self.counts_to_rad(counts) * self.wheel_radius_m
    }

    /// Distance per count, m.
    pub fn m_per_count(&self) -> f64 {
        self.counts_to_m(1)
    }
}

impl params::Validate for EncoderScale {
    fn validate(&self) -> Result<(), params::ParamError> {
        params::require_positive("counts_per_revolution", self.counts_per_revolution)?;
        params::require_positive("wheel_radius_m", self.wheel_radius_m)
    }
}

/// Extends a wrapping 32-bit microsecond device clock to 64 bits (it wraps every 71.6 min).
///
/// Consecutive stamps are assumed less than 2³¹ µs (35 min) apart, so the wrapping difference
/// is always the true forward step; a stamp that goes backwards (wrapping difference ≥ 2³¹)
/// is returned as-is relative to the last one, i.e. as a negative step, and not accumulated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TimestampUnwrapper {
    last_raw_us: Option<u32>,
    unwrapped_us: i64,
}

impl TimestampUnwrapper {
    /// The 64-bit time of `raw_us`, µs since the first stamp's epoch.
    pub fn unwrap(&mut self, raw_us: u32) -> i64 {
        match self.last_raw_us {
            None => {
                self.last_raw_us = Some(raw_us);
                self.unwrapped_us = i64::from(raw_us);
                self.unwrapped_us
            }
            Some(last) => {
                let step = raw_us.wrapping_sub(last) as i32;
                if step < 0 {
                    // out of order: report it where it lies, keep the clock where it was
                    return self.unwrapped_us + i64::from(step);
                }
                self.last_raw_us = Some(raw_us);
                self.unwrapped_us += i64::from(step);
                self.unwrapped_us
            }
        }
    }

    /// Forgets the history (e.g. after a reconnect, when the MCU may have rebooted).
    pub fn reset(&mut self) {
        *self = TimestampUnwrapper::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensitivities_match_datasheet() {
        assert_eq!(AccelRange::G4.lsb_per_g(), 8192.0);
        assert!((GyroRange::Dps1000.rad_s_per_lsb() - 0.000_532_1).abs() < 1e-7);
        let scale = ImuScale::default();
        assert_eq!(ImuScale::from_config_byte(scale.config_byte()), Some(scale));
        assert_eq!(ImuScale::from_config_byte(0x04), None);
    }

    #[test]
    fn quantise_saturates_and_round_trips() {
        let scale = ImuScale::default();
        let si = ImuSampleSi {
            accel_m_s2: [0.0, -1e9, STANDARD_GRAVITY_M_S2],
            gyro_rad_s: [f64::NAN, 1e9, 0.1],
        };
        let (a, g) = scale.quantise(&si);
        assert_eq!(a, [0, i16::MIN, 8192]);
        assert_eq!(g, [0, i16::MAX, 188]);
        let back = scale.to_si(a, g);
        assert!((back.accel_m_s2[2] - STANDARD_GRAVITY_M_S2).abs() < 1e-12);
    }

    #[test]
    fn encoder_counts_to_metres() {
        let enc = EncoderScale::default();
        let one_rev = enc.counts_to_m(1320);
        assert!((one_rev - std::f64::consts::TAU * 0.06).abs() < 1e-12);
    }

    #[test]
    fn timestamps_unwrap_across_the_wrap() {
        let mut u = TimestampUnwrapper::default();
        assert_eq!(u.unwrap(u32::MAX - 10), i64::from(u32::MAX - 10));
        assert_eq!(u.unwrap(5), i64::from(u32::MAX) + 6);
        // backwards by 3 µs: reported, not accumulated
        assert_eq!(u.unwrap(2), i64::from(u32::MAX) + 3);
        assert_eq!(u.unwrap(6), i64::from(u32::MAX) + 7);
    }
}

//! Pure core of the hardware bridge between balancebot and its microcontroller (no DDS, no serial port).
//!
//! - [`protocol`]: the serial protocol of `docs/protocol.md` — frame types, COBS framing,
//!   CRC-32, a streaming decoder that counts and drops bad frames;
//! - [`units`]: raw IMU LSBs and encoder counts to SI, device-timestamp unwrapping;
//! - [`calibration`], [`complementary`], [`kalman`], [`odometry`], [`estimator`]: the state
//!   `[x, ẋ, θ, θ̇]` (project convention, see [`plant_sim::conventions`]) from raw samples;
//! - [`safety`]: arming, command and link watchdogs, tilt cutoff, voltage limit, as a pure state
//!   machine driven by timestamped events;
//! - [`emulator`]: the microcontroller's behaviour behind the protocol, with the nonlinear plant
//!   and sensor models (noise, bias, quantisation, latency, encoder resolution), seeded.

pub mod calibration;
pub mod complementary;
pub mod emulator;
pub mod estimator;
pub mod kalman;
pub mod odometry;
pub mod protocol;
pub mod safety;
pub mod units;

//! Pure core of `mcu_emulator`: the microcontroller's behaviour behind the protocol, over the nonlinear plant.
//!
//! [`McuEmulator`] owns a plant_sim [`Simulator`] and plays the firmware described in
//! docs/protocol.md: it consumes host frames ([`McuEmulator::receive_bytes`]), applies motor
//! commands after an actuation latency while armed, runs the firmware's own command and host
//! watchdogs, and on [`McuEmulator::advance`] samples the IMU and encoders at their rates and
//! returns the encoded IMU, encoder, heartbeat and fault frames whose transport latency has
//! elapsed. Time is kept in integer microseconds, the noise comes from a seeded PCG64-MCG with
//! Box–Muller through libm, so one seed and one input sequence give bit-identical bytes.
//!
//! # Sensor models (what the tests and the estimator rely on)
//! - Accelerometer at height `h` above the axle on the body's `+z` axis: specific force of that
//!   point, `f = p̈ − g⃗` with `p = (x + h·sin θ, h·cos θ)`, rotated into the body frame:
//!   `a_x = cos θ·p̈_x − sin θ·(p̈_z + g)`, `a_z = sin θ·p̈_x + cos θ·(p̈_z + g)`, `a_y = 0`;
//!   so a still robot at tilt `θ` reads `g·(−sin θ, 0, cos θ)`. Plus a constant bias and white
//!   Gaussian noise per axis, then rounded and saturated to i16 at the configured range.
//! - Gyro: `(0, θ̇, 0)` plus bias and white noise per axis, quantised the same way.
//! - Encoders: wheel angle relative to the body, `x/r − θ`, floored to whole counts, wrapping
//!   i32; both wheels read the same (the plant is planar).
//! - Motor: the plant gets the mean of the two wheel voltages (planar model), duty commands
//!   are scaled by the supply voltage, the plant's own limit clips.

use crate::protocol::{
    DriveMode, EncoderSample, FaultReport, FrameDecoder, FrameEncoder, ImuSample, MAX_DUTY,
    McuFaults, McuStatus, Message,
};
use crate::units::{EncoderScale, ImuSampleSi, ImuScale};
use params::{ParamError, Validate, require_finite, require_non_negative, require_positive};
use plant_sim::params::PlantConfig;
use plant_sim::simulator::Simulator;
use plant_sim::{PlantInput, State};
use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct EmulatorConfig {
    /// The plant behind the firmware (its `initial_state` is the start state).
    pub plant: PlantConfig,
    pub imu: ImuScale,
    pub encoder: EncoderScale,
    pub imu_rate_hz: f64,
    pub encoder_rate_hz: f64,
    pub heartbeat_rate_hz: f64,
    /// Distance of the IMU above the axle along the body's `+z`, m.
    pub imu_height_above_axle_m: f64,
    /// White-noise standard deviation per accelerometer sample and axis, m/s².
    pub accel_noise_std_m_s2: f64,
    pub accel_bias_m_s2: [f64; 3],
    /// White-noise standard deviation per gyro sample and axis, rad/s.
    pub gyro_noise_std_rad_s: f64,
    pub gyro_bias_rad_s: [f64; 3],
    /// Sample instant → frame delivered to the host (conversion, UART, USB), s.
    pub sensor_latency_s: f64,
    /// Command received → voltage at the motor, s.
    pub actuation_latency_s: f64,
    /// The firmware's command watchdog, s.
    pub command_timeout_s: f64,
    /// The firmware's host watchdog (no valid host frame → disarm), s.
    pub host_timeout_s: f64,
    /// Motor supply, V (reported in the heartbeat, scales duty commands).
    pub supply_voltage_v: f64,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        EmulatorConfig {
            plant: PlantConfig {
                voltage_saturation: true,
                ..PlantConfig::default()
            },
            imu: ImuScale::default(),
            encoder: EncoderScale::default(),
            imu_rate_hz: 1000.0,
            encoder_rate_hz: 1000.0,
            heartbeat_rate_hz: 20.0,
            imu_height_above_axle_m: 0.1,
            // MPU-6050: 400 µg/√Hz over a ~190 Hz DLPF is ~0.05 m/s²; more for motor vibration
            accel_noise_std_m_s2: 0.08,
            accel_bias_m_s2: [0.03, -0.02, 0.05],
            // 0.005 °/s/√Hz over ~190 Hz is ~0.0012 rad/s; more for vibration
            gyro_noise_std_rad_s: 0.003,
            // ~3 °/s on the pitch axis: typical of an uncalibrated MPU-6050
            gyro_bias_rad_s: [0.01, 0.05, -0.02],
            sensor_latency_s: 0.0005,
            actuation_latency_s: 0.0005,
            command_timeout_s: 0.1,
            host_timeout_s: 0.5,
            supply_voltage_v: 12.0,
        }
    }
}

impl EmulatorConfig {
    /// The same configuration without noise or bias (quantisation stays).
    pub fn noiseless(mut self) -> EmulatorConfig {
        self.accel_noise_std_m_s2 = 0.0;
        self.accel_bias_m_s2 = [0.0; 3];
        self.gyro_noise_std_rad_s = 0.0;
        self.gyro_bias_rad_s = [0.0; 3];
        self
    }
}

impl Validate for EmulatorConfig {
    fn validate(&self) -> Result<(), ParamError> {
        self.plant.validate().map_err(|e| e.within("plant"))?;
        self.encoder.validate().map_err(|e| e.within("encoder"))?;
        for (key, rate) in [
            ("imu_rate_hz", self.imu_rate_hz),
            ("encoder_rate_hz", self.encoder_rate_hz),
            ("heartbeat_rate_hz", self.heartbeat_rate_hz),
        ] {
            require_positive(key, rate)?;
            if rate > 10_000.0 {
                return Err(ParamError::new(
                    key,
                    format!("must be ≤ 10000 (got {rate})"),
                ));
            }
        }
        require_non_negative("imu_height_above_axle_m", self.imu_height_above_axle_m)?;
        require_non_negative("accel_noise_std_m_s2", self.accel_noise_std_m_s2)?;
        require_non_negative("gyro_noise_std_rad_s", self.gyro_noise_std_rad_s)?;
        for v in self.accel_bias_m_s2 {
            require_finite("accel_bias_m_s2", v)?;
        }
        for v in self.gyro_bias_rad_s {
            require_finite("gyro_bias_rad_s", v)?;
        }
        require_non_negative("sensor_latency_s", self.sensor_latency_s)?;
        require_non_negative("actuation_latency_s", self.actuation_latency_s)?;
        require_positive("command_timeout_s", self.command_timeout_s)?;
        require_positive("host_timeout_s", self.host_timeout_s)?;
        require_positive("supply_voltage_v", self.supply_voltage_v)
    }
}

fn seconds_to_us(s: f64) -> u64 {
    (s * 1e6).round().max(0.0) as u64
}

fn period_us(rate_hz: f64) -> u64 {
    seconds_to_us(1.0 / rate_hz).max(1)
}

/// The emulated firmware and the robot it sits in.
#[derive(Debug)]
pub struct McuEmulator {
    config: EmulatorConfig,
    sim: Simulator,
    rng: Pcg64Mcg,
    spare_normal: Option<f64>,
    now_us: u64,
    next_imu_us: u64,
    next_encoder_us: u64,
    next_heartbeat_us: u64,
    decoder: FrameDecoder,
    encoder: FrameEncoder,
    /// Host frames waiting for the actuation latency: (due µs, sequence, message).
    pending: VecDeque<(u64, u16, Message)>,
    outbox: VecDeque<(u64, Vec<u8>)>,
    armed: bool,
    faults: McuFaults,
    reported_faults: McuFaults,
    voltage_v: f64,
    last_command_us: Option<u64>,
    last_host_frame_us: Option<u64>,
    last_command_sequence: u16,
    held: bool,
    external: PlantInput,
    applied: PlantInput,
}

impl McuEmulator {
    /// A validated emulator at device time 0, disarmed, with the RESET fault set.
    pub fn new(config: EmulatorConfig, seed: u64) -> Result<McuEmulator, ParamError> {
        config.validate()?;
        let sim = Simulator::from_config(&config.plant)?;
        Ok(McuEmulator {
            config,
            sim,
            rng: Pcg64Mcg::seed_from_u64(seed),
            spare_normal: None,
            now_us: 0,
            next_imu_us: 0,
            next_encoder_us: 0,
            next_heartbeat_us: 0,
            decoder: FrameDecoder::new(),
            encoder: FrameEncoder::new(),
            pending: VecDeque::new(),
            outbox: VecDeque::new(),
            armed: false,
            faults: McuFaults::RESET,
            reported_faults: McuFaults::NONE,
            voltage_v: 0.0,
            last_command_us: None,
            last_host_frame_us: None,
            last_command_sequence: 0,
            held: false,
            external: PlantInput::default(),
            applied: PlantInput::default(),
        })
    }

    /// Bytes from the host (any chunking). Valid host frames take effect after the actuation
    /// latency; bad frames only raise [`McuFaults::RX_FRAME_ERROR`].
    pub fn receive_bytes(&mut self, bytes: &[u8]) {
        let due = self.now_us + seconds_to_us(self.config.actuation_latency_s);
        let mut bad = false;
        let pending = &mut self.pending;
        self.decoder.feed_with(bytes, |result| match result {
            Ok(frame) if frame.message.frame_type().is_host_to_mcu() => {
                pending.push_back((due, frame.sequence, frame.message));
            }
            // an MCU→host type from the host is intact but meaningless: ignored
            Ok(_) => {}
            Err(_) => bad = true,
        });
        if bad {
            self.faults = self.faults.union(McuFaults::RX_FRAME_ERROR);
        }
    }

    /// Runs for `duration_s` and returns the bytes the MCU sent that reached the host by then.
    pub fn advance(&mut self, duration_s: f64) -> Vec<u8> {
        let end_us = self.now_us + seconds_to_us(duration_s.max(0.0));
        loop {
            let next = [
                self.next_imu_us,
                self.next_encoder_us,
                self.next_heartbeat_us,
                self.pending.front().map_or(u64::MAX, |p| p.0),
            ]
            .into_iter()
            .min()
            .unwrap_or(end_us)
            .min(end_us);
            self.integrate_to(next);
            self.apply_pending();
            self.run_watchdogs();
            if self.now_us >= self.next_imu_us {
                self.sample_imu();
                self.next_imu_us += period_us(self.config.imu_rate_hz);
            }
            if self.now_us >= self.next_encoder_us {
                self.sample_encoders();
                self.next_encoder_us += period_us(self.config.encoder_rate_hz);
            }
            self.report_new_faults();
            if self.now_us >= self.next_heartbeat_us {
                self.send_heartbeat();
                self.next_heartbeat_us += period_us(self.config.heartbeat_rate_hz);
            }
            if self.now_us >= end_us {
                break;
            }
        }
        let mut bytes = Vec::new();
        while let Some((due, _)) = self.outbox.front() {
            if *due > self.now_us {
                break;
            }
            if let Some((_, frame)) = self.outbox.pop_front() {
                bytes.extend_from_slice(&frame);
            }
        }
        bytes
    }

    fn integrate_to(&mut self, t_us: u64) {
        if t_us <= self.now_us {
            return;
        }
        let dt_s = (t_us - self.now_us) as f64 * 1e-6;
        let input = PlantInput {
            voltage_v: self.voltage_v,
            ..self.external
        };
        if self.held {
            self.applied = PlantInput::default();
        } else {
            self.applied = self.sim.advance(input, dt_s).applied_input;
        }
        self.now_us = t_us;
    }

    fn apply_pending(&mut self) {
        while let Some(&(due, sequence, message)) = self.pending.front() {
            if due > self.now_us {
                break;
            }
            self.pending.pop_front();
            self.last_host_frame_us = Some(self.now_us);
            match message {
                Message::MotorCommand(cmd) => {
                    self.last_command_us = Some(self.now_us);
                    self.last_command_sequence = sequence;
                    self.faults = self.faults.without(McuFaults::COMMAND_TIMEOUT);
                    if self.armed {
                        let volts_per_unit = match cmd.mode {
                            DriveMode::Millivolts => 1e-3,
                            DriveMode::Duty => self.config.supply_voltage_v / f64::from(MAX_DUTY),
                        };
                        let mean = (f64::from(cmd.left) + f64::from(cmd.right)) / 2.0;
                        self.voltage_v = mean * volts_per_unit;
                    }
                }
                Message::Arm => {
                    self.armed = true;
                    // a fresh arm starts with the motors still and the watchdog fed
                    self.voltage_v = 0.0;
                    self.last_command_us = Some(self.now_us);
                    self.faults = self
                        .faults
                        .without(McuFaults(McuFaults::RESET.0 | McuFaults::HOST_TIMEOUT.0));
                }
                Message::Disarm { .. } => {
                    self.armed = false;
                    self.voltage_v = 0.0;
                }
                _ => {}
            }
        }
    }

    fn run_watchdogs(&mut self) {
        if !self.armed {
            self.voltage_v = 0.0;
            return;
        }
        let now = self.now_us;
        let host_silent = self
            .last_host_frame_us
            .is_none_or(|t| now - t > seconds_to_us(self.config.host_timeout_s));
        if host_silent {
            self.armed = false;
            self.voltage_v = 0.0;
            self.faults = self.faults.union(McuFaults::HOST_TIMEOUT);
            return;
        }
        let command_stale = self
            .last_command_us
            .is_none_or(|t| now - t > seconds_to_us(self.config.command_timeout_s));
        if command_stale {
            self.voltage_v = 0.0;
            self.faults = self.faults.union(McuFaults::COMMAND_TIMEOUT);
        }
    }

    fn send(&mut self, message: Message) {
        let due = self.now_us + seconds_to_us(self.config.sensor_latency_s);
        let bytes = self.encoder.encode(&message);
        self.outbox.push_back((due, bytes));
    }

    fn device_timestamp_us(&self) -> u32 {
        // the firmware's clock is a wrapping 32-bit µs counter
        self.now_us as u32
    }

    fn standard_normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        let unit = |rng: &mut Pcg64Mcg| (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
        let u1 = 1.0 - unit(&mut self.rng); // (0, 1]: log stays finite
        let u2 = unit(&mut self.rng);
        let radius = libm::sqrt(-2.0 * libm::log(u1));
        let angle = std::f64::consts::TAU * u2;
        self.spare_normal = Some(radius * libm::sin(angle));
        radius * libm::cos(angle)
    }

    /// The IMU's true reading (no noise, no bias), SI, sensor axes.
    pub fn true_imu(&self) -> ImuSampleSi {
        let s = self.sim.state();
        let g = self.config.plant.robot.gravity_m_s2;
        let (xdd, thdd) = if self.held {
            (0.0, 0.0)
        } else {
            let d = self
                .sim
                .plant()
                .derivative(&s.to_vector(), &self.applied_input());
            (d[1], d[3])
        };
        let h = self.config.imu_height_above_axle_m;
        let (sin, cos) = s.tilt_rad.sin_cos();
        let thd = s.tilt_rate_rad_s;
        let pxx = xdd + h * (thdd * cos - thd * thd * sin);
        let pzz = -h * (thdd * sin + thd * thd * cos);
        ImuSampleSi {
            accel_m_s2: [
                cos * pxx - sin * (pzz + g),
                0.0,
                sin * pxx + cos * (pzz + g),
            ],
            gyro_rad_s: [0.0, if self.held { 0.0 } else { thd }, 0.0],
        }
    }

    fn applied_input(&self) -> PlantInput {
        let mut input = PlantInput {
            voltage_v: self.voltage_v,
            ..self.external
        };
        if let Some(limit) = self.sim.voltage_limit_v() {
            input.voltage_v = input.voltage_v.clamp(-limit, limit);
        }
        input
    }

    fn sample_imu(&mut self) {
        let truth = self.true_imu();
        let mut measured = truth;
        for axis in 0..3 {
            let an = self.standard_normal();
            let gn = self.standard_normal();
            measured.accel_m_s2[axis] +=
                self.config.accel_bias_m_s2[axis] + self.config.accel_noise_std_m_s2 * an;
            measured.gyro_rad_s[axis] +=
                self.config.gyro_bias_rad_s[axis] + self.config.gyro_noise_std_rad_s * gn;
        }
        let (accel_lsb, gyro_lsb) = self.config.imu.quantise(&measured);
        let sample = ImuSample {
            timestamp_us: self.device_timestamp_us(),
            accel_lsb,
            gyro_lsb,
        };
        self.send(Message::Imu(sample));
    }

    /// Encoder counts now (wheel angle relative to the body, floored), wrapping i32.
    pub fn encoder_counts(&self) -> i32 {
        let s = self.sim.state();
        let enc = self.config.encoder;
        let relative_rad = s.position_m / enc.wheel_radius_m - s.tilt_rad;
        let counts = (relative_rad * enc.counts_per_revolution / std::f64::consts::TAU).floor();
        // i64 first (saturating), then wrap like the firmware's 32-bit counter
        (counts as i64) as i32
    }

    fn sample_encoders(&mut self) {
        let counts = self.encoder_counts();
        let sample = EncoderSample {
            timestamp_us: self.device_timestamp_us(),
            left_counts: counts,
            right_counts: counts,
        };
        self.send(Message::Encoders(sample));
    }

    fn report_new_faults(&mut self) {
        let raised = self.faults.without(self.reported_faults);
        if !raised.is_empty() {
            let report = FaultReport {
                timestamp_us: self.device_timestamp_us(),
                active: self.faults,
                raised,
            };
            self.send(Message::Fault(report));
        }
        self.reported_faults = self.faults;
    }

    fn send_heartbeat(&mut self) {
        let status = McuStatus {
            timestamp_us: self.device_timestamp_us(),
            faults: self.faults,
            supply_mv: (self.config.supply_voltage_v * 1000.0).round() as u16,
            last_command_sequence: self.last_command_sequence,
            armed: self.armed,
            imu_config: self.config.imu.config_byte(),
        };
        self.send(Message::McuHeartbeat(status));
        // "since the last heartbeat" bits
        self.faults = self.faults.without(McuFaults::RX_FRAME_ERROR);
    }

    /// Holds the robot still (an operator's hand or a stand): the plant is not integrated and
    /// the sensors read a still body at the current tilt.
    pub fn set_held(&mut self, held: bool) {
        if held && !self.held {
            let mut s = self.sim.state();
            s.velocity_m_s = 0.0;
            s.tilt_rate_rad_s = 0.0;
            // a finite state stays finite with the rates zeroed
            let _ = self.sim.set_state(s);
        }
        self.held = held;
    }

    /// External push on the body (force at the centre of mass, N, and torque, N·m).
    pub fn set_external_input(&mut self, body_force_n: f64, pitch_torque_n_m: f64) {
        self.external = PlantInput {
            voltage_v: 0.0,
            body_force_n,
            pitch_torque_n_m,
        };
    }

    pub fn state(&self) -> State {
        self.sim.state()
    }

    pub fn time_s(&self) -> f64 {
        self.now_us as f64 * 1e-6
    }

    pub fn is_armed(&self) -> bool {
        self.armed
    }

    pub fn faults(&self) -> McuFaults {
        self.faults
    }

    /// The voltage the motors get now (before the plant's own limit), V.
    pub fn motor_voltage_v(&self) -> f64 {
        self.voltage_v
    }

    /// What the firmware's decoder saw from the host.
    pub fn rx_stats(&self) -> &crate::protocol::DecodeStats {
        self.decoder.stats()
    }

    pub fn config(&self) -> &EmulatorConfig {
        &self.config
    }
}

//! The bridge ↔ microcontroller serial protocol (docs/protocol.md): messages, COBS framing, CRC-32, streaming decoder.
//!
//! A frame on the wire is `COBS(version, type, sequence, payload, crc32) 0x00`. Every payload has
//! a fixed size per type, all integers little-endian. The decoder checks, in this order: COBS
//! structure, length bounds, CRC, version, type, payload length, payload values; any failure
//! yields a [`FrameError`] and nothing else, so a corrupted frame can never become a
//! [`Message::MotorCommand`] (or any other message).

use crc::{CRC_32_ISO_HDLC, Crc};
use std::fmt;

/// The protocol version this crate speaks (byte 0 of every frame).
pub const PROTOCOL_VERSION: u8 = 1;
/// Frame delimiter on the wire; COBS guarantees it appears nowhere else.
pub const DELIMITER: u8 = 0x00;
/// version u8, type u8, sequence u16.
pub const HEADER_LEN: usize = 4;
/// CRC-32 trailer.
pub const CRC_LEN: usize = 4;
/// Largest payload any type may have; bounds the receive buffer.
pub const MAX_PAYLOAD_LEN: usize = 32;
/// Largest decoded frame (header + payload + CRC).
pub const MAX_FRAME_LEN: usize = HEADER_LEN + MAX_PAYLOAD_LEN + CRC_LEN;
/// Largest COBS-encoded frame, delimiter excluded (COBS adds one byte per 254, so one here).
pub const MAX_ENCODED_LEN: usize = MAX_FRAME_LEN + 1;
/// Payload of [`Message::Arm`]: the ASCII bytes `ARM!`, so that no stray bytes arm the motors.
pub const ARM_MAGIC: u32 = u32::from_le_bytes(*b"ARM!");
/// Largest duty magnitude in [`DriveMode::Duty`] units (1/10000): 100 %.
pub const MAX_DUTY: i16 = 10_000;

/// CRC-32/ISO-HDLC (the zlib/Ethernet CRC: poly 0x04C11DB7, reflected, init and xorout
/// 0xFFFFFFFF, check value 0xCBF43926 for "123456789").
pub const FRAME_CRC: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// The type byte (byte 1). Host→MCU types have the high bit clear, MCU→host types set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum FrameType {
    MotorCommand = 0x01,
    Arm = 0x02,
    Disarm = 0x03,
    HostHeartbeat = 0x04,
    /// Informative: which IMU sample the last motor command was computed from.
    CommandOrigin = 0x05,
    /// Hardware-in-the-loop only: a push on the emulated body; firmware ignores it.
    ExternalInput = 0x10,
    Imu = 0x81,
    Encoders = 0x82,
    McuHeartbeat = 0x83,
    Fault = 0x84,
}

impl FrameType {
    pub const ALL: [FrameType; 10] = [
        FrameType::MotorCommand,
        FrameType::Arm,
        FrameType::Disarm,
        FrameType::HostHeartbeat,
        FrameType::CommandOrigin,
        FrameType::ExternalInput,
        FrameType::Imu,
        FrameType::Encoders,
        FrameType::McuHeartbeat,
        FrameType::Fault,
    ];

    pub fn from_code(code: u8) -> Option<FrameType> {
        FrameType::ALL.into_iter().find(|t| *t as u8 == code)
    }

    pub fn code(self) -> u8 {
        self as u8
    }

    /// The fixed payload size of this type, bytes.
    pub fn payload_len(self) -> usize {
        match self {
            FrameType::MotorCommand => 6,
            FrameType::Arm => 4,
            FrameType::Disarm => 1,
            FrameType::HostHeartbeat => 4,
            FrameType::CommandOrigin => 4,
            FrameType::ExternalInput => 8,
            FrameType::Imu => 16,
            FrameType::Encoders => 12,
            FrameType::McuHeartbeat => 14,
            FrameType::Fault => 12,
        }
    }

    /// True for frames the host sends to the microcontroller.
    pub fn is_host_to_mcu(self) -> bool {
        (self as u8) & 0x80 == 0
    }
}

/// How the two wheel values of a [`MotorCommand`] are to be read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum DriveMode {
    /// Millivolts across the motor; the MCU converts to duty with its measured supply voltage.
    Millivolts = 0,
    /// Duty cycle in 1/10000 (±10000 = ±100 %).
    Duty = 1,
}

/// Motor command: one signed value per wheel, positive drives the robot forward.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MotorCommand {
    pub mode: DriveMode,
    pub left: i16,
    pub right: i16,
}

impl MotorCommand {
    /// A command in millivolts from volts, rounded and saturated to the i16 range (±32.767 V);
    /// a non-finite voltage becomes 0.
    pub fn from_volts(left_v: f64, right_v: f64) -> MotorCommand {
        let mv = |v: f64| {
            if v.is_finite() {
                (v * 1000.0).round() as i16
            } else {
                0
            }
        };
        MotorCommand {
            mode: DriveMode::Millivolts,
            left: mv(left_v),
            right: mv(right_v),
        }
    }

    pub fn zero() -> MotorCommand {
        MotorCommand::from_volts(0.0, 0.0)
    }
}

/// [`Message::ExternalInput`] from SI values, rounded to mN and mN·m and saturated to i32; a
/// non-finite value becomes 0 (no push), so the frame is always well-formed.
pub fn external_input(body_force_n: f64, pitch_torque_n_m: f64) -> Message {
    let milli = |v: f64| {
        if v.is_finite() {
            (v * 1000.0).round() as i32
        } else {
            0
        }
    };
    Message::ExternalInput {
        body_force_mn: milli(body_force_n),
        pitch_torque_mn_m: milli(pitch_torque_n_m),
    }
}

/// One IMU reading, raw LSBs in sensor axes (see docs/protocol.md "Axes").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ImuSample {
    /// Device clock at the sample instant, µs, wrapping.
    pub timestamp_us: u32,
    pub accel_lsb: [i16; 3],
    pub gyro_lsb: [i16; 3],
}

/// Accumulated quadrature counts of both wheels (wrapping i32), positive = forward.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EncoderSample {
    pub timestamp_us: u32,
    pub left_counts: i32,
    pub right_counts: i32,
}

/// The microcontroller's periodic status.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct McuStatus {
    pub timestamp_us: u32,
    /// Active [`McuFaults`] bits.
    pub faults: McuFaults,
    /// Motor supply voltage, mV.
    pub supply_mv: u16,
    /// Sequence number of the last motor command applied.
    pub last_command_sequence: u16,
    pub armed: bool,
    /// [`crate::units::ImuScale::config_byte`] of the ranges the firmware configured.
    pub imu_config: u8,
}

/// Sent by the MCU as soon as a fault bit rises.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultReport {
    pub timestamp_us: u32,
    /// Every fault active now.
    pub active: McuFaults,
    /// The faults that became active since the last report.
    pub raised: McuFaults,
}

/// The microcontroller's fault bitfield (u32, bits not named here are reserved and ignored).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct McuFaults(pub u32);

impl McuFaults {
    /// IMU bus error or the IMU stopped answering.
    pub const IMU: McuFaults = McuFaults(1 << 0);
    /// Encoder counting problem (e.g. impossible quadrature transition).
    pub const ENCODER: McuFaults = McuFaults(1 << 1);
    /// Motor driver fault or overcurrent.
    pub const MOTOR_DRIVER: McuFaults = McuFaults(1 << 2);
    /// Motor supply below the firmware's threshold.
    pub const UNDERVOLTAGE: McuFaults = McuFaults(1 << 3);
    /// The MCU's own command watchdog zeroed the motors.
    pub const COMMAND_TIMEOUT: McuFaults = McuFaults(1 << 4);
    /// No valid host frame for too long: the MCU disarmed itself.
    pub const HOST_TIMEOUT: McuFaults = McuFaults(1 << 5);
    /// The MCU dropped at least one bad frame since its last heartbeat.
    pub const RX_FRAME_ERROR: McuFaults = McuFaults(1 << 6);
    /// The MCU could not send every sample (transmit buffer full).
    pub const TX_OVERRUN: McuFaults = McuFaults(1 << 7);
    /// The MCU has rebooted since it was last armed (set after reset until the first arm).
    pub const RESET: McuFaults = McuFaults(1 << 8);

    pub const NONE: McuFaults = McuFaults(0);

    pub fn contains(self, other: McuFaults) -> bool {
        self.0 & other.0 == other.0
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    pub fn union(self, other: McuFaults) -> McuFaults {
        McuFaults(self.0 | other.0)
    }

    pub fn without(self, other: McuFaults) -> McuFaults {
        McuFaults(self.0 & !other.0)
    }
}

/// A decoded message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Message {
    MotorCommand(MotorCommand),
    /// Arm the motor outputs (payload: [`ARM_MAGIC`]).
    Arm,
    /// Disarm; the reason code is informative (see [`DisarmReason`]).
    Disarm {
        reason: u8,
    },
    /// Host keep-alive with the host's clock, ms.
    HostHeartbeat {
        host_time_ms: u32,
    },
    /// Sent right after a [`Message::MotorCommand`]: the `timestamp_us` of the IMU sample the
    /// command was computed from (informative: latency measurement; firmware may ignore it).
    CommandOrigin {
        sample_timestamp_us: u32,
    },
    /// Hardware-in-the-loop only: the emulator pushes its simulated body with this force (mN,
    /// at the centre of mass, forward positive) and pitch torque (mN·m); firmware ignores it.
    ExternalInput {
        body_force_mn: i32,
        pitch_torque_mn_m: i32,
    },
    Imu(ImuSample),
    Encoders(EncoderSample),
    McuHeartbeat(McuStatus),
    Fault(FaultReport),
}

/// Reason codes of [`Message::Disarm`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum DisarmReason {
    Operator = 0,
    TiltCutoff = 1,
    LinkLost = 2,
    CommandTimeout = 3,
    Fault = 4,
    Other = 255,
}

impl Message {
    pub fn frame_type(&self) -> FrameType {
        match self {
            Message::MotorCommand(_) => FrameType::MotorCommand,
            Message::Arm => FrameType::Arm,
            Message::Disarm { .. } => FrameType::Disarm,
            Message::HostHeartbeat { .. } => FrameType::HostHeartbeat,
            Message::CommandOrigin { .. } => FrameType::CommandOrigin,
            Message::ExternalInput { .. } => FrameType::ExternalInput,
            Message::Imu(_) => FrameType::Imu,
            Message::Encoders(_) => FrameType::Encoders,
            Message::McuHeartbeat(_) => FrameType::McuHeartbeat,
            Message::Fault(_) => FrameType::Fault,
        }
    }

    /// Writes the payload into `out` (exactly [`FrameType::payload_len`] bytes).
    fn write_payload(&self, out: &mut Vec<u8>) {
        match self {
            Message::MotorCommand(c) => {
                out.push(c.mode as u8);
                out.push(0); // flags: reserved, must be zero
                out.extend_from_slice(&c.left.to_le_bytes());
                out.extend_from_slice(&c.right.to_le_bytes());
            }
            Message::Arm => out.extend_from_slice(&ARM_MAGIC.to_le_bytes()),
            Message::Disarm { reason } => out.push(*reason),
            Message::HostHeartbeat { host_time_ms } => {
                out.extend_from_slice(&host_time_ms.to_le_bytes())
            }
            Message::CommandOrigin {
                sample_timestamp_us,
            } => out.extend_from_slice(&sample_timestamp_us.to_le_bytes()),
            Message::ExternalInput {
                body_force_mn,
                pitch_torque_mn_m,
            } => {
                out.extend_from_slice(&body_force_mn.to_le_bytes());
                out.extend_from_slice(&pitch_torque_mn_m.to_le_bytes());
            }
            Message::Imu(s) => {
                out.extend_from_slice(&s.timestamp_us.to_le_bytes());
                for v in s.accel_lsb.iter().chain(s.gyro_lsb.iter()) {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
            Message::Encoders(e) => {
                out.extend_from_slice(&e.timestamp_us.to_le_bytes());
                out.extend_from_slice(&e.left_counts.to_le_bytes());
                out.extend_from_slice(&e.right_counts.to_le_bytes());
            }
            Message::McuHeartbeat(s) => {
                out.extend_from_slice(&s.timestamp_us.to_le_bytes());
                out.extend_from_slice(&s.faults.0.to_le_bytes());
                out.extend_from_slice(&s.supply_mv.to_le_bytes());
                out.extend_from_slice(&s.last_command_sequence.to_le_bytes());
                out.push(u8::from(s.armed));
                out.push(s.imu_config);
            }
            Message::Fault(f) => {
                out.extend_from_slice(&f.timestamp_us.to_le_bytes());
                out.extend_from_slice(&f.active.0.to_le_bytes());
                out.extend_from_slice(&f.raised.0.to_le_bytes());
            }
        }
    }

    /// Parses a payload whose length was already checked against `frame_type`.
    fn read_payload(frame_type: FrameType, p: &[u8]) -> Result<Message, FrameError> {
        let invalid = |reason| FrameError::InvalidPayload {
            type_code: frame_type.code(),
            reason,
        };
        let mut r = Reader(p);
        let msg = match frame_type {
            FrameType::MotorCommand => {
                let mode = match r.u8() {
                    0 => DriveMode::Millivolts,
                    1 => DriveMode::Duty,
                    _ => return Err(invalid("unknown drive mode")),
                };
                if r.u8() != 0 {
                    return Err(invalid("reserved flags set"));
                }
                let (left, right) = (r.i16(), r.i16());
                // a range, not `abs()`: −32768 has no i16 magnitude (found by fuzzing)
                let duty = -MAX_DUTY..=MAX_DUTY;
                if mode == DriveMode::Duty && !(duty.contains(&left) && duty.contains(&right)) {
                    return Err(invalid("duty beyond ±10000"));
                }
                Message::MotorCommand(MotorCommand { mode, left, right })
            }
            FrameType::Arm => {
                if r.u32() != ARM_MAGIC {
                    return Err(invalid("arm magic mismatch"));
                }
                Message::Arm
            }
            FrameType::Disarm => Message::Disarm { reason: r.u8() },
            FrameType::HostHeartbeat => Message::HostHeartbeat {
                host_time_ms: r.u32(),
            },
            FrameType::CommandOrigin => Message::CommandOrigin {
                sample_timestamp_us: r.u32(),
            },
            FrameType::ExternalInput => Message::ExternalInput {
                body_force_mn: r.i32(),
                pitch_torque_mn_m: r.i32(),
            },
            FrameType::Imu => Message::Imu(ImuSample {
                timestamp_us: r.u32(),
                accel_lsb: [r.i16(), r.i16(), r.i16()],
                gyro_lsb: [r.i16(), r.i16(), r.i16()],
            }),
            FrameType::Encoders => Message::Encoders(EncoderSample {
                timestamp_us: r.u32(),
                left_counts: r.i32(),
                right_counts: r.i32(),
            }),
            FrameType::McuHeartbeat => {
                let timestamp_us = r.u32();
                let faults = McuFaults(r.u32());
                let supply_mv = r.u16();
                let last_command_sequence = r.u16();
                let armed = match r.u8() {
                    0 => false,
                    1 => true,
                    _ => return Err(invalid("armed is neither 0 nor 1")),
                };
                Message::McuHeartbeat(McuStatus {
                    timestamp_us,
                    faults,
                    supply_mv,
                    last_command_sequence,
                    armed,
                    imu_config: r.u8(),
                })
            }
            FrameType::Fault => Message::Fault(FaultReport {
                timestamp_us: r.u32(),
                active: McuFaults(r.u32()),
                raised: McuFaults(r.u32()),
            }),
        };
        Ok(msg)
    }
}

/// Little-endian reader over a slice whose length the caller has checked; reads past the end
/// yield zeros instead of panicking (they cannot happen after the length check).
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        let n = N.min(self.0.len());
        out[..n].copy_from_slice(&self.0[..n]);
        self.0 = &self.0[n..];
        out
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }
    fn i16(&mut self) -> i16 {
        i16::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take())
    }
}

/// A message with its header sequence number.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame {
    /// Per-sender counter, +1 per frame sent, wrapping.
    pub sequence: u16,
    pub message: Message,
}

/// Why a delimited chunk of bytes was not a frame. It is counted and dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// The bytes are not valid COBS.
    Cobs,
    /// Shorter than header + CRC.
    TooShort { len: usize },
    /// More than [`MAX_ENCODED_LEN`] bytes before a delimiter (or a decoded frame longer than
    /// [`MAX_FRAME_LEN`]); everything up to the next delimiter was discarded.
    Oversize,
    /// The CRC-32 does not match.
    BadCrc,
    /// Intact frame of another protocol version.
    WrongVersion { version: u8 },
    /// Intact frame of a type this version does not define.
    UnknownType { type_code: u8 },
    /// Payload length differs from the type's fixed size.
    BadLength {
        type_code: u8,
        len: usize,
        expected: usize,
    },
    /// A field holds a value the protocol forbids.
    InvalidPayload { type_code: u8, reason: &'static str },
}

/// [`FrameError`] without its details, for counting.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FrameErrorKind {
    Cobs,
    TooShort,
    Oversize,
    BadCrc,
    WrongVersion,
    UnknownType,
    BadLength,
    InvalidPayload,
}

impl FrameErrorKind {
    pub const ALL: [FrameErrorKind; 8] = [
        FrameErrorKind::Cobs,
        FrameErrorKind::TooShort,
        FrameErrorKind::Oversize,
        FrameErrorKind::BadCrc,
        FrameErrorKind::WrongVersion,
        FrameErrorKind::UnknownType,
        FrameErrorKind::BadLength,
        FrameErrorKind::InvalidPayload,
    ];
}

impl FrameError {
    pub fn kind(&self) -> FrameErrorKind {
        match self {
            FrameError::Cobs => FrameErrorKind::Cobs,
            FrameError::TooShort { .. } => FrameErrorKind::TooShort,
            FrameError::Oversize => FrameErrorKind::Oversize,
            FrameError::BadCrc => FrameErrorKind::BadCrc,
            FrameError::WrongVersion { .. } => FrameErrorKind::WrongVersion,
            FrameError::UnknownType { .. } => FrameErrorKind::UnknownType,
            FrameError::BadLength { .. } => FrameErrorKind::BadLength,
            FrameError::InvalidPayload { .. } => FrameErrorKind::InvalidPayload,
        }
    }
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FrameError::Cobs => write!(f, "invalid COBS encoding"),
            FrameError::TooShort { len } => write!(f, "frame too short ({len} bytes)"),
            FrameError::Oversize => write!(f, "frame longer than {MAX_ENCODED_LEN} bytes"),
            FrameError::BadCrc => write!(f, "CRC mismatch"),
            FrameError::WrongVersion { version } => {
                write!(f, "protocol version {version}, expected {PROTOCOL_VERSION}")
            }
            FrameError::UnknownType { type_code } => write!(f, "unknown type 0x{type_code:02x}"),
            FrameError::BadLength {
                type_code,
                len,
                expected,
            } => write!(
                f,
                "type 0x{type_code:02x} payload is {len} bytes, expected {expected}"
            ),
            FrameError::InvalidPayload { type_code, reason } => {
                write!(f, "type 0x{type_code:02x}: {reason}")
            }
        }
    }
}

impl std::error::Error for FrameError {}

/// The unencoded frame bytes: header, payload, CRC.
pub fn frame_bytes(sequence: u16, message: &Message) -> Vec<u8> {
    let mut raw = Vec::with_capacity(MAX_FRAME_LEN);
    raw.push(PROTOCOL_VERSION);
    raw.push(message.frame_type().code());
    raw.extend_from_slice(&sequence.to_le_bytes());
    message.write_payload(&mut raw);
    let crc = FRAME_CRC.checksum(&raw);
    raw.extend_from_slice(&crc.to_le_bytes());
    raw
}

/// The frame as sent on the wire: COBS-encoded, followed by the 0x00 delimiter.
pub fn encode_frame(sequence: u16, message: &Message) -> Vec<u8> {
    let raw = frame_bytes(sequence, message);
    let mut wire = vec![0u8; cobs::max_encoding_length(raw.len()) + 1];
    let n = cobs::encode(&raw, &mut wire);
    wire.truncate(n);
    wire.push(DELIMITER);
    wire
}

/// Decodes one unencoded frame (header, payload, CRC) — the checks after COBS.
pub fn decode_frame_bytes(raw: &[u8]) -> Result<Frame, FrameError> {
    if raw.len() < HEADER_LEN + CRC_LEN {
        return Err(FrameError::TooShort { len: raw.len() });
    }
    if raw.len() > MAX_FRAME_LEN {
        return Err(FrameError::Oversize);
    }
    let (body, crc_bytes) = raw.split_at(raw.len() - CRC_LEN);
    let mut crc = [0u8; CRC_LEN];
    crc.copy_from_slice(crc_bytes);
    // the CRC comes before the version so that WrongVersion always describes an intact frame
    if FRAME_CRC.checksum(body) != u32::from_le_bytes(crc) {
        return Err(FrameError::BadCrc);
    }
    let version = body[0];
    if version != PROTOCOL_VERSION {
        return Err(FrameError::WrongVersion { version });
    }
    let type_code = body[1];
    let frame_type =
        FrameType::from_code(type_code).ok_or(FrameError::UnknownType { type_code })?;
    let sequence = u16::from_le_bytes([body[2], body[3]]);
    let payload = &body[HEADER_LEN..];
    if payload.len() != frame_type.payload_len() {
        return Err(FrameError::BadLength {
            type_code,
            len: payload.len(),
            expected: frame_type.payload_len(),
        });
    }
    let message = Message::read_payload(frame_type, payload)?;
    Ok(Frame { sequence, message })
}

/// Decodes one COBS-encoded frame without its delimiter.
pub fn decode_encoded(encoded: &[u8]) -> Result<Frame, FrameError> {
    if encoded.len() > MAX_ENCODED_LEN {
        return Err(FrameError::Oversize);
    }
    let mut buf = [0u8; MAX_ENCODED_LEN];
    buf[..encoded.len()].copy_from_slice(encoded);
    decode_cobs_in_place(&mut buf[..encoded.len()])
}

fn decode_cobs_in_place(buf: &mut [u8]) -> Result<Frame, FrameError> {
    if buf.contains(&DELIMITER) {
        return Err(FrameError::Cobs);
    }
    let report = cobs::decode_in_place_report(buf).map_err(|_| FrameError::Cobs)?;
    if report.parsed_size() != buf.len() {
        return Err(FrameError::Cobs);
    }
    let len = report.frame_size().min(buf.len());
    decode_frame_bytes(&buf[..len])
}

/// Counts of what the decoder saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecodeStats {
    pub frames_ok: u64,
    pub cobs: u64,
    pub too_short: u64,
    pub oversize: u64,
    pub bad_crc: u64,
    pub wrong_version: u64,
    pub unknown_type: u64,
    pub bad_length: u64,
    pub invalid_payload: u64,
    /// Valid frames whose sequence was not the previous one + 1.
    pub sequence_gaps: u64,
    /// Frames missing according to those gaps.
    pub frames_missed: u64,
    /// Bytes received in total.
    pub bytes: u64,
}

impl DecodeStats {
    pub fn errors(&self, kind: FrameErrorKind) -> u64 {
        match kind {
            FrameErrorKind::Cobs => self.cobs,
            FrameErrorKind::TooShort => self.too_short,
            FrameErrorKind::Oversize => self.oversize,
            FrameErrorKind::BadCrc => self.bad_crc,
            FrameErrorKind::WrongVersion => self.wrong_version,
            FrameErrorKind::UnknownType => self.unknown_type,
            FrameErrorKind::BadLength => self.bad_length,
            FrameErrorKind::InvalidPayload => self.invalid_payload,
        }
    }

    fn errors_mut(&mut self, kind: FrameErrorKind) -> &mut u64 {
        match kind {
            FrameErrorKind::Cobs => &mut self.cobs,
            FrameErrorKind::TooShort => &mut self.too_short,
            FrameErrorKind::Oversize => &mut self.oversize,
            FrameErrorKind::BadCrc => &mut self.bad_crc,
            FrameErrorKind::WrongVersion => &mut self.wrong_version,
            FrameErrorKind::UnknownType => &mut self.unknown_type,
            FrameErrorKind::BadLength => &mut self.bad_length,
            FrameErrorKind::InvalidPayload => &mut self.invalid_payload,
        }
    }

    pub fn total_errors(&self) -> u64 {
        FrameErrorKind::ALL.iter().map(|k| self.errors(*k)).sum()
    }
}

/// Streaming decoder: feed it whatever a serial read returned; it yields one result per
/// delimited frame. Bytes beyond [`MAX_ENCODED_LEN`] without a delimiter are discarded up to
/// the next delimiter (one [`FrameError::Oversize`]), so garbage costs at most one error per
/// delimiter and the decoder resynchronises on the first delimiter after it. Empty frames
/// (consecutive delimiters) are ignored: senders may emit extra 0x00 to flush a receiver.
#[derive(Clone, Debug)]
pub struct FrameDecoder {
    buf: [u8; MAX_ENCODED_LEN],
    len: usize,
    overflowed: bool,
    last_sequence: Option<u16>,
    stats: DecodeStats,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        FrameDecoder::new()
    }
}

impl FrameDecoder {
    pub fn new() -> FrameDecoder {
        FrameDecoder {
            buf: [0; MAX_ENCODED_LEN],
            len: 0,
            overflowed: false,
            last_sequence: None,
            stats: DecodeStats::default(),
        }
    }

    /// Consumes `bytes`, calling `on_frame` for every delimited frame in them.
    pub fn feed_with(&mut self, bytes: &[u8], mut on_frame: impl FnMut(Result<Frame, FrameError>)) {
        self.stats.bytes += bytes.len() as u64;
        for &byte in bytes {
            if byte != DELIMITER {
                if self.len < MAX_ENCODED_LEN {
                    self.buf[self.len] = byte;
                    self.len += 1;
                } else {
                    self.overflowed = true;
                }
                continue;
            }
            let result = if self.overflowed {
                Err(FrameError::Oversize)
            } else if self.len == 0 {
                continue;
            } else {
                decode_cobs_in_place(&mut self.buf[..self.len])
            };
            self.len = 0;
            self.overflowed = false;
            self.count(&result);
            on_frame(result);
        }
    }

    /// Consumes `bytes` and returns the results of the frames they completed.
    pub fn feed(&mut self, bytes: &[u8]) -> Vec<Result<Frame, FrameError>> {
        let mut out = Vec::new();
        self.feed_with(bytes, |r| out.push(r));
        out
    }

    fn count(&mut self, result: &Result<Frame, FrameError>) {
        match result {
            Ok(frame) => {
                self.stats.frames_ok += 1;
                if let Some(last) = self.last_sequence {
                    let missed = frame.sequence.wrapping_sub(last).wrapping_sub(1);
                    if missed != 0 {
                        self.stats.sequence_gaps += 1;
                        self.stats.frames_missed += u64::from(missed);
                    }
                }
                self.last_sequence = Some(frame.sequence);
            }
            Err(e) => *self.stats.errors_mut(e.kind()) += 1,
        }
    }

    pub fn stats(&self) -> &DecodeStats {
        &self.stats
    }

    /// Drops any partial frame and the sequence history (e.g. after reopening the port); the
    /// counters are kept.
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflowed = false;
        self.last_sequence = None;
    }
}

/// Numbers outgoing frames: one encoder per sender.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameEncoder {
    next_sequence: u16,
}

impl FrameEncoder {
    pub fn new() -> FrameEncoder {
        FrameEncoder::default()
    }

    /// The wire bytes of `message` with the next sequence number.
    pub fn encode(&mut self, message: &Message) -> Vec<u8> {
        let wire = encode_frame(self.next_sequence, message);
        self.next_sequence = self.next_sequence.wrapping_add(1);
        wire
    }

    /// Sequence number the next frame will carry.
    pub fn next_sequence(&self) -> u16 {
        self.next_sequence
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_is_the_zlib_crc32() {
        assert_eq!(FRAME_CRC.checksum(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn payload_lengths_fit_the_bound() {
        for t in FrameType::ALL {
            assert!(t.payload_len() <= MAX_PAYLOAD_LEN);
        }
    }

    #[test]
    fn motor_command_golden_bytes() {
        // the worked example of docs/protocol.md
        let msg = Message::MotorCommand(MotorCommand::from_volts(1.5, -2.0));
        let raw = frame_bytes(0x0102, &msg);
        assert_eq!(
            &raw[..10],
            &[0x01, 0x01, 0x02, 0x01, 0x00, 0x00, 0xDC, 0x05, 0x30, 0xF8]
        );
        assert_eq!(&raw[10..], &[0xD5, 0x93, 0x08, 0xF9]);
        let wire = encode_frame(0x0102, &msg);
        assert_eq!(
            wire,
            [
                0x05, 0x01, 0x01, 0x02, 0x01, 0x01, 0x09, 0xDC, 0x05, 0x30, 0xF8, 0xD5, 0x93, 0x08,
                0xF9, 0x00
            ]
        );
        assert_eq!(wire.iter().filter(|b| **b == 0).count(), 1);
        let frames = FrameDecoder::new().feed(&wire);
        assert_eq!(frames.len(), 1);
        assert_eq!(
            frames,
            vec![Ok(Frame {
                sequence: 0x0102,
                message: msg
            })]
        );
    }

    #[test]
    fn hil_and_origin_frames_round_trip() {
        let messages = [
            external_input(1.05, -0.25),
            external_input(f64::NAN, 1e12),
            Message::CommandOrigin {
                sample_timestamp_us: 0xDEAD_BEEF,
            },
        ];
        assert_eq!(
            messages[0],
            Message::ExternalInput {
                body_force_mn: 1050,
                pitch_torque_mn_m: -250
            }
        );
        assert_eq!(
            messages[1],
            Message::ExternalInput {
                body_force_mn: 0,
                pitch_torque_mn_m: i32::MAX
            }
        );
        let mut encoder = FrameEncoder::new();
        let wire: Vec<u8> = messages.iter().flat_map(|m| encoder.encode(m)).collect();
        let decoded: Vec<Message> = FrameDecoder::new()
            .feed(&wire)
            .into_iter()
            .map(|r| r.unwrap().message)
            .collect();
        assert_eq!(decoded, messages);
        for m in &messages {
            assert!(m.frame_type().is_host_to_mcu());
            assert_eq!(
                frame_bytes(0, m).len(),
                HEADER_LEN + m.frame_type().payload_len() + CRC_LEN
            );
        }
    }
}

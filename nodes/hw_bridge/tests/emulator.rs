//! Emulator core: determinism, frame rates, the documented accelerometer reading, firmware watchdogs.

use hw_bridge::emulator::{EmulatorConfig, McuEmulator};
use hw_bridge::estimator::tilt_from_accel_rad;
use hw_bridge::protocol::*;
use hw_bridge::units::ImuScale;

fn decode_all(bytes: &[u8]) -> (Vec<Message>, DecodeStats) {
    let mut decoder = FrameDecoder::new();
    let messages = decoder
        .feed(bytes)
        .into_iter()
        .map(|r| r.expect("the emulator sent a bad frame").message)
        .collect();
    (messages, *decoder.stats())
}

fn scripted_run(seed: u64) -> Vec<u8> {
    let mut config = EmulatorConfig::default();
    config.plant.initial_state.tilt_rad = 0.01;
    let mut emu = McuEmulator::new(config, seed).unwrap();
    let mut tx = FrameEncoder::new();
    let mut out = Vec::new();
    emu.receive_bytes(&tx.encode(&Message::Arm));
    for i in 0..300 {
        let v = 2.0 * (f64::from(i) * 0.05).sin();
        emu.receive_bytes(&tx.encode(&Message::MotorCommand(MotorCommand::from_volts(v, v))));
        out.extend(emu.advance(0.001));
    }
    out
}

#[test]
fn same_seed_same_bytes_other_seed_other_noise() {
    let a = scripted_run(42);
    assert_eq!(a, scripted_run(42));
    assert_ne!(a, scripted_run(43));
}

#[test]
fn one_second_has_the_configured_rates_and_only_valid_frames() {
    let mut emu = McuEmulator::new(EmulatorConfig::default(), 1).unwrap();
    emu.set_held(true);
    let mut bytes = Vec::new();
    for _ in 0..1000 {
        bytes.extend(emu.advance(0.001));
    }
    let (messages, stats) = decode_all(&bytes);
    let count = |t: FrameType| messages.iter().filter(|m| m.frame_type() == t).count();
    // frames sampled at 0..=999 ms, delivered 0.5 ms later: the last one is still in flight
    assert!((999..=1000).contains(&count(FrameType::Imu)));
    assert!((999..=1000).contains(&count(FrameType::Encoders)));
    assert_eq!(count(FrameType::McuHeartbeat), 20);
    assert_eq!(
        count(FrameType::Fault),
        1,
        "the RESET fault is reported once at boot"
    );
    assert_eq!(stats.sequence_gaps, 0);
    // wire budget at 1 kHz IMU + 1 kHz encoders: documented as ~48 kB/s
    assert!(bytes.len() < 50_000, "{} bytes", bytes.len());
    let status = messages.iter().find_map(|m| match m {
        Message::McuHeartbeat(s) => Some(*s),
        _ => None,
    });
    let status = status.unwrap();
    assert_eq!(
        ImuScale::from_config_byte(status.imu_config),
        Some(ImuScale::default())
    );
    assert!(status.faults.contains(McuFaults::RESET) && !status.armed);
}

#[test]
fn still_robot_reads_gravity_as_documented() {
    for tilt in [-0.3, 0.0, 0.2, 1.0] {
        let mut config = EmulatorConfig::default().noiseless();
        config.plant.initial_state.tilt_rad = tilt;
        let mut emu = McuEmulator::new(config, 0).unwrap();
        emu.set_held(true);
        let (messages, _) = decode_all(&emu.advance(0.01));
        let imu = messages
            .iter()
            .find_map(|m| match m {
                Message::Imu(s) => Some(*s),
                _ => None,
            })
            .unwrap();
        let si = ImuScale::default().to_si(imu.accel_lsb, imu.gyro_lsb);
        let g = config.plant.robot.gravity_m_s2;
        let lsb = ImuScale::default().accel_range.m_s2_per_lsb();
        // a = g·(−sin θ, 0, cos θ), within half an LSB
        assert!((si.accel_m_s2[0] + g * tilt.sin()).abs() <= lsb);
        assert!(si.accel_m_s2[1].abs() <= lsb);
        assert!((si.accel_m_s2[2] - g * tilt.cos()).abs() <= lsb);
        assert!((tilt_from_accel_rad(si.accel_m_s2) - tilt).abs() < 1e-3);
        assert_eq!(imu.gyro_lsb, [0, 0, 0]);
    }
}

#[test]
fn falling_forward_reads_positive_pitch_rate_and_encoder_counts_relative_to_body() {
    let mut config = EmulatorConfig::default().noiseless();
    config.plant.initial_state.tilt_rad = 0.05;
    let mut emu = McuEmulator::new(config, 0).unwrap();
    let (messages, _) = decode_all(&emu.advance(0.2));
    let last_gyro = messages.iter().rev().find_map(|m| match m {
        Message::Imu(s) => Some(s.gyro_lsb[1]),
        _ => None,
    });
    // unpowered, the body falls forward: θ̇ > 0 about +y
    assert!(last_gyro.unwrap() > 0);
    let s = emu.state();
    assert!(s.tilt_rad > 0.05 && s.tilt_rate_rad_s > 0.0);
    let enc = config.encoder;
    let expected = ((s.position_m / enc.wheel_radius_m - s.tilt_rad) * enc.counts_per_revolution
        / std::f64::consts::TAU)
        .floor() as i32;
    assert_eq!(emu.encoder_counts(), expected);
}

#[test]
fn commands_need_arming_and_firmware_watchdogs_zero_them() {
    let mut emu = McuEmulator::new(EmulatorConfig::default(), 3).unwrap();
    let mut tx = FrameEncoder::new();
    let cmd = Message::MotorCommand(MotorCommand::from_volts(3.0, 3.0));
    emu.receive_bytes(&tx.encode(&cmd));
    emu.advance(0.002);
    assert_eq!(
        emu.motor_voltage_v(),
        0.0,
        "disarmed firmware ignores commands"
    );
    emu.receive_bytes(&tx.encode(&Message::Arm));
    emu.receive_bytes(&tx.encode(&cmd));
    emu.advance(0.0004);
    assert_eq!(
        emu.motor_voltage_v(),
        0.0,
        "actuation latency not yet elapsed"
    );
    emu.advance(0.0002);
    assert!((emu.motor_voltage_v() - 3.0).abs() < 1e-9);
    // duty mode: 50 % of the 12 V supply
    let duty = Message::MotorCommand(MotorCommand {
        mode: DriveMode::Duty,
        left: 5000,
        right: 5000,
    });
    emu.receive_bytes(&tx.encode(&duty));
    emu.advance(0.001);
    assert!((emu.motor_voltage_v() - 6.0).abs() < 1e-9);
    // no more commands: zero after the 100 ms command watchdog, still armed
    let bytes = emu.advance(0.12);
    assert_eq!(emu.motor_voltage_v(), 0.0);
    assert!(emu.is_armed());
    let (messages, _) = decode_all(&bytes);
    assert!(
        messages.iter().any(
            |m| matches!(m, Message::Fault(f) if f.raised.contains(McuFaults::COMMAND_TIMEOUT))
        )
    );
    // no host frame at all for 0.5 s: disarm
    emu.advance(0.5);
    assert!(!emu.is_armed());
    assert!(emu.faults().contains(McuFaults::HOST_TIMEOUT));
}

#[test]
fn corrupted_host_frames_are_dropped_and_flagged() {
    let mut emu = McuEmulator::new(EmulatorConfig::default(), 4).unwrap();
    let mut tx = FrameEncoder::new();
    emu.receive_bytes(&tx.encode(&Message::Arm));
    emu.advance(0.001);
    let mut bad = tx.encode(&Message::MotorCommand(MotorCommand::from_volts(5.0, 5.0)));
    bad[2] ^= 0x04;
    emu.receive_bytes(&bad);
    let bytes = emu.advance(0.06);
    assert_eq!(
        emu.motor_voltage_v(),
        0.0,
        "a corrupted command must not drive the motors"
    );
    assert_eq!(emu.rx_stats().total_errors(), 1);
    let (messages, _) = decode_all(&bytes);
    assert!(messages.iter().any(
        |m| matches!(m, Message::McuHeartbeat(s) if s.faults.contains(McuFaults::RX_FRAME_ERROR))
    ));
}

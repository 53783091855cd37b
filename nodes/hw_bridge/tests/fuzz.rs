//! The serial-protocol fuzz targets in bounded time, as CI runs them: the committed seeds and
//! every input a fuzzer crashed on (nodes/hw_bridge/fuzz/{seeds,regressions}), and proptest
//! over raw streams and over payloads behind a valid CRC, through the same checks as
//! `cargo fuzz` (tests/fuzz_harness). The long runs and their figures: BENCHMARKS.md, "Fuzzing".

mod fuzz_harness;

use fuzz_harness as harness;
use hw_bridge::protocol::*;
use proptest::prelude::*;
use std::path::{Path, PathBuf};

fn committed_inputs(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let mut out = Vec::new();
    for kind in ["seeds", "regressions"] {
        let Ok(entries) = std::fs::read_dir(fuzz.join(kind).join(target)) else {
            continue;
        };
        for entry in entries.flatten() {
            let data = std::fs::read(entry.path()).unwrap();
            out.push((entry.path(), data));
        }
    }
    out.sort();
    out
}

/// One frame of every message type, as the encoder writes it.
fn every_message() -> Vec<Message> {
    vec![
        Message::MotorCommand(MotorCommand::from_volts(1.5, -2.0)),
        Message::MotorCommand(MotorCommand {
            mode: DriveMode::Duty,
            left: MAX_DUTY,
            right: -MAX_DUTY,
        }),
        Message::Arm,
        Message::Disarm { reason: 3 },
        Message::HostHeartbeat { host_time_ms: 77 },
        Message::CommandOrigin {
            sample_timestamp_us: 1234,
        },
        external_input(1.05, -0.1),
        Message::Imu(ImuSample {
            timestamp_us: 10,
            accel_lsb: [1, -2, 16384],
            gyro_lsb: [-5, 6, 7],
        }),
        Message::Encoders(EncoderSample {
            timestamp_us: 11,
            left_counts: -100,
            right_counts: 100,
        }),
        Message::McuHeartbeat(McuStatus {
            timestamp_us: 12,
            faults: McuFaults(0),
            supply_mv: 12000,
            last_command_sequence: 9,
            armed: true,
            imu_config: 1,
        }),
        Message::Fault(FaultReport {
            timestamp_us: 13,
            active: McuFaults(1),
            raised: McuFaults(1),
        }),
    ]
}

#[test]
fn committed_inputs_never_crash() {
    for (path, data) in committed_inputs("frame_decoder") {
        eprintln!("{}", path.display());
        harness::frame_stream(&data);
    }
    for (path, data) in committed_inputs("frame_payload") {
        eprintln!("{}", path.display());
        harness::frame_payload(&data);
    }
}

#[test]
fn every_message_passes_both_harnesses() {
    let mut stream = vec![7u8];
    for (sequence, message) in every_message().iter().enumerate() {
        let wire = encode_frame(sequence as u16, message);
        stream.extend_from_slice(&wire);
        let raw = frame_bytes(sequence as u16, message);
        harness::frame_payload(&raw[1..raw.len() - CRC_LEN]);
    }
    harness::frame_stream(&stream);
}

/// Found by `cargo fuzz run frame_payload` (nodes/hw_bridge/fuzz/regressions/frame_payload):
/// a duty command of −32768 passed the ±10000 check, since `i16::MIN.abs()` overflows (a panic
/// with debug assertions, `i16::MIN` itself, which is not > 10000, without them).
#[test]
fn a_duty_of_i16_min_is_refused() {
    for (left, right) in [(i16::MIN, 0), (0, i16::MIN), (i16::MIN, i16::MIN)] {
        let mut body = vec![PROTOCOL_VERSION, FrameType::MotorCommand.code(), 0, 0, 1, 0];
        body.extend_from_slice(&left.to_le_bytes());
        body.extend_from_slice(&right.to_le_bytes());
        let crc = FRAME_CRC.checksum(&body);
        body.extend_from_slice(&crc.to_le_bytes());
        assert!(
            matches!(
                decode_frame_bytes(&body),
                Err(FrameError::InvalidPayload {
                    type_code: 0x01,
                    ..
                })
            ),
            "{left} {right}: {:?}",
            decode_frame_bytes(&body)
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 4000,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn payloads_behind_a_valid_crc_never_crash(
        type_code in prop_oneof![any::<u8>(), (0u8..12), (0x80u8..0x8c)],
        sequence in any::<u16>(),
        payload in prop::collection::vec(any::<u8>(), 0..40),
    ) {
        let mut data = vec![type_code];
        data.extend_from_slice(&sequence.to_le_bytes());
        data.extend_from_slice(&payload);
        harness::frame_payload(&data);
    }

    #[test]
    fn streams_never_crash(data in prop::collection::vec(any::<u8>(), 0..512)) {
        harness::frame_stream(&data);
    }
}

/// Writes the starting corpora of both targets into `$FUZZ_CORPUS/<target>` (fuzz/seed.sh).
#[test]
#[ignore = "writes fuzzing corpora; run by fuzz/seed.sh"]
fn write_seed_corpus() {
    let corpus = PathBuf::from(std::env::var("FUZZ_CORPUS").expect("FUZZ_CORPUS"));
    for target in ["frame_decoder", "frame_payload"] {
        std::fs::create_dir_all(corpus.join(target)).unwrap();
    }
    let mut stream = vec![5u8];
    for (sequence, message) in every_message().iter().enumerate() {
        let raw = frame_bytes(sequence as u16, message);
        std::fs::write(
            corpus
                .join("frame_payload")
                .join(format!("message{sequence}")),
            &raw[1..raw.len() - CRC_LEN],
        )
        .unwrap();
        let wire = encode_frame(sequence as u16, message);
        std::fs::write(
            corpus
                .join("frame_decoder")
                .join(format!("message{sequence}")),
            [&[64u8][..], &wire].concat(),
        )
        .unwrap();
        stream.extend_from_slice(&wire);
    }
    std::fs::write(corpus.join("frame_decoder").join("all"), stream).unwrap();
}

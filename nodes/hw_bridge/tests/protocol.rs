//! Frame encoder/decoder: round trips, and property tests that bad input never panics and never becomes a frame.

use hw_bridge::protocol::*;
use proptest::prelude::*;

fn arb_message() -> impl Strategy<Value = Message> {
    let i16x3 = prop::array::uniform3(any::<i16>());
    prop_oneof![
        (any::<bool>(), any::<i16>(), any::<i16>()).prop_map(|(duty, l, r)| {
            if duty {
                Message::MotorCommand(MotorCommand {
                    mode: DriveMode::Duty,
                    left: l % (MAX_DUTY + 1),
                    right: r % (MAX_DUTY + 1),
                })
            } else {
                Message::MotorCommand(MotorCommand {
                    mode: DriveMode::Millivolts,
                    left: l,
                    right: r,
                })
            }
        }),
        Just(Message::Arm),
        any::<u8>().prop_map(|reason| Message::Disarm { reason }),
        any::<u32>().prop_map(|host_time_ms| Message::HostHeartbeat { host_time_ms }),
        (any::<u32>(), i16x3, i16x3).prop_map(|(timestamp_us, accel_lsb, gyro_lsb)| {
            Message::Imu(ImuSample {
                timestamp_us,
                accel_lsb,
                gyro_lsb,
            })
        }),
        (any::<u32>(), any::<i32>(), any::<i32>()).prop_map(|(timestamp_us, l, r)| {
            Message::Encoders(EncoderSample {
                timestamp_us,
                left_counts: l,
                right_counts: r,
            })
        }),
        (
            any::<u32>(),
            any::<u32>(),
            any::<u16>(),
            any::<u16>(),
            any::<bool>(),
            any::<u8>()
        )
            .prop_map(
                |(timestamp_us, faults, supply_mv, seq, armed, imu_config)| {
                    Message::McuHeartbeat(McuStatus {
                        timestamp_us,
                        faults: McuFaults(faults),
                        supply_mv,
                        last_command_sequence: seq,
                        armed,
                        imu_config,
                    })
                }
            ),
        (any::<u32>(), any::<u32>(), any::<u32>()).prop_map(|(timestamp_us, a, r)| {
            Message::Fault(FaultReport {
                timestamp_us,
                active: McuFaults(a),
                raised: McuFaults(r),
            })
        }),
    ]
}

/// Re-frames raw (unencoded) bytes with a valid CRC, to test the checks behind the CRC.
fn with_crc(mut body: Vec<u8>) -> Vec<u8> {
    let crc = FRAME_CRC.checksum(&body);
    body.extend_from_slice(&crc.to_le_bytes());
    let mut wire = vec![0u8; body.len() + body.len() / 254 + 2];
    let n = cobs::encode(&body, &mut wire);
    wire.truncate(n);
    wire.push(0);
    wire
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn every_message_round_trips(seq in any::<u16>(), msg in arb_message()) {
        let wire = encode_frame(seq, &msg);
        prop_assert!(wire.len() <= MAX_ENCODED_LEN + 1);
        prop_assert_eq!(wire.iter().filter(|b| **b == 0).count(), 1);
        let got = FrameDecoder::new().feed(&wire);
        prop_assert_eq!(got, vec![Ok(Frame { sequence: seq, message: msg })]);
    }

    #[test]
    fn arbitrary_chunking_gives_the_same_frames(
        msgs in prop::collection::vec(arb_message(), 1..20),
        cuts in prop::collection::vec(any::<prop::sample::Index>(), 0..30),
    ) {
        let mut tx = FrameEncoder::new();
        let stream: Vec<u8> = msgs.iter().flat_map(|m| tx.encode(m)).collect();
        let mut points: Vec<usize> = cuts.iter().map(|c| c.index(stream.len() + 1)).collect();
        points.sort_unstable();
        let mut decoder = FrameDecoder::new();
        let mut got = Vec::new();
        let mut start = 0;
        for p in points.into_iter().chain([stream.len()]) {
            got.extend(decoder.feed(&stream[start..p]));
            start = p;
        }
        let messages: Vec<Message> = got.into_iter().map(|r| r.unwrap().message).collect();
        prop_assert_eq!(messages, msgs);
        prop_assert_eq!(decoder.stats().sequence_gaps, 0);
    }

    #[test]
    fn random_bytes_never_panic_and_never_command(bytes in prop::collection::vec(any::<u8>(), 0..2048)) {
        let mut decoder = FrameDecoder::new();
        for result in decoder.feed(&bytes) {
            // with a 32-bit CRC a random chunk passing every check is a ~2⁻³² event
            prop_assert!(result.is_err(), "random bytes decoded to {:?}", result);
        }
        prop_assert_eq!(decoder.stats().frames_ok, 0);
        prop_assert_eq!(decoder.stats().bytes, bytes.len() as u64);
    }

    #[test]
    fn single_bit_flips_are_rejected_or_harmless(
        seq in any::<u16>(), msg in arb_message(), byte in any::<prop::sample::Index>(), bit in 0u8..8,
    ) {
        let mut wire = encode_frame(seq, &msg);
        let i = byte.index(wire.len());
        wire[i] ^= 1 << bit;
        // a trailing good frame must come through: the decoder resynchronises
        let good = encode_frame(seq.wrapping_add(1), &Message::Arm);
        wire.extend_from_slice(&good);
        let expected_good = Ok(Frame { sequence: seq.wrapping_add(1), message: Message::Arm });
        let results = FrameDecoder::new().feed(&wire);
        for r in &results {
            prop_assert!(r.is_err() || *r == expected_good, "bit flip at byte {} bit {} gave {:?}", i, bit, r);
        }
        // a flipped delimiter merges the two frames and costs the good one too; otherwise the
        // decoder resynchronises at the corrupted frame's delimiter
        if i != wire.len() - good.len() - 1 {
            prop_assert_eq!(results.last(), Some(&expected_good));
        }
    }

    #[test]
    fn every_single_bit_flip_of_a_motor_command_is_rejected(
        seq in any::<u16>(), l in any::<i16>(), r in any::<i16>(),
    ) {
        let msg = Message::MotorCommand(MotorCommand { mode: DriveMode::Millivolts, left: l, right: r });
        let wire = encode_frame(seq, &msg);
        for i in 0..wire.len() - 1 {
            for bit in 0..8 {
                let mut bad = wire.clone();
                bad[i] ^= 1 << bit;
                for result in FrameDecoder::new().feed(&bad) {
                    prop_assert!(result.is_err(), "flip {}/{} gave {:?}", i, bit, result);
                }
            }
        }
    }

    #[test]
    fn truncated_frames_are_rejected(seq in any::<u16>(), msg in arb_message(), cut in any::<prop::sample::Index>()) {
        let wire = encode_frame(seq, &msg);
        let keep = cut.index(wire.len() - 1); // drop at least the delimiter...
        let mut truncated = wire[..keep].to_vec();
        truncated.push(0); // ...then terminate early, as after a lost byte
        for result in FrameDecoder::new().feed(&truncated) {
            prop_assert!(result.is_err());
        }
    }

    #[test]
    fn oversize_input_is_one_error_then_resync(junk in prop::collection::vec(1u8..=255, MAX_ENCODED_LEN + 1..500)) {
        let mut stream = junk;
        stream.push(0);
        stream.extend(encode_frame(9, &Message::Arm));
        let results = FrameDecoder::new().feed(&stream);
        prop_assert_eq!(results, vec![Err(FrameError::Oversize), Ok(Frame { sequence: 9, message: Message::Arm })]);
    }

    #[test]
    fn oversize_length_with_valid_crc_is_rejected(extra in 1usize..60, fill in any::<u8>()) {
        // a motor command padded past its fixed size, CRC recomputed: length checks must catch it
        let mut body = frame_bytes(1, &Message::MotorCommand(MotorCommand::from_volts(1.0, 1.0)));
        body.truncate(body.len() - CRC_LEN);
        body.extend(std::iter::repeat_n(fill, extra));
        let results = FrameDecoder::new().feed(&with_crc(body));
        prop_assert_eq!(results.len(), 1);
        let rejected_by_length = matches!(
            results[0],
            Err(FrameError::BadLength { .. }) | Err(FrameError::Oversize)
        );
        prop_assert!(rejected_by_length, "got {:?}", results[0]);
    }

    #[test]
    fn wrong_version_with_valid_crc_is_rejected(version in any::<u8>(), msg in arb_message()) {
        prop_assume!(version != PROTOCOL_VERSION);
        let mut body = frame_bytes(3, &msg);
        body.truncate(body.len() - CRC_LEN);
        body[0] = version;
        let results = FrameDecoder::new().feed(&with_crc(body));
        prop_assert_eq!(results, vec![Err(FrameError::WrongVersion { version })]);
    }
}

#[test]
fn unknown_type_and_bad_values_are_rejected() {
    let results = FrameDecoder::new().feed(&with_crc(vec![PROTOCOL_VERSION, 0x7F, 0, 0]));
    assert_eq!(
        results,
        vec![Err(FrameError::UnknownType { type_code: 0x7F })]
    );
    // arm with the wrong magic
    let results = FrameDecoder::new().feed(&with_crc(vec![
        PROTOCOL_VERSION,
        0x02,
        0,
        0,
        b'A',
        b'R',
        b'M',
        b'?',
    ]));
    assert!(matches!(
        results[..],
        [Err(FrameError::InvalidPayload {
            type_code: 0x02,
            ..
        })]
    ));
    // motor command in an undefined mode, and with reserved flags
    for (mode, flags) in [(2u8, 0u8), (0, 1)] {
        let results = FrameDecoder::new().feed(&with_crc(vec![
            PROTOCOL_VERSION,
            0x01,
            0,
            0,
            mode,
            flags,
            0,
            0,
            0,
            0,
        ]));
        assert!(matches!(
            results[..],
            [Err(FrameError::InvalidPayload {
                type_code: 0x01,
                ..
            })]
        ));
    }
    // duty beyond 100 %
    let results = FrameDecoder::new().feed(&with_crc(vec![
        PROTOCOL_VERSION,
        0x01,
        0,
        0,
        1,
        0,
        0x11,
        0x27,
        0,
        0,
    ]));
    assert!(matches!(
        results[..],
        [Err(FrameError::InvalidPayload { .. })]
    ));
}

#[test]
fn errors_are_counted_by_kind_and_gaps_detected() {
    let mut decoder = FrameDecoder::new();
    let mut stream = Vec::new();
    stream.extend(encode_frame(1, &Message::Arm));
    stream.extend([0x05, 0x01, 0x02, 0x00]); // COBS says 4 more bytes, only 2 follow
    stream.extend([0x02, 0x01, 0x00]); // valid COBS of one byte: too short
    stream.extend(encode_frame(4, &Message::Arm)); // two frames missed
    let mut bad_crc = encode_frame(5, &Message::Arm);
    bad_crc[3] ^= 0x10;
    stream.extend(bad_crc);
    decoder.feed(&stream);
    let stats = decoder.stats();
    assert_eq!(stats.frames_ok, 2);
    assert_eq!(stats.cobs, 1);
    assert_eq!(stats.too_short, 1);
    assert_eq!(stats.bad_crc, 1);
    assert_eq!(stats.sequence_gaps, 1);
    assert_eq!(stats.frames_missed, 2);
    assert_eq!(stats.total_errors(), 3);
}

#[test]
fn leading_garbage_and_extra_delimiters_resynchronise() {
    let mut stream = vec![0x13, 0x37, 0xFF, 0x00, 0x00, 0x00];
    stream.extend(encode_frame(0, &Message::HostHeartbeat { host_time_ms: 5 }));
    stream.push(0);
    let results = FrameDecoder::new().feed(&stream);
    assert_eq!(results.len(), 2);
    assert!(results[0].is_err());
    assert_eq!(
        results[1],
        Ok(Frame {
            sequence: 0,
            message: Message::HostHeartbeat { host_time_ms: 5 }
        })
    );
}

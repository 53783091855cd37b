//! What the hw_bridge fuzz targets check for one input, shared by the cargo-fuzz targets
//! (`nodes/hw_bridge/fuzz/fuzz_targets/*.rs` include this file by path) and the bounded-time
//! cargo test (`tests/fuzz.rs`: seed corpus, regressions, proptest over bytes).
#![allow(dead_code)]

use hw_bridge::protocol::{
    FRAME_CRC, FrameDecoder, PROTOCOL_VERSION, decode_frame_bytes, encode_frame, frame_bytes,
};

/// Raw serial bytes, split into reads of a size the first byte chooses: the streaming decoder
/// never panics, counts every byte, and whatever it accepts is canonical (re-encoding it gives
/// a frame that decodes to the same thing, so no lossy or ambiguous layout can hide a command).
pub fn frame_stream(data: &[u8]) {
    let Some((&chunk, rest)) = data.split_first() else {
        return;
    };
    let chunk = usize::from(chunk).max(1);
    let mut decoder = FrameDecoder::new();
    for piece in rest.chunks(chunk) {
        decoder.feed_with(piece, |result| {
            if let Ok(frame) = result {
                let wire = encode_frame(frame.sequence, &frame.message);
                let again = FrameDecoder::new().feed(&wire);
                assert_eq!(again, vec![Ok(frame)]);
            }
        });
    }
    assert_eq!(decoder.stats().bytes, rest.len() as u64);
}

/// Type, sequence and payload bytes given a correct version and CRC, so the payload checks
/// behind the CRC are what gets explored (random bytes almost never pass a CRC-32): a payload
/// is refused with an error or accepted as a message that re-encodes to exactly these bytes.
pub fn frame_payload(data: &[u8]) {
    let mut body = vec![PROTOCOL_VERSION];
    body.extend_from_slice(&data[..data.len().min(64)]);
    let crc = FRAME_CRC.checksum(&body);
    body.extend_from_slice(&crc.to_le_bytes());
    match decode_frame_bytes(&body) {
        Ok(frame) => assert_eq!(frame_bytes(frame.sequence, &frame.message), body),
        Err(error) => assert!(!error.to_string().contains('\n')),
    }
}

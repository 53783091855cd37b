//! Fuzz target: the streaming frame decoder must never panic, and whatever it accepts must re-encode to itself.
#![no_main]

use hw_bridge::protocol::{FrameDecoder, encode_frame};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // first byte chooses a chunk size, so that split reads are explored too
    let Some((&chunk, rest)) = data.split_first() else {
        return;
    };
    let chunk = usize::from(chunk).max(1);
    let mut decoder = FrameDecoder::new();
    for piece in rest.chunks(chunk) {
        decoder.feed_with(piece, |result| {
            if let Ok(frame) = result {
                // an accepted frame is canonical: encoding it again gives a frame that decodes
                // to the same thing (so no lossy or ambiguous layout can hide a command)
                let wire = encode_frame(frame.sequence, &frame.message);
                let again = FrameDecoder::new().feed(&wire);
                assert_eq!(again, vec![Ok(frame)]);
            }
        });
    }
    let stats = decoder.stats();
    assert_eq!(stats.bytes, rest.len() as u64);
});

//! Fuzz target: see `harness::frame_stream` (nodes/hw_bridge/tests/fuzz_harness/mod.rs, shared
//! with the bounded-time cargo test nodes/hw_bridge/tests/fuzz.rs).
#![no_main]

#[path = "../../tests/fuzz_harness/mod.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::frame_stream(data));

//! Fuzz target: see `harness::load` (nodes/params/tests/fuzz_harness/mod.rs, shared with the
//! bounded-time cargo test nodes/params/tests/fuzz.rs).
#![no_main]

#[path = "../../nodes/params/tests/fuzz_harness/mod.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::load(data));

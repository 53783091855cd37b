//! Fuzz target: see `harness::input_csv` (nodes/balancebot/tests/fuzz_harness/mod.rs, shared with the
//! bounded-time cargo test nodes/balancebot/tests/fuzz.rs).
#![no_main]

#[path = "../../nodes/balancebot/tests/fuzz_harness/mod.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::input_csv(data));

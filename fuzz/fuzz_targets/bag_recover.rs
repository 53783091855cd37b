//! Fuzz target: see `harness::recover_file` (nodes/rosbag/tests/fuzz_harness/mod.rs, shared with the
//! bounded-time cargo test nodes/rosbag/tests/fuzz.rs).
#![no_main]

#[path = "../../nodes/rosbag/tests/fuzz_harness/mod.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::recover_file(data));

//! The `setup_load` and `input_csv` fuzz targets in bounded time, as CI runs them: the built-in
//! parameter files (alone and followed by overrides), the committed seeds and every input a
//! fuzzer crashed on (fuzz/{seeds,regressions}/<target>), and proptest over bytes built from
//! those. Same checks as `cargo fuzz` (tests/fuzz_harness). The long runs and their figures:
//! BENCHMARKS.md, "Fuzzing".

mod fuzz_harness;

use fuzz_harness as harness;
use proptest::prelude::*;
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|entries| entries.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    out.sort();
    out
}

fn committed(target: &str) -> Vec<Vec<u8>> {
    ["seeds", "regressions"]
        .iter()
        .flat_map(|kind| files_in(&repo().join("fuzz").join(kind).join(target)))
        .map(|path| std::fs::read(path).unwrap())
        .collect()
}

/// Every built-in parameter file, as the `setup_load` target reads it.
fn built_in_files() -> Vec<Vec<u8>> {
    let mut paths = vec![repo().join("config/robot.yaml")];
    paths.extend(files_in(&repo().join("config/presets")));
    paths.extend(files_in(&repo().join("config/scenarios")));
    paths
        .into_iter()
        .map(|path| std::fs::read(path).unwrap())
        .collect()
}

#[test]
fn setup_load_takes_the_built_in_files_seeds_and_regressions() {
    let files = built_in_files();
    assert!(files.len() >= 6);
    for file in files.iter().chain(committed("setup_load").iter()) {
        harness::setup_load(file);
        // the same file with overrides after a NUL, valid and not
        let mut with = file.clone();
        with.extend_from_slice(
            b"\0controller.lqr.r:=2.0\nplant_sim.initial_state.tilt_rad:=1e308\nx:=\n",
        );
        harness::setup_load(&with);
    }
}

#[test]
fn input_csv_takes_the_seeds_regressions_and_a_trajectory_sim_wrote() {
    let mut inputs = committed("input_csv");
    inputs.push(b"t,voltage\n0,0\n0.01,1.5\n0.02,-1.5\n0.03,0\n".to_vec());
    inputs.push(b"t,voltage\n0,0\n0,1\n".to_vec());
    inputs.push(b"t,voltage\nnan,1\n".to_vec());
    inputs.push(b"voltage\n1\n".to_vec());
    inputs.push(Vec::new());
    for input in &inputs {
        harness::input_csv(input);
    }
}

/// Bytes that start from a real input and are then damaged: a cut, a flipped byte, an insertion.
fn mutated(bases: Vec<Vec<u8>>) -> impl Strategy<Value = Vec<u8>> {
    (
        prop::sample::select(bases),
        any::<prop::sample::Index>(),
        any::<u8>(),
        prop::collection::vec(any::<u8>(), 0..16),
        0u8..4,
    )
        .prop_map(|(mut bytes, at, byte, insert, how)| {
            if bytes.is_empty() {
                return insert;
            }
            let i = at.index(bytes.len());
            match how {
                0 => bytes.truncate(i),
                1 => bytes[i] ^= byte | 1,
                2 => {
                    bytes.splice(i..i, insert);
                }
                _ => bytes.extend_from_slice(&insert),
            }
            bytes
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn damaged_parameter_files_are_refused_in_one_line_or_run(bytes in mutated(built_in_files())) {
        harness::setup_load(&bytes);
    }

    #[test]
    fn damaged_input_tables_are_refused_in_one_line_or_run(
        bytes in mutated(vec![
            b"t,voltage\n0,0\n0.01,1.5\n0.02,-1.5\n0.03,0\n".to_vec(),
            b"time_s,voltage_v\n0.000,0.5\n0.001,0.5\n0.002,-0.5\n".to_vec(),
        ])
    ) {
        harness::input_csv(&bytes);
    }

    #[test]
    fn arbitrary_bytes_are_refused_in_one_line_or_run(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
        harness::setup_load(&bytes);
        harness::input_csv(&bytes);
    }
}

//! What the `input_csv` and `setup_load` fuzz targets check for one input, shared by the
//! cargo-fuzz targets (`fuzz/fuzz_targets/*.rs` include this file by path) and the bounded-time
//! cargo tests (`tests/fuzz.rs` replays the seed corpus and the regressions and runs proptest
//! over bytes; `tests/config_campaign.rs` is the structured campaign over the real schema).
//!
//! Properties: nothing panics, aborts or hangs; an input is either refused with one line, or
//! accepted and then runs (an open-loop run of the table, a short closed-loop run of the
//! configuration) to completion.
#![allow(dead_code)]

use balancebot::runner::{Trajectory, parse_input_csv};
use balancebot::scenario;
use balancebot::setup::{self, Choices, Setup};
use std::cell::RefCell;
use std::path::Path;

/// The longest simulated time a harness run takes, s: the properties are about refusing or
/// completing, and a fuzzer needs thousands of runs a second.
pub const RUN_CAP_S: f64 = 0.05;

pub fn one_line(text: &str) {
    assert!(!text.contains('\n') && !text.contains('\r'), "{text:?}");
    assert!(!text.is_empty());
}

thread_local! {
    static SCRATCH: RefCell<Option<tempfile::TempDir>> = const { RefCell::new(None) };
    /// The configuration `sim --controller open-loop` runs a table with (no disturbance).
    static OPEN_LOOP: Setup = setup::load(&Choices {
        scenario: Some("quiet".into()),
        ..Choices::default()
    })
    .expect("built-in configuration");
}

/// Runs `f` with this thread's scratch folder.
pub fn with_scratch<R>(f: impl FnOnce(&Path) -> R) -> R {
    SCRATCH.with(|cell| {
        let mut slot = cell.borrow_mut();
        let dir = slot.get_or_insert_with(|| {
            let shm = Path::new("/dev/shm");
            let parent = if shm.is_dir() {
                shm.to_path_buf()
            } else {
                std::env::temp_dir()
            };
            tempfile::Builder::new()
                .prefix("balancebot-fuzz-")
                .tempdir_in(parent)
                .expect("scratch folder")
        });
        f(dir.path())
    })
}

/// `sim --controller open-loop --input-csv` on `data`: the table is refused in one line or
/// parsed into finite, strictly increasing times, and then runs; the trajectory reader takes
/// the same text without panicking.
pub fn input_csv(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    match Trajectory::from_csv(&text, "fuzz.csv") {
        Ok(trajectory) => assert!(trajectory.samples.iter().all(|s| s.time_s.is_finite())),
        Err(error) => one_line(&error),
    }
    match parse_input_csv(&text, "fuzz.csv") {
        Ok(rows) => {
            assert!(!rows.is_empty());
            assert!(rows.iter().all(|(t, v)| t.is_finite() && v.is_finite()));
            assert!(rows.windows(2).all(|w| w[1].0 > w[0].0));
            OPEN_LOOP.with(|setup| {
                let run = scenario::execute(setup, None, Some(&rows));
                match run {
                    Ok(run) => assert_eq!(run.trajectory.samples.len(), rows.len()),
                    Err(error) => one_line(&error),
                }
            });
        }
        Err(error) => one_line(&error),
    }
}

/// Loads a configuration: `data` up to its first NUL is a `--params-file`, the lines after it
/// `-p NODE.KEY:=VALUE` overrides. An accepted one runs (its duration capped at
/// [`RUN_CAP_S`]); a refused one gets one line.
pub fn setup_load(data: &[u8]) {
    let (file, overrides) = match data.iter().position(|&b| b == 0) {
        Some(split) => (&data[..split], &data[split + 1..]),
        None => (data, &[][..]),
    };
    let overrides: Vec<String> = String::from_utf8_lossy(overrides)
        .lines()
        .take(16)
        .map(str::to_string)
        .collect();
    with_scratch(|dir| {
        let path = dir.join("params.yaml");
        std::fs::write(&path, file).expect("scratch write");
        let choices = Choices {
            params_files: vec![path],
            overrides,
            ..Choices::default()
        };
        match setup::load(&choices) {
            Ok(setup) => run_capped(setup),
            Err(error) => one_line(&error.to_string()),
        }
    });
}

/// Runs an accepted configuration with its own strategy for at most [`RUN_CAP_S`].
pub fn run_capped(mut setup: Setup) {
    setup.run.duration_s = setup.run.duration_s.min(RUN_CAP_S);
    let strategy = setup.controller.strategy;
    match scenario::execute(&setup, Some(strategy), None) {
        Ok(run) => assert!(!run.trajectory.samples.is_empty()),
        Err(error) => one_line(&error),
    }
}

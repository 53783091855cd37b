//! `sim` in memory that does not grow with the run's length (issue 15): the samples go to the
//! CSV and the bag as they are made, and a run too long to keep is measured by running its
//! deterministic loop again (`scenario::execute_streamed`).

use balancebot::scenario;
use balancebot::setup::{self, Choices};
use controller::Strategy;
use std::process::Command;

fn setup_of(overrides: &[&str]) -> setup::Setup {
    setup::load(&Choices {
        overrides: overrides.iter().map(|s| s.to_string()).collect(),
        ..Choices::default()
    })
    .unwrap()
}

#[test]
fn streamed_metrics_equal_the_kept_trajectorys_bit_for_bit() {
    let setup = setup_of(&["balancebot.duration_s:=12"]);
    for strategy in controller::registry::strategies() {
        let kept = scenario::execute(&setup, Some(strategy), None).unwrap();
        for keep in [0, 5_000, scenario::STREAMED_KEEP_SAMPLES] {
            let mut rows = Vec::new();
            let streamed =
                scenario::execute_streamed(&setup, Some(strategy), None, keep, &mut |s| {
                    rows.push(*s);
                    Ok(())
                })
                .unwrap();
            assert_eq!(rows, kept.trajectory.samples, "{strategy} keep {keep}");
            assert_eq!(streamed.metrics, kept.metrics, "{strategy} keep {keep}");
            assert!(streamed.trajectory.samples.is_empty());
        }
    }
}

#[test]
fn a_run_without_a_metrics_window_is_reported_when_streamed_too() {
    // ends before the paper push's onset at 1 s
    let setup = setup_of(&["balancebot.duration_s:=0.5"]);
    let strategy = Strategy::parse("lqr").unwrap();
    let kept = scenario::execute(&setup, Some(strategy), None).unwrap();
    let streamed =
        scenario::execute_streamed(&setup, Some(strategy), None, 0, &mut |_| Ok(())).unwrap();
    assert!(kept.metrics.is_err());
    assert_eq!(streamed.metrics, kept.metrics);
}

#[test]
fn a_sink_error_stops_the_run_and_is_returned() {
    let setup = setup_of(&[]);
    let strategy = Strategy::parse("pd").unwrap();
    let mut count = 0;
    let error = scenario::execute_streamed(&setup, Some(strategy), None, 0, &mut |_| {
        count += 1;
        if count == 100 {
            Err("out.csv: No space left on device".to_string())
        } else {
            Ok(())
        }
    })
    .unwrap_err();
    assert_eq!(error, "out.csv: No space left on device");
    assert_eq!(count, 100);
}

/// Peak RSS of the waited-for children so far, KB (`getrusage(RUSAGE_CHILDREN)`: the largest
/// child's, so children must run from the smallest up).
fn children_max_rss_kb() -> i64 {
    // SAFETY: getrusage writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    assert_eq!(
        unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) },
        0
    );
    usage.ru_maxrss
}

#[test]
fn sim_memory_does_not_grow_with_the_run_length() {
    let dir = tempfile::tempdir().unwrap();
    let mut peaks = Vec::new();
    let mut rows = Vec::new();
    // 20 s is kept and measured in memory; 2000 s (2·10⁶ samples, 140 MB as a kept
    // trajectory and 130 MB more as a CSV text) is streamed
    for duration in ["20", "2000"] {
        let csv = dir.path().join(format!("{duration}.csv"));
        let bag = dir.path().join(format!("{duration}-bag"));
        let out = Command::new(env!("CARGO_BIN_EXE_balancebot"))
            .args(["sim", "--controller", "lqr", "--format", "json"])
            .args(["-p", &format!("balancebot.duration_s:={duration}")])
            .arg("--output-csv")
            .arg(&csv)
            .arg("--bag")
            .arg(&bag)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        peaks.push(children_max_rss_kb());
        let text = std::fs::read_to_string(&csv).unwrap();
        rows.push(text.lines().count() - 1);
        // the last row is the end of the run
        let last = text.lines().last().unwrap();
        assert!(last.starts_with(&format!("{duration},")), "{last}");
        assert!(bag.join("metadata.yaml").is_file());
    }
    assert_eq!(rows, [20_001, 2_000_001]);
    let (short_kb, long_kb) = (peaks[0], peaks[1]);
    eprintln!("peak RSS: 20 s {short_kb} KB, 2000 s {long_kb} KB");
    assert!(
        long_kb < short_kb + 20 * 1024,
        "2000 s took {long_kb} KB, 20 s {short_kb} KB"
    );
}

#[test]
fn compare_refuses_a_run_too_long_to_keep_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_balancebot"))
        .args(["compare", "--in-process", "--out"])
        .arg(dir.path().join("report"))
        .args(["-p", "balancebot.duration_s:=1e5"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("'balancebot.duration_s'")
            && stderr.contains("at most 2000000 control periods per controller (2000 s"),
        "{stderr}"
    );
}

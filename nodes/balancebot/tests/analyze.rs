//! `sim --bag`, `bag info`, `bag recover` and `analyze` through the binary.

use std::path::{Path, PathBuf};
use std::process::Command;

fn balancebot(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_balancebot"))
        .args(args)
        .output()
        .expect("runs")
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/rosbag2-jazzy")
}

#[test]
fn analyze_of_a_recorded_sim_matches_sim_metrics() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("run");
    let bag_text = bag.to_str().unwrap();
    let sim = balancebot(&["sim", "--format", "json", "--bag", bag_text]);
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let analyzed = balancebot(&["analyze", "--format", "json", bag_text]);
    assert!(
        analyzed.status.success(),
        "{}",
        String::from_utf8_lossy(&analyzed.stderr)
    );
    let rows: serde_json::Value = serde_json::from_slice(&analyzed.stdout).unwrap();
    let theta = rows
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["signal"] == "theta")
        .unwrap();
    assert_eq!(theta["controller"], "lqr");
    assert_eq!(theta["units"], "rad");
    let sim_json: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    let mut sim_rises = Vec::new();
    collect(&sim_json, "rise_time_s", &mut sim_rises);
    let rise = theta["rise_time_s"].as_f64().unwrap();
    // Bag stamps are whole nanoseconds, so times agree to rounding.
    assert!(
        sim_rises.iter().any(|r| (r - rise).abs() < 1e-9),
        "rise {rise} not among {sim_rises:?}"
    );
    let info = balancebot(&["bag", "info", bag_text]);
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(
        info.contains("| /state | balancebot_msgs/msg/StateEstimate | 10001 |"),
        "{info}"
    );
}

fn collect(value: &serde_json::Value, key: &str, out: &mut Vec<f64>) {
    match value {
        serde_json::Value::Object(map) => {
            for (k, v) in map {
                if k == key
                    && let Some(x) = v.as_f64()
                {
                    out.push(x);
                }
                collect(v, key, out);
            }
        }
        serde_json::Value::Array(items) => items.iter().for_each(|v| collect(v, key, out)),
        _ => {}
    }
}

#[test]
fn every_fixture_lists_its_topics() {
    for entry in std::fs::read_dir(fixtures()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "md") {
            continue;
        }
        let out = balancebot(&["bag", "info", path.to_str().unwrap()]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let out = balancebot(&["analyze", path.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(stderr.contains("it has:"), "{stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    }
}

#[test]
fn bad_files_fail_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let junk = tmp.path().join("junk.mcap");
    std::fs::write(&junk, b"0123456789abcdef").unwrap();
    let bag = tmp.path().join("whole");
    assert!(
        balancebot(&["sim", "--bag", bag.to_str().unwrap()])
            .status
            .success()
    );
    let bytes = std::fs::read(bag.join("whole_0.mcap")).unwrap();
    let cut = tmp.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    for (path, problem) in [
        (&empty, "zero-length"),
        (&junk, "wrong magic"),
        (&cut, "truncated"),
    ] {
        for args in [vec!["analyze"], vec!["bag", "info"]] {
            let mut args = args.clone();
            args.push(path.to_str().unwrap());
            let out = balancebot(&args);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success());
            assert!(
                stderr.contains(problem) && stderr.contains(path.to_str().unwrap()),
                "{stderr}"
            );
            assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
            assert!(!stderr.contains("panicked"));
        }
    }
    let out = balancebot(&["bag", "recover", cut.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("recovered"), "{stdout}");
    let recovered = tmp.path().join("cut-recovered");
    assert!(
        balancebot(&["bag", "info", recovered.to_str().unwrap()])
            .status
            .success()
    );
}

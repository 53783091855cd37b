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
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/rosbag2-jazzy")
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

/// The in-memory reading analyze did before it streamed: all samples, stably sorted by stamp,
/// times from the earliest stamp of any signal, of equal times the last message.
fn in_memory_series(samples: &[(i64, f64)], origin_ns: i64) -> (Vec<f64>, Vec<f64>) {
    let mut sorted = samples.to_vec();
    sorted.sort_by_key(|(t, _)| *t);
    let (mut t, mut y) = (Vec::new(), Vec::<f64>::new());
    for (time_ns, value) in sorted {
        let time_s = (time_ns - origin_ns) as f64 * 1e-9;
        if t.last() == Some(&time_s) {
            *y.last_mut().unwrap() = value;
        } else {
            t.push(time_s);
            y.push(value);
        }
    }
    (t, y)
}

fn metric_bits(value: serde_json::Value) -> Vec<(String, Option<u64>)> {
    value
        .as_object()
        .unwrap()
        .iter()
        .filter(|(name, _)| *name != "options")
        .map(|(name, v)| (name.clone(), v.as_f64().map(f64::to_bits)))
        .collect()
}

#[test]
fn streamed_analyze_equals_the_in_memory_metrics_on_long_and_unordered_signals() {
    use balancebot::analyze::{AnalyzeOptions, analyze_bag};
    use balancebot::metrics::{ResponseOptions, response_metrics, voltage_metrics};
    use balancebot_msgs::builtin_interfaces::Time;
    use balancebot_msgs::std_msgs::Header;
    use balancebot_msgs::{RosMessage, StateEstimate, VoltageCommand, cdr};
    use rosbag::{BagWriter, TopicSpec, WriterOptions, qos::Qos};

    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("long");
    let mut writer = BagWriter::create(&bag, WriterOptions::default()).unwrap();
    let spec = |name: &str, type_name: &str| {
        let schema = balancebot_msgs::ros2msg_schema(type_name).unwrap();
        TopicSpec::new(name, type_name, &schema, &[Qos::reliable()]).unwrap()
    };
    let state = writer
        .add_topic(spec("/state", StateEstimate::TYPE_NAME))
        .unwrap();
    let voltage = writer
        .add_topic(spec("/voltage_command", VoltageCommand::TYPE_NAME))
        .unwrap();
    // /state: in stamp order, > 2 spill buffers long, with re-sent stamps whose second copy
    // differs (the last one wins); /voltage_command: stamps swapped in pairs (sorted in memory)
    let count = 150_001_i64;
    let start_ns = 5_000_000_123_i64;
    let (mut tilt, mut position, mut volts) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..count {
        let stamp_ns = start_ns + 1_000_000 * k;
        let t_s = k as f64 * 1e-3;
        let copies = if k % 9973 == 0 { 2 } else { 1 };
        for copy in 0..copies {
            let message = StateEstimate {
                header: Header::new(Time::from_nanos(stamp_ns).unwrap(), "base_link"),
                position: 0.05 * (-t_s / 20.0).exp() * (0.7 * t_s).sin() + copy as f64 * 1e-3,
                velocity: 0.0,
                tilt: 0.1 * (-t_s / 30.0).exp() * (1.3 * t_s).sin() - copy as f64 * 1e-3,
                tilt_rate: 0.0,
            };
            tilt.push((stamp_ns, message.tilt));
            position.push((stamp_ns, message.position));
            let data = cdr::encode(&message).unwrap();
            writer
                .write(state, stamp_ns as u64, stamp_ns as u64, &data)
                .unwrap();
        }
        let swapped_ns = start_ns - 500_000 + 1_000_000 * (k ^ 1);
        let command = VoltageCommand {
            header: Header::new(Time::from_nanos(swapped_ns).unwrap(), ""),
            voltage: 12.0 * (0.01 * swapped_ns as f64 * 1e-6).cos() * (-t_s / 50.0).exp(),
            saturated: false,
        };
        volts.push((swapped_ns, command.voltage));
        let data = cdr::encode(&command).unwrap();
        writer
            .write(voltage, stamp_ns as u64, stamp_ns as u64, &data)
            .unwrap();
    }
    writer.finish().unwrap();

    let results = analyze_bag(&bag, &AnalyzeOptions::default()).unwrap();
    let origin_ns = [&tilt, &position, &volts]
        .iter()
        .flat_map(|s| s.iter().map(|(t, _)| *t))
        .min()
        .unwrap();
    let response = ResponseOptions::default();
    for result in &results {
        let (expected, length) = match result.signal.as_str() {
            "theta" | "x" => {
                let series = if result.signal == "theta" {
                    &tilt
                } else {
                    &position
                };
                let (t, y) = in_memory_series(series, origin_ns);
                let metrics = response_metrics(&t, &y, &response).unwrap();
                (serde_json::to_value(metrics).unwrap(), t.len())
            }
            "voltage" => {
                let (t, v) = in_memory_series(&volts, origin_ns);
                let metrics = voltage_metrics(&t, &v, None).unwrap();
                (serde_json::to_value(metrics).unwrap(), t.len())
            }
            other => panic!("unexpected signal {other}"),
        };
        assert_eq!(result.samples, length, "{}", result.signal);
        let got: Vec<(String, Option<u64>)> = result
            .metrics
            .iter()
            .map(|(name, v)| (name.clone(), v.map(f64::to_bits)))
            .collect();
        assert_eq!(got, metric_bits(expected), "{}", result.signal);
    }
    assert_eq!(results.len(), 3);
    assert_eq!(
        results[0].samples, count as usize,
        "re-sent stamps count once"
    );
}

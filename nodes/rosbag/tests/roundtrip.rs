//! Written bags read back; corrupted files give one-line errors; killed recordings recover.

use rosbag::cdr::{CdrWriter, FieldExtractor};
use rosbag::msgdef::Schema;
use rosbag::qos::Qos;
use rosbag::recover::recover;
use rosbag::{Bag, BagWriter, Problem, TopicSpec, WriterOptions};
use std::time::Duration;

const FLOAT64: &str = "float64 data\n";

fn float_message(value: f64) -> Vec<u8> {
    let mut writer = CdrWriter::new();
    writer.f64(value);
    writer.into_bytes()
}

fn write_bag(dir: &std::path::Path, messages: u64, options: WriterOptions) -> rosbag::BagSummary {
    let mut writer = BagWriter::create(dir, options).unwrap();
    let a = writer
        .add_topic(
            TopicSpec::new("/a", "std_msgs/msg/Float64", FLOAT64, &[Qos::reliable()]).unwrap(),
        )
        .unwrap();
    let b = writer
        .add_topic(
            TopicSpec::new("/b", "std_msgs/msg/Float64", FLOAT64, &[Qos::best_effort()]).unwrap(),
        )
        .unwrap();
    writer
        .add_metadata(
            "balancebot",
            [("controller".to_string(), "lqr".to_string())].into(),
        )
        .unwrap();
    for i in 0..messages {
        let topic = if i % 3 == 0 { b } else { a };
        writer
            .write(topic, 1_000 + i * 1_000_000, i, &float_message(i as f64))
            .unwrap();
    }
    writer.finish().unwrap()
}

#[test]
fn round_trip_counts_values_and_metadata() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run1");
    let summary = write_bag(&dir, 3000, WriterOptions::default());
    assert_eq!(summary.message_count, 3000);
    assert!(dir.join("metadata.yaml").is_file());
    let bag = Bag::open(&dir).unwrap();
    let contents = bag.contents().unwrap();
    let counts: Vec<(String, u64)> = contents
        .topics
        .iter()
        .map(|t| (t.name.clone(), t.message_count))
        .collect();
    assert_eq!(counts, vec![("/a".into(), 2000), ("/b".into(), 1000)]);
    assert!(contents.metadata.iter().any(|m| m.name == "balancebot"));
    let rosbag2 = contents
        .metadata
        .iter()
        .find(|m| m.name == "rosbag2")
        .unwrap();
    assert!(rosbag2.entries["serialized_metadata"].contains("version: 9"));
    let schema = Schema::parse("std_msgs/msg/Float64", FLOAT64).unwrap();
    let data = FieldExtractor::new(&schema, "data").unwrap();
    let mut sum = 0.0;
    let read = bag
        .read(|_, message| {
            sum += data.extract(message.data).map_err(|e| e.to_string())?;
            Ok(())
        })
        .unwrap();
    assert_eq!(read.message_count, 3000);
    assert_eq!(sum, (0..3000).map(|i| i as f64).sum::<f64>());
    // The bare file opens too.
    assert_eq!(
        Bag::open(dir.join("run1_0.mcap"))
            .unwrap()
            .contents()
            .unwrap()
            .message_count,
        3000
    );
}

#[test]
fn splitting_by_size_keeps_every_message() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("split");
    let options = WriterOptions {
        max_file_bytes: Some(4_000),
        ..WriterOptions::default()
    };
    let summary = write_bag(&dir, 2000, options);
    assert!(summary.files.len() > 3, "{:?}", summary.files);
    let contents = Bag::open(&dir).unwrap().contents().unwrap();
    assert_eq!(contents.message_count, 2000);
    assert!(
        contents
            .metadata
            .iter()
            .filter(|m| m.name == "balancebot")
            .count()
            >= 3
    );
}

fn problem_of(path: &std::path::Path) -> (Problem, String) {
    let error = Bag::open(path).and_then(|b| b.contents()).unwrap_err();
    let line = error.to_string();
    assert!(!line.contains('\n'), "{line}");
    assert!(line.contains(&path.display().to_string()), "{line}");
    (error.problem, line)
}

#[test]
fn bad_files_give_one_line_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    assert_eq!(problem_of(&empty).0, Problem::ZeroLength);
    let text = tmp.path().join("text.mcap");
    std::fs::write(&text, b"hello, not a bag at all").unwrap();
    assert_eq!(problem_of(&text).0, Problem::WrongMagic);
    let folder = tmp.path().join("folder");
    std::fs::create_dir(&folder).unwrap();
    assert!(matches!(problem_of(&folder).0, Problem::NotABag(_)));
    let missing = tmp.path().join("missing");
    assert!(matches!(problem_of(&missing).0, Problem::Io(_)));
    let bad_yaml = tmp.path().join("bad_yaml");
    std::fs::create_dir(&bad_yaml).unwrap();
    std::fs::write(
        bad_yaml.join("metadata.yaml"),
        "rosbag2_bagfile_information: [",
    )
    .unwrap();
    let error = Bag::open(&bad_yaml).unwrap_err();
    assert!(matches!(error.problem, Problem::BadMetadata(_)), "{error}");

    let dir = tmp.path().join("whole");
    write_bag(&dir, 500, WriterOptions::default());
    let bytes = std::fs::read(dir.join("whole_0.mcap")).unwrap();
    for cut in [9, 100, bytes.len() / 2, bytes.len() - 1] {
        let truncated = tmp.path().join(format!("cut{cut}.mcap"));
        std::fs::write(&truncated, &bytes[..cut]).unwrap();
        let (problem, line) = problem_of(&truncated);
        assert!(matches!(problem, Problem::Truncated(_)), "{line}");
    }
}

/// Writes a bag flushing every `flush_every` messages and returns the bytes of its file before
/// `finish` (what a killed recorder leaves) plus the offsets at which each flush ended.
fn killed_recording(flush_every: u64, messages: u64) -> (Vec<u8>, Vec<(usize, u64)>) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("killed");
    let options = WriterOptions {
        flush_every_messages: flush_every,
        flush_interval: Duration::from_secs(3600),
        ..WriterOptions::default()
    };
    let mut writer = BagWriter::create(&dir, options).unwrap();
    let a = writer
        .add_topic(
            TopicSpec::new("/a", "std_msgs/msg/Float64", FLOAT64, &[Qos::reliable()]).unwrap(),
        )
        .unwrap();
    let file = dir.join("killed_0.mcap");
    let mut flush_points = Vec::new();
    for i in 0..messages {
        writer.write(a, i, i, &float_message(i as f64)).unwrap();
        if (i + 1) % flush_every == 0 {
            flush_points.push((std::fs::metadata(&file).unwrap().len() as usize, i + 1));
        }
    }
    let bytes = std::fs::read(&file).unwrap();
    std::mem::forget(writer); // as if killed: no summary, no metadata.yaml
    (bytes, flush_points)
}

#[test]
fn recover_keeps_every_message_of_complete_chunks() {
    let (bytes, flush_points) = killed_recording(100, 1050);
    assert_eq!(flush_points.len(), 10);
    let tmp = tempfile::tempdir().unwrap();
    for (index, &(end, _)) in flush_points.iter().enumerate() {
        for cut in [end, end + 7, end + 40] {
            if cut > bytes.len() {
                continue;
            }
            // A cut at exactly a flush point keeps that chunk; a cut after it keeps it too.
            let expected = flush_points[index].1;
            let input = tmp.path().join(format!("in_{cut}.mcap"));
            std::fs::write(&input, &bytes[..cut]).unwrap();
            let output = tmp.path().join(format!("out_{cut}"));
            let report = recover(&input, &output).unwrap();
            assert_eq!(report.messages, expected, "cut at {cut}");
            let contents = Bag::open(&output).unwrap().contents().unwrap();
            assert_eq!(contents.message_count, expected);
        }
    }
    // A cut before the first chunk ends saves nothing but still gives a valid, empty bag.
    let input = tmp.path().join("early.mcap");
    std::fs::write(&input, &bytes[..30]).unwrap();
    let report = recover(&input, &tmp.path().join("early-out")).unwrap();
    assert_eq!(report.messages, 0);
}

#[test]
fn recover_of_a_complete_bag_copies_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("whole");
    write_bag(&dir, 777, WriterOptions::default());
    let report = recover(&dir, &tmp.path().join("copy")).unwrap();
    assert_eq!(report.messages, 777);
    let contents = Bag::open(tmp.path().join("copy"))
        .unwrap()
        .contents()
        .unwrap();
    assert!(contents.metadata.iter().any(|m| m.name == "balancebot"));
}

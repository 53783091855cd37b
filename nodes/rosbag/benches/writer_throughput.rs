//! Benchmark: the recorder's writing path in-process — [`rosbag::BagWriter`] against the bare
//! `mcap` crate writer with the same settings (zstd on the calling thread, 768 KiB chunks) —
//! writing the same ~100-byte CDR messages, as messages/s.
//!
//! `cargo bench -p rosbag --bench writer_throughput [-- --messages 1000000 --runs 7]`
//!
//! The messages are encoded before timing (what is measured is the writer, not the encoder):
//! a `StateEstimate`-shaped sample (header with a 49-character frame id, four float64 that
//! change every message) of exactly 100 bytes with its CDR header. Runs alternate writer, bare,
//! writer, bare, … in one process so that both see the same machine load; each run writes a
//! fresh file into a temporary folder and is timed to the end of `finish()` (summary, indexes
//! and, for the bag, metadata.yaml). Reported: the median of each and the ratio of medians.

use rosbag::cdr::CdrWriter;
use rosbag::qos::Qos;
use rosbag::{BagWriter, TopicSpec, WriterOptions};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::Instant;

const TYPE_NAME: &str = "balancebot_msgs/msg/StateEstimate";
const SCHEMA: &str = "std_msgs/Header header\nfloat64 position\nfloat64 velocity\nfloat64 tilt\nfloat64 tilt_rate\n\
================================================================================\n\
MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
================================================================================\n\
MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
const FRAME_ID: &str = "base_link/benchmark/frame/padding/to/100/bytes/x";

fn messages(count: usize) -> Vec<Vec<u8>> {
    (0..count)
        .map(|k| {
            let t_s = k as f64 * 1e-4;
            let mut writer = CdrWriter::new();
            writer
                .time(k as i64 * 100_000)
                .string(FRAME_ID)
                .f64((0.3 * t_s).sin())
                .f64((0.3 * t_s).cos())
                .f64(0.1 * (-t_s).exp() * (4.0 * t_s).sin())
                .f64(0.4 * (-t_s).exp() * (4.0 * t_s).cos());
            writer.into_bytes()
        })
        .collect()
}

fn bag_writer(dir: &Path, data: &[Vec<u8>]) -> f64 {
    let start = Instant::now();
    let mut writer = BagWriter::create(dir, WriterOptions::default()).expect("bag");
    let spec = TopicSpec::new("/state", TYPE_NAME, SCHEMA, &[Qos::reliable()]).expect("spec");
    let topic = writer.add_topic(spec).expect("topic");
    for (k, message) in data.iter().enumerate() {
        let time = k as u64 * 100_000;
        writer.write(topic, time, time, message).expect("write");
    }
    let summary = writer.finish().expect("finish");
    assert_eq!(summary.message_count, data.len() as u64);
    start.elapsed().as_secs_f64()
}

fn bare_mcap(path: &Path, data: &[Vec<u8>]) -> f64 {
    let start = Instant::now();
    let file = File::create(path).expect("file");
    let options = WriterOptions::default();
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .chunk_size(Some(options.chunk_size))
        .create(BufWriter::with_capacity(1 << 16, file))
        .expect("mcap writer");
    let schema = writer
        .add_schema(TYPE_NAME, "ros2msg", SCHEMA.as_bytes())
        .expect("schema");
    let channel = writer
        .add_channel(schema, "/state", "cdr", &BTreeMap::new())
        .expect("channel");
    for (k, message) in data.iter().enumerate() {
        let time = k as u64 * 100_000;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: 0,
            log_time: time,
            publish_time: time,
        };
        writer
            .write_to_known_channel(&header, message)
            .expect("write");
    }
    writer.finish().expect("finish");
    start.elapsed().as_secs_f64()
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

fn main() {
    let mut count = 1_000_000;
    let mut runs = 7;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--messages" => count = args.next().and_then(|n| n.parse().ok()).expect("N"),
            "--runs" => runs = args.next().and_then(|n| n.parse().ok()).expect("N"),
            _ => {} // cargo bench passes --bench
        }
    }
    let data = messages(count);
    assert!(data.iter().all(|m| m.len() == 100), "100-byte messages");
    let scratch = tempfile::tempdir().expect("scratch folder");
    let (mut ours, mut bare) = (Vec::new(), Vec::new());
    for run in 0..runs + 1 {
        let bag = scratch.path().join(format!("bag-{run}"));
        let file = scratch.path().join(format!("bare-{run}.mcap"));
        let (a, b) = (bag_writer(&bag, &data), bare_mcap(&file, &data));
        let _ = std::fs::remove_dir_all(&bag);
        let _ = std::fs::remove_file(&file);
        // the first pair warms the page cache and the allocator
        if run > 0 {
            ours.push(count as f64 / a);
            bare.push(count as f64 / b);
        }
    }
    let (ours_median, bare_median) = (median(ours.clone()), median(bare.clone()));
    println!("{count} messages of 100 B per run, {runs} runs each, alternating");
    println!("| writer | median msg/s | min | max |");
    println!("|---|---|---|---|");
    for (name, values, m) in [
        ("rosbag BagWriter", &ours, ours_median),
        ("bare mcap::Writer", &bare, bare_median),
    ] {
        let min = values.iter().copied().fold(f64::INFINITY, f64::min);
        let max = values.iter().copied().fold(0.0, f64::max);
        println!("| {name} | {m:.0} | {min:.0} | {max:.0} |");
    }
    println!(
        "ratio BagWriter / bare mcap (medians): {:.3}",
        ours_median / bare_median
    );
}

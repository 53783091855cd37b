//! Benchmark: `balancebot analyze` on generated bags of about 100 MB and 1 GB — messages/s and
//! peak RSS of the process — to show the throughput and that memory does not grow with the bag.
//!
//! `cargo bench -p balancebot --bench analyze_throughput [-- --runs 3 --dir DIR --keep]`
//!
//! Each bag holds `/state` (StateEstimate) and `/voltage_command` (VoltageCommand) at 1 kHz
//! sim time, written by rosbag's `BagWriter` with the recorder's defaults (zstd, 768 KiB
//! chunks); the values are a decaying oscillation plus deterministic noise, so chunks compress
//! about as a real run's do and every metric has something to find. The bags go to a temporary
//! folder (or `--dir`) and are deleted afterwards unless `--keep`. Each analyze run is timed
//! from process start to exit; peak RSS is the child's `ru_maxrss` as `/usr/bin/time -v`
//! reports it. Figures are medians over `--runs` runs; the page cache is warm (the bag was just
//! written, or read by the previous run).

use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::std_msgs::Header;
use balancebot_msgs::{RosMessage, StateEstimate, VoltageCommand, cdr};
use rosbag::qos::Qos;
use rosbag::{BagWriter, TopicSpec, WriterOptions};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// Messages per generated MB, measured on a small calibration bag.
fn calibrate(dir: &Path) -> f64 {
    let bag = dir.join("calibration");
    let messages = 200_000;
    write_bag(&bag, messages);
    let bytes = bag_bytes(&bag);
    let _ = std::fs::remove_dir_all(&bag);
    messages as f64 / (bytes as f64 / 1e6)
}

fn bag_bytes(bag: &Path) -> u64 {
    std::fs::read_dir(bag)
        .expect("bag folder")
        .filter_map(|e| e.ok())
        .filter_map(|e| e.metadata().ok())
        .map(|m| m.len())
        .sum()
}

fn spec<T: RosMessage>(name: &str) -> TopicSpec {
    let schema = balancebot_msgs::ros2msg_schema(T::TYPE_NAME).expect("schema");
    TopicSpec::new(name, T::TYPE_NAME, &schema, &[Qos::reliable()]).expect("topic spec")
}

/// Writes `messages` messages, half `/state`, half `/voltage_command`.
fn write_bag(bag: &Path, messages: u64) {
    let mut writer = BagWriter::create(bag, WriterOptions::default()).expect("bag writer");
    let state = writer.add_topic(spec::<StateEstimate>("/state")).unwrap();
    let voltage = writer
        .add_topic(spec::<VoltageCommand>("/voltage_command"))
        .unwrap();
    let mut noise: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next_noise = || {
        noise ^= noise << 13;
        noise ^= noise >> 7;
        noise ^= noise << 17;
        (noise >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for k in 0..messages / 2 {
        let stamp_ns = 1_000_000 * k as i64;
        let t_s = k as f64 * 1e-3;
        let decay = (-t_s / 3.0).exp();
        let header = Header::new(Time::from_nanos(stamp_ns).unwrap(), "base_link");
        let message = StateEstimate {
            header: header.clone(),
            position: 0.05 * decay * (2.0 * t_s).sin() + 1e-4 * next_noise(),
            velocity: 0.1 * decay * (2.0 * t_s).cos() + 1e-4 * next_noise(),
            tilt: 0.1 * decay * (4.0 * t_s).sin() + 1e-5 * next_noise(),
            tilt_rate: 0.4 * decay * (4.0 * t_s).cos() + 1e-4 * next_noise(),
        };
        let time = stamp_ns as u64;
        writer
            .write(state, time, time, &cdr::encode(&message).unwrap())
            .unwrap();
        let command = VoltageCommand {
            header,
            voltage: 6.0 * decay * (4.0 * t_s).cos() + 1e-3 * next_noise(),
            saturated: false,
        };
        writer
            .write(voltage, time, time, &cdr::encode(&command).unwrap())
            .unwrap();
    }
    writer.finish().expect("bag finishes");
}

/// Wall time (s) and peak RSS (kB) of one `balancebot analyze` run.
fn analyze_once(bag: &Path) -> (f64, u64) {
    let start = Instant::now();
    let out = Command::new("/usr/bin/time")
        .arg("-v")
        .arg(env!("CARGO_BIN_EXE_balancebot"))
        .args(["analyze", "--format", "json"])
        .arg(bag)
        .output()
        .expect("/usr/bin/time runs");
    let wall_s = start.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "analyze failed: {stderr}");
    let rss_kb = stderr
        .lines()
        .find_map(|l| {
            l.trim()
                .strip_prefix("Maximum resident set size (kbytes): ")
        })
        .and_then(|v| v.trim().parse().ok())
        .expect("/usr/bin/time -v prints the maximum resident set size");
    (wall_s, rss_kb)
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

fn main() {
    let mut runs = 3;
    let mut dir: Option<PathBuf> = None;
    let mut keep = false;
    let mut sizes_mb = vec![100.0, 1000.0];
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--runs" => runs = args.next().and_then(|n| n.parse().ok()).expect("--runs N"),
            "--dir" => dir = Some(PathBuf::from(args.next().expect("--dir DIR"))),
            "--keep" => keep = true,
            "--sizes-mb" => {
                sizes_mb = args
                    .next()
                    .expect("--sizes-mb A,B")
                    .split(',')
                    .map(|v| v.parse().expect("a size in MB"))
                    .collect()
            }
            _ => {} // cargo bench passes --bench
        }
    }
    let scratch = tempfile::Builder::new()
        .prefix("balancebot-analyze-bench-")
        .tempdir_in(dir.unwrap_or_else(std::env::temp_dir))
        .expect("scratch folder");
    let per_mb = calibrate(scratch.path());
    println!("calibration: {per_mb:.0} messages per MB of bag");
    println!(
        "| bag | messages | MB | runs | median s | messages/s (median) | peak RSS MB (median, max) |"
    );
    println!("|---|---|---|---|---|---|---|");
    for size_mb in sizes_mb {
        let bag = scratch.path().join(format!("bag-{size_mb}mb"));
        let messages = ((per_mb * size_mb) as u64) & !1;
        let start = Instant::now();
        write_bag(&bag, messages);
        let write_s = start.elapsed().as_secs_f64();
        let mb = bag_bytes(&bag) as f64 / 1e6;
        eprintln!(
            "wrote {} ({messages} messages, {mb:.0} MB) in {write_s:.1} s",
            bag.display()
        );
        let (walls, rss): (Vec<f64>, Vec<f64>) = (0..runs)
            .map(|_| {
                let (wall_s, rss_kb) = analyze_once(&bag);
                (wall_s, rss_kb as f64 / 1024.0)
            })
            .unzip();
        let wall_s = median(walls);
        let max_rss = rss.iter().copied().fold(0.0, f64::max);
        println!(
            "| {size_mb} MB | {messages} | {mb:.0} | {runs} | {wall_s:.2} | {:.0} | {:.1}, {max_rss:.1} |",
            messages as f64 / wall_s,
            median(rss),
        );
        if keep {
            println!("kept {}", bag.display());
        } else {
            let _ = std::fs::remove_dir_all(&bag);
        }
    }
    if keep {
        std::mem::forget(scratch);
    }
}

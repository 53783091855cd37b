//! `balancebot analyze`: response metrics of θ(t), x(t) and V(t) read from rosbag2 bags (ours or
//! `ros2 bag record`'s), decoded with each bag's own schemas in one streaming pass.
//!
//! Memory stays bounded whatever the bag's size: the pass over the bag keeps each signal's
//! `(stamp, value)` pairs in a [`SampleStore`] (a small buffer, then an anonymous temporary
//! file), and the metrics read those back in two streamed passes
//! ([`metrics::response_metrics_streamed`]). Only a signal whose stamps go backwards in the bag
//! is loaded whole, to be sorted.

use crate::metrics::{self, ResponseOptions, SampleSource};
use crate::report::Format;
use rosbag::Bag;
use rosbag::cdr::FieldExtractor;
use rosbag::msgdef::Schema;
use serde_json::{Map, Value as Json, json};
use std::collections::HashMap;
use std::fmt::Write as _;
use std::fs::File;
use std::io::{self, Write as _};
use std::os::unix::fs::FileExt as _;
use std::path::{Path, PathBuf};

/// Which metrics a signal gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SignalKind {
    /// Disturbance response about 0 ([`metrics::response_metrics`]).
    Response,
    /// Control effort ([`metrics::voltage_metrics`]).
    Voltage,
}

/// A signal to pull out of a bag: `topic` and a field path, or `pitch` for the pitch angle of
/// a `sensor_msgs/msg/Imu`-like `orientation` quaternion.
#[derive(Clone, Debug, PartialEq)]
pub struct SignalSpec {
    pub name: String,
    pub units: String,
    pub topic: String,
    pub field: String,
    pub kind: SignalKind,
}

impl SignalSpec {
    /// Parses `TOPIC:FIELD` (e.g. `/state:tilt`, `/imu:pitch`).
    pub fn parse(name: &str, units: &str, kind: SignalKind, text: &str) -> Result<Self, String> {
        let (topic, field) = text
            .rsplit_once(':')
            .filter(|(t, f)| !t.is_empty() && !f.is_empty())
            .ok_or_else(|| {
                format!("--{name} wants TOPIC:FIELD, e.g. /state:tilt (got `{text}`)")
            })?;
        Ok(Self {
            name: name.to_string(),
            units: units.to_string(),
            topic: topic.to_string(),
            field: field.to_string(),
            kind,
        })
    }
}

/// Where sample times come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TimeSource {
    /// The message's `header.stamp` (log time for messages without a header).
    Header,
    /// The bag's log (receive) time.
    Log,
}

/// Options of an analysis.
#[derive(Clone, Debug)]
pub struct AnalyzeOptions {
    pub signals: Vec<SignalSpec>,
    pub time: TimeSource,
    /// Disturbance onset, s after the first sample; default: the bag's provenance, else 0.
    pub t0_s: Option<f64>,
    pub voltage_limit_v: Option<f64>,
    /// The signals are the defaults (the user named none): a bag that has none of their
    /// topics but exactly one `sensor_msgs/msg/Imu` topic, as `ros2 bag record` writes on a
    /// robot, gets the pitch of that IMU as θ, said on stderr.
    pub imu_fallback: bool,
}

/// The message type whose orientation gives θ when a bag has no `/state`.
pub const IMU_TYPE: &str = "sensor_msgs/msg/Imu";

impl Default for AnalyzeOptions {
    fn default() -> Self {
        let spec = |name: &str, units: &str, kind, text: &str| {
            SignalSpec::parse(name, units, kind, text).expect("valid default")
        };
        Self {
            signals: vec![
                spec("theta", "rad", SignalKind::Response, "/state:tilt"),
                spec("x", "m", SignalKind::Response, "/state:position"),
                spec(
                    "voltage",
                    "V",
                    SignalKind::Voltage,
                    "/voltage_command:voltage",
                ),
            ],
            time: TimeSource::Header,
            t0_s: None,
            voltage_limit_v: None,
            imu_fallback: true,
        }
    }
}

/// One (bag, signal) result.
#[derive(Clone, Debug, PartialEq)]
pub struct SignalResult {
    pub bag: PathBuf,
    pub controller: Option<String>,
    pub signal: String,
    pub units: String,
    pub samples: usize,
    /// Metric name → value (`None`: not defined for this response).
    pub metrics: Vec<(String, Option<f64>)>,
}

/// How one signal's value is read from a message of its topic.
enum Reader {
    Field(FieldExtractor),
    /// Quaternion x, y, z, w.
    Pitch(Box<[FieldExtractor; 4]>),
}

impl Reader {
    fn new(schema: &Schema, field: &str) -> Result<Self, String> {
        match FieldExtractor::new(schema, field) {
            Ok(extractor) => Ok(Self::Field(extractor)),
            Err(error) if field == "pitch" => {
                let part = |c: &str| FieldExtractor::new(schema, &format!("orientation.{c}"));
                match (part("x"), part("y"), part("z"), part("w")) {
                    (Ok(x), Ok(y), Ok(z), Ok(w)) => Ok(Self::Pitch(Box::new([x, y, z, w]))),
                    _ => Err(error.to_string()),
                }
            }
            Err(error) => Err(error.to_string()),
        }
    }

    fn read(&self, data: &[u8]) -> Result<f64, String> {
        match self {
            Self::Field(extractor) => extractor.extract(data).map_err(|e| e.to_string()),
            Self::Pitch(parts) => {
                let mut q = [0.0; 4];
                for (value, part) in q.iter_mut().zip(parts.iter()) {
                    *value = part.extract(data).map_err(|e| e.to_string())?;
                }
                let [x, y, z, w] = q;
                // Rotation about the body y axis (REP-103 pitch, positive nose down = forward).
                Ok((2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin())
            }
        }
    }
}

/// Per-topic decoding state, built when the topic is first seen.
struct TopicReaders {
    /// (signal index, reader).
    readers: Vec<(usize, Reader)>,
    stamp: Option<(FieldExtractor, FieldExtractor)>,
}

/// Streams `path` once and computes the metrics of every signal found.
pub fn analyze_bag(path: &Path, options: &AnalyzeOptions) -> Result<Vec<SignalResult>, String> {
    let bag = Bag::open(path).map_err(|e| e.to_string())?;
    let mut per_topic: HashMap<usize, Option<TopicReaders>> = HashMap::new();
    let mut samples: Vec<SampleStore> = options
        .signals
        .iter()
        .map(|_| SampleStore::default())
        .collect();
    let contents = bag
        .read(|topic, message| {
            let state = match per_topic.get(&topic.index) {
                Some(state) => state,
                None => {
                    let wanted: Vec<usize> = options
                        .signals
                        .iter()
                        .enumerate()
                        .filter(|(_, s)| s.topic == topic.name)
                        .map(|(i, _)| i)
                        .collect();
                    let state = if wanted.is_empty() {
                        None
                    } else {
                        if topic.schema_encoding != "ros2msg" || topic.message_encoding != "cdr" {
                            return Err(format!(
                                "schema encoding `{}` / message encoding `{}` not supported (need ros2msg/cdr)",
                                topic.schema_encoding, topic.message_encoding
                            ));
                        }
                        let schema = Schema::parse(&topic.type_name, &topic.schema_text)
                            .map_err(|e| format!("schema of {}: {e}", topic.type_name))?;
                        let mut readers = Vec::new();
                        for index in wanted {
                            let reader = Reader::new(&schema, &options.signals[index].field)
                                .map_err(|e| format!("--{}: {e}", options.signals[index].name))?;
                            readers.push((index, reader));
                        }
                        let stamp = match options.time {
                            TimeSource::Header => FieldExtractor::new(&schema, "header.stamp.sec")
                                .ok()
                                .zip(FieldExtractor::new(&schema, "header.stamp.nanosec").ok()),
                            TimeSource::Log => None,
                        };
                        Some(TopicReaders { readers, stamp })
                    };
                    per_topic.entry(topic.index).or_insert(state)
                }
            };
            let Some(state) = state else {
                return Ok(());
            };
            let time_ns = match &state.stamp {
                Some((sec, nanosec)) => {
                    let sec = sec.extract(message.data).map_err(|e| e.to_string())?;
                    let nanosec = nanosec.extract(message.data).map_err(|e| e.to_string())?;
                    sec as i64 * 1_000_000_000 + nanosec as i64
                }
                None => message.log_time as i64,
            };
            for (index, reader) in &state.readers {
                samples[*index]
                    .push(time_ns, reader.read(message.data)?)
                    .map_err(|e| format!("spilling samples to a temporary file: {e}"))?;
            }
            Ok(())
        })
        .map_err(|e| e.to_string())?;

    let found: Vec<usize> = (0..options.signals.len())
        .filter(|&i| {
            contents
                .topics
                .iter()
                .any(|t| t.name == options.signals[i].topic)
        })
        .collect();
    if found.is_empty() {
        let imus: Vec<&str> = contents
            .topics
            .iter()
            .filter(|t| t.type_name == IMU_TYPE)
            .map(|t| t.name.as_str())
            .collect();
        if options.imu_fallback
            && let [imu] = imus.as_slice()
        {
            let theta = format!("{imu}:pitch");
            eprintln!(
                "balancebot analyze: {}: no /state; analysing the pitch of its {IMU_TYPE} topic as θ (--theta {theta})",
                path.display()
            );
            let fallback = AnalyzeOptions {
                signals: vec![SignalSpec::parse(
                    "theta",
                    "rad",
                    SignalKind::Response,
                    &theta,
                )?],
                imu_fallback: false,
                ..options.clone()
            };
            return analyze_bag(path, &fallback);
        }
        let topics: Vec<String> = contents
            .topics
            .iter()
            .map(|t| format!("{} ({}, {})", t.name, t.type_name, t.message_count))
            .collect();
        let mut wanted: Vec<&str> = options.signals.iter().map(|s| s.topic.as_str()).collect();
        wanted.dedup();
        let hint = match imus.as_slice() {
            [] => "; name the signals with --theta TOPIC:FIELD (and --x, --voltage), e.g. --theta /imu:pitch for the pitch of an IMU".to_string(),
            [first, ..] => format!("; choose one IMU with --theta {first}:pitch"),
        };
        return Err(format!(
            "{}: none of the topics {} is in the bag; it has: {}{hint}",
            path.display(),
            wanted.join(", "),
            if topics.is_empty() {
                "no topics".to_string()
            } else {
                topics.join(", ")
            }
        ));
    }
    let provenance = contents.metadata.iter().find(|m| m.name == "balancebot");
    let controller = provenance.and_then(|m| m.entries.get("controller").cloned());
    let t0_s = options.t0_s.unwrap_or_else(|| {
        provenance
            .and_then(|m| m.entries.get("disturbance_onset_s"))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.0)
    });
    let origin_ns = samples.iter().filter_map(|s| s.min_ns).min().unwrap_or(0);
    let mut results = Vec::new();
    for index in found {
        let spec = &options.signals[index];
        let store = std::mem::take(&mut samples[index]);
        let mut series = if store.sorted {
            SignalSamples::streamed(store, origin_ns)
        } else {
            SignalSamples::sorted(&store, origin_ns)
                .map_err(|e| format!("{}: reading back samples: {e}", path.display()))?
        };
        let fail = |e: metrics::MetricsError| {
            format!(
                "{}: metrics of {} ({}): {e}",
                path.display(),
                spec.name,
                spec.topic
            )
        };
        let metric_json = match spec.kind {
            SignalKind::Response => {
                let response_options = ResponseOptions {
                    t0_s,
                    ..ResponseOptions::default()
                };
                serde_json::to_value(
                    metrics::response_metrics_streamed(&mut series, &response_options)
                        .map_err(fail)?,
                )
            }
            SignalKind::Voltage => serde_json::to_value(
                metrics::voltage_metrics_streamed(&mut series, options.voltage_limit_v)
                    .map_err(fail)?,
            ),
        }
        .map_err(|e| e.to_string())?;
        let metrics = match metric_json {
            Json::Object(map) => map
                .into_iter()
                .filter(|(name, _)| name != "options")
                .map(|(name, value)| (name, value.as_f64()))
                .collect(),
            _ => Vec::new(),
        };
        results.push(SignalResult {
            bag: path.to_path_buf(),
            controller: controller.clone(),
            signal: spec.name.clone(),
            units: spec.units.clone(),
            samples: series.replayed,
            metrics,
        });
    }
    Ok(results)
}

/// Samples a store holds in memory before it spills to its file (16 B each: 1 MiB).
const SPILL_SAMPLES: usize = 1 << 16;
const RECORD_BYTES: usize = 16;

/// One signal's `(stamp ns, value)` pairs in bag order: in memory up to [`SPILL_SAMPLES`], then
/// appended to an anonymous temporary file (gone when the store is dropped).
#[derive(Debug)]
pub struct SampleStore {
    buffer: Vec<(i64, f64)>,
    file: Option<File>,
    spilled: u64,
    /// Stamps never went backwards (equal stamps are fine).
    pub sorted: bool,
    pub min_ns: Option<i64>,
    last_ns: i64,
}

impl Default for SampleStore {
    fn default() -> Self {
        SampleStore {
            buffer: Vec::new(),
            file: None,
            spilled: 0,
            sorted: true,
            min_ns: None,
            last_ns: i64::MIN,
        }
    }
}

impl SampleStore {
    pub fn push(&mut self, time_ns: i64, value: f64) -> io::Result<()> {
        self.sorted &= time_ns >= self.last_ns;
        self.last_ns = time_ns;
        self.min_ns = Some(self.min_ns.map_or(time_ns, |m| m.min(time_ns)));
        if self.buffer.len() == SPILL_SAMPLES {
            let file = match &mut self.file {
                Some(file) => file,
                None => self.file.insert(tempfile::tempfile()?),
            };
            let mut bytes = Vec::with_capacity(SPILL_SAMPLES * RECORD_BYTES);
            for (time, value) in self.buffer.drain(..) {
                bytes.extend_from_slice(&time.to_le_bytes());
                bytes.extend_from_slice(&value.to_le_bytes());
            }
            file.write_all(&bytes)?;
            self.spilled += SPILL_SAMPLES as u64;
        }
        self.buffer.push((time_ns, value));
        Ok(())
    }

    pub fn len(&self) -> u64 {
        self.spilled + self.buffer.len() as u64
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Calls `visit` with every pair, in the order they were pushed.
    pub fn for_each(&self, mut visit: impl FnMut(i64, f64)) -> io::Result<()> {
        if let Some(file) = &self.file {
            let mut bytes = vec![0; SPILL_SAMPLES * RECORD_BYTES];
            let total = self.spilled * RECORD_BYTES as u64;
            let mut offset = 0;
            while offset < total {
                let length = (total - offset).min(bytes.len() as u64) as usize;
                file.read_exact_at(&mut bytes[..length], offset)?;
                for record in bytes[..length].chunks_exact(RECORD_BYTES) {
                    let (time, value) = record.split_at(8);
                    visit(
                        i64::from_le_bytes(time.try_into().expect("8 bytes")),
                        f64::from_le_bytes(value.try_into().expect("8 bytes")),
                    );
                }
                offset += length as u64;
            }
        }
        for &(time, value) in &self.buffer {
            visit(time, value);
        }
        Ok(())
    }
}

/// A signal as the metrics see it: times in s from `origin_ns`, in stamp order, one sample per
/// time (of equal times the last message wins).
struct SignalSamples {
    source: SortedSamples,
    origin_ns: i64,
    /// Samples handed out by the latest replay.
    replayed: usize,
}

enum SortedSamples {
    /// Already in stamp order: replayed from the store.
    Streamed(SampleStore),
    /// Stamps went backwards in the bag: loaded and stably sorted.
    Loaded(Vec<(i64, f64)>),
}

impl SignalSamples {
    fn streamed(store: SampleStore, origin_ns: i64) -> Self {
        SignalSamples {
            source: SortedSamples::Streamed(store),
            origin_ns,
            replayed: 0,
        }
    }

    fn sorted(store: &SampleStore, origin_ns: i64) -> io::Result<Self> {
        let mut all = Vec::with_capacity(usize::try_from(store.len()).unwrap_or(0));
        store.for_each(|time, value| all.push((time, value)))?;
        all.sort_by_key(|(time, _)| *time);
        Ok(SignalSamples {
            source: SortedSamples::Loaded(all),
            origin_ns,
            replayed: 0,
        })
    }
}

impl SampleSource for SignalSamples {
    fn replay(&mut self, visit: &mut dyn FnMut(f64, f64)) -> Result<(), String> {
        let origin_ns = self.origin_ns;
        let mut count = 0;
        let mut pending: Option<(f64, f64)> = None;
        let mut step = |time_ns: i64, value: f64| {
            let time_s = (time_ns - origin_ns) as f64 * 1e-9;
            match pending {
                Some((previous_s, _)) if previous_s == time_s => {
                    pending = Some((time_s, value));
                }
                Some((previous_s, previous)) => {
                    visit(previous_s, previous);
                    count += 1;
                    pending = Some((time_s, value));
                }
                None => pending = Some((time_s, value)),
            }
        };
        match &self.source {
            SortedSamples::Streamed(store) => {
                store.for_each(&mut step).map_err(|e| e.to_string())?
            }
            SortedSamples::Loaded(all) => all.iter().for_each(|&(time, value)| step(time, value)),
        }
        if let Some((time_s, value)) = pending {
            visit(time_s, value);
            count += 1;
        }
        self.replayed = count;
        Ok(())
    }
}

fn cell(value: Option<f64>) -> String {
    match value {
        Some(v) if v == v.trunc() && v.abs() < 1e15 => format!("{v}"),
        Some(v) => format!("{v:.6}"),
        None => "—".into(),
    }
}

/// The metric table of `results`.
pub fn render(results: &[SignalResult], format: Format) -> Result<String, String> {
    let mut out = String::new();
    match format {
        Format::Markdown => {
            let mut current: Option<&Path> = None;
            for result in results {
                if current != Some(result.bag.as_path()) {
                    if current.is_some() {
                        out.push('\n');
                    }
                    current = Some(&result.bag);
                    let _ = writeln!(
                        out,
                        "### {} (controller: {})\n\n| signal | units | metric | value |\n|---|---|---|---|",
                        result.bag.display(),
                        result.controller.as_deref().unwrap_or("unknown")
                    );
                }
                for (name, value) in &result.metrics {
                    let _ = writeln!(
                        out,
                        "| {} | {} | {name} | {} |",
                        result.signal,
                        result.units,
                        cell(*value)
                    );
                }
            }
        }
        Format::Csv => {
            out.push_str("bag,controller,signal,units,metric,value\n");
            for result in results {
                for (name, value) in &result.metrics {
                    let _ = writeln!(
                        out,
                        "{},{},{},{},{name},{}",
                        result.bag.display(),
                        result.controller.as_deref().unwrap_or(""),
                        result.signal,
                        result.units,
                        value.map(|v| v.to_string()).unwrap_or_default()
                    );
                }
            }
        }
        Format::Json => {
            let rows: Vec<Json> = results
                .iter()
                .map(|result| {
                    let mut object = Map::new();
                    object.insert("bag".into(), json!(result.bag.display().to_string()));
                    object.insert("controller".into(), json!(result.controller));
                    object.insert("signal".into(), json!(result.signal));
                    object.insert("units".into(), json!(result.units));
                    for (name, value) in &result.metrics {
                        object.insert(name.clone(), json!(value));
                    }
                    Json::Object(object)
                })
                .collect();
            out = serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())?;
            out.push('\n');
        }
    }
    Ok(out)
}

/// `balancebot bag info`: files, topics with types and counts, metadata records.
pub fn info(path: &Path) -> Result<String, String> {
    let bag = Bag::open(path).map_err(|e| e.to_string())?;
    let contents = bag.contents().map_err(|e| e.to_string())?;
    let mut out = String::new();
    let _ = writeln!(out, "bag: {}", bag.path().display());
    for file in bag.files() {
        let _ = writeln!(out, "file: {}", file.display());
    }
    let (start, end) = contents.log_time_range.unwrap_or((0, 0));
    let _ = writeln!(
        out,
        "messages: {}\nduration: {:.3} s\nstart: {start} ns\n",
        contents.message_count,
        (end - start) as f64 * 1e-9
    );
    out.push_str("| topic | type | messages |\n|---|---|---|\n");
    for topic in &contents.topics {
        let _ = writeln!(
            out,
            "| {} | {} | {} |",
            topic.name, topic.type_name, topic.message_count
        );
    }
    let names: Vec<&str> = contents.metadata.iter().map(|m| m.name.as_str()).collect();
    if !names.is_empty() {
        let _ = writeln!(out, "\nmetadata records: {}", names.join(", "));
    }
    if let Some(provenance) = contents.metadata.iter().find(|m| m.name == "balancebot") {
        for key in ["controller", "scenario", "software_version", "git_revision"] {
            if let Some(value) = provenance.entries.get(key) {
                let _ = writeln!(out, "{key}: {value}");
            }
        }
    }
    Ok(out)
}

/// `balancebot bag recover`: rewrites the complete chunks of `input` into `output` (default:
/// `<input>-recovered` beside it) and says what it saved.
pub fn recover(input: &Path, output: Option<&Path>) -> Result<String, String> {
    let output = output
        .map(Path::to_path_buf)
        .unwrap_or_else(|| rosbag::recover::default_output(input));
    let report = rosbag::recover::recover(input, &output).map_err(|e| e.to_string())?;
    let mut out = String::new();
    for file in &report.files {
        match &file.stopped_by {
            Some(reason) => {
                let _ = writeln!(
                    out,
                    "{}: {} messages saved; stopped at an incomplete or damaged record ({reason})",
                    file.path.display(),
                    file.messages
                );
            }
            None => {
                let _ = writeln!(
                    out,
                    "{}: {} messages saved (complete)",
                    file.path.display(),
                    file.messages
                );
            }
        }
    }
    let topics: Vec<String> = report
        .topic_counts
        .iter()
        .map(|(name, count)| format!("{name}: {count}"))
        .collect();
    let _ = writeln!(
        out,
        "recovered {} messages into {} ({})",
        report.messages,
        report.output.display(),
        topics.join(", ")
    );
    Ok(out)
}

//! `balancebot analyze`: response metrics of θ(t), x(t) and V(t) read from rosbag2 bags (ours or
//! `ros2 bag record`'s), decoded with each bag's own schemas in one streaming pass.

use crate::metrics::{self, ResponseOptions};
use crate::report::Format;
use rosbag::Bag;
use rosbag::cdr::FieldExtractor;
use rosbag::msgdef::Schema;
use serde_json::{Map, Value as Json, json};
use std::collections::HashMap;
use std::fmt::Write as _;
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
}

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
    Pitch([FieldExtractor; 4]),
}

impl Reader {
    fn new(schema: &Schema, field: &str) -> Result<Self, String> {
        match FieldExtractor::new(schema, field) {
            Ok(extractor) => Ok(Self::Field(extractor)),
            Err(error) if field == "pitch" => {
                let part = |c: &str| FieldExtractor::new(schema, &format!("orientation.{c}"));
                match (part("x"), part("y"), part("z"), part("w")) {
                    (Ok(x), Ok(y), Ok(z), Ok(w)) => Ok(Self::Pitch([x, y, z, w])),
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
                for (value, part) in q.iter_mut().zip(parts) {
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
    let mut samples: Vec<Vec<(i64, f64)>> = vec![Vec::new(); options.signals.len()];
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
                samples[*index].push((time_ns, reader.read(message.data)?));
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
        let topics: Vec<String> = contents
            .topics
            .iter()
            .map(|t| format!("{} ({}, {})", t.name, t.type_name, t.message_count))
            .collect();
        let mut wanted: Vec<&str> = options.signals.iter().map(|s| s.topic.as_str()).collect();
        wanted.dedup();
        return Err(format!(
            "{}: none of the topics {} is in the bag; it has: {}",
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
    let origin_ns = samples
        .iter()
        .filter_map(|s| s.iter().map(|(t, _)| *t).min())
        .min()
        .unwrap_or(0);
    let mut results = Vec::new();
    for index in found {
        let spec = &options.signals[index];
        let mut series = std::mem::take(&mut samples[index]);
        series.sort_by_key(|(t, _)| *t);
        // Metrics need strictly increasing times: of equal stamps, the last message wins.
        let mut t = Vec::with_capacity(series.len());
        let mut y: Vec<f64> = Vec::with_capacity(series.len());
        for (time_ns, value) in series {
            let time_s = (time_ns - origin_ns) as f64 * 1e-9;
            if t.last() == Some(&time_s) {
                *y.last_mut().expect("same length") = value;
            } else {
                t.push(time_s);
                y.push(value);
            }
        }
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
                    metrics::response_metrics(&t, &y, &response_options).map_err(fail)?,
                )
            }
            SignalKind::Voltage => serde_json::to_value(
                metrics::voltage_metrics(&t, &y, options.voltage_limit_v).map_err(fail)?,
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
            samples: t.len(),
            metrics,
        });
    }
    Ok(results)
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

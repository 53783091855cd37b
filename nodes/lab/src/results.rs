//! Results files: JSON Lines (a header line describing the job, then one record per run, in
//! index order) and the same records as CSV. Both are written as the runs finish, in whole
//! lines and whole batches, so a stopped job leaves valid files that `--resume` continues; the
//! CSV is a function of the JSON Lines file (resume and merge rewrite it from there).
//!
//! The header holds everything a run needs (the job, the configuration as parameter-file
//! text), and nothing that depends on the machine, the time or the thread count: the same job
//! gives the same bytes anywhere, and the shards of a job, merged, give the single run's file.

use crate::batch::{Metrics, Outcome};
use crate::job::{Job, Shard};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

/// The format's version, in every header.
pub const FORMAT: u32 = 1;

/// The first line of a results file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// [`FORMAT`]; the key also marks the file as the lab's.
    pub balancebot_lab: u32,
    /// `sweep` or `montecarlo`.
    pub kind: String,
    pub job: Job,
    /// The nominal configuration: each node's parameters as one parameter file.
    pub configuration: BTreeMap<String, String>,
    /// Identifies the job and configuration (not the shard).
    pub fingerprint: String,
    pub total: u64,
    pub shard: Option<Shard>,
    /// The runs of this file: `first..end`.
    pub first: u64,
    pub end: u64,
}

/// FNV-1a, 64 bits: a fingerprint that is the same on every machine.
fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

impl Header {
    pub fn new(
        kind: &str,
        job: Job,
        configuration: BTreeMap<String, String>,
        shard: Option<Shard>,
    ) -> Header {
        let identity = serde_json::to_string(&(kind, &job, &configuration)).unwrap_or_default();
        let total = job.total();
        let range = shard.map_or(0..total, |s| s.range(total));
        Header {
            balancebot_lab: FORMAT,
            kind: kind.to_string(),
            job,
            configuration,
            fingerprint: format!("{:016x}", fnv1a(identity.as_bytes())),
            total,
            shard,
            first: range.start,
            end: range.end,
        }
    }

    /// The same job, unsharded (what merging the shards gives).
    pub fn whole(&self) -> Header {
        Header::new(
            &self.kind,
            self.job.clone(),
            self.configuration.clone(),
            None,
        )
    }
}

/// One run's line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Record {
    pub index: u64,
    pub sample: u64,
    pub controller: String,
    /// The run's values of the varied or uncertain keys.
    pub values: BTreeMap<String, f64>,
    pub survived: bool,
    pub fell_at_s: Option<f64>,
    pub rows: usize,
    pub metrics: Option<Metrics>,
    /// Why the run could not run (a drawn value a parameter file would refuse, …).
    pub error: Option<String>,
}

impl Record {
    pub fn new(
        index: u64,
        sample: u64,
        controller: String,
        values: BTreeMap<String, f64>,
        outcome: Result<Outcome, String>,
    ) -> Record {
        match outcome {
            Ok(o) => Record {
                index,
                sample,
                controller,
                values,
                survived: o.survived,
                fell_at_s: o.fell_at_s,
                rows: o.rows,
                metrics: o.metrics,
                error: None,
            },
            Err(e) => Record {
                index,
                sample,
                controller,
                values,
                survived: false,
                fell_at_s: None,
                rows: 0,
                metrics: None,
                error: Some(e),
            },
        }
    }
}

/// The metric columns of the CSV after the run's own, with how each is read from a record.
/// A metric column: its name and how a record's metrics give it.
pub type Column = (&'static str, fn(&Metrics) -> Option<f64>);

pub fn metric_columns() -> Vec<Column> {
    macro_rules! response {
        ($signal:ident, $unit:literal) => {
            [
                (
                    concat!(stringify!($signal), "_peak_deviation", $unit),
                    (|m: &Metrics| Some(m.$signal.peak_deviation)) as fn(&Metrics) -> Option<f64>,
                ),
                (
                    concat!(stringify!($signal), "_peak_time_s"),
                    |m: &Metrics| Some(m.$signal.peak_time_s),
                ),
                (
                    concat!(stringify!($signal), "_rise_time_s"),
                    |m: &Metrics| m.$signal.rise_time_s,
                ),
                (
                    concat!(stringify!($signal), "_settling_time_s"),
                    |m: &Metrics| m.$signal.settling_time_s,
                ),
                (
                    concat!(stringify!($signal), "_settling_band", $unit),
                    |m: &Metrics| Some(m.$signal.settling_band),
                ),
                (
                    concat!(stringify!($signal), "_steady_state_error", $unit),
                    |m: &Metrics| Some(m.$signal.steady_state_error),
                ),
                (
                    concat!(stringify!($signal), "_upper_limit", $unit),
                    |m: &Metrics| Some(m.$signal.upper_limit),
                ),
                (
                    concat!(stringify!($signal), "_lower_limit", $unit),
                    |m: &Metrics| Some(m.$signal.lower_limit),
                ),
                (
                    concat!(stringify!($signal), "_overshoot_percent"),
                    |m: &Metrics| Some(m.$signal.overshoot_percent),
                ),
                (concat!(stringify!($signal), "_iae"), |m: &Metrics| {
                    Some(m.$signal.iae)
                }),
                (concat!(stringify!($signal), "_ise"), |m: &Metrics| {
                    Some(m.$signal.ise)
                }),
                (concat!(stringify!($signal), "_itae"), |m: &Metrics| {
                    Some(m.$signal.itae)
                }),
            ]
        };
    }
    let mut columns: Vec<Column> = Vec::new();
    columns.extend(response!(tilt, "_rad"));
    columns.extend(response!(position, "_m"));
    columns.push(("voltage_peak_abs_v", |m| Some(m.voltage.peak_abs_voltage_v)));
    columns.push(("voltage_peak_time_s", |m| Some(m.voltage.peak_time_s)));
    columns.push(("voltage_saturated_time_s", |m| {
        Some(m.voltage.saturated_time_s)
    }));
    columns
}

fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// The CSV header for a job's keys.
pub fn csv_header(keys: &[String]) -> String {
    let mut cols: Vec<String> = ["index", "sample", "controller"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    cols.extend(keys.iter().cloned());
    cols.extend(
        ["survived", "fell_at_s", "error"]
            .iter()
            .map(|s| s.to_string()),
    );
    cols.extend(metric_columns().iter().map(|(n, _)| n.to_string()));
    cols.join(",")
}

/// A record as a CSV row (the job's keys in the header's order).
pub fn csv_row(record: &Record, keys: &[String]) -> String {
    let opt = |v: Option<f64>| v.map(|v| v.to_string()).unwrap_or_default();
    let mut cols = vec![
        record.index.to_string(),
        record.sample.to_string(),
        csv_field(&record.controller),
    ];
    cols.extend(keys.iter().map(|k| opt(record.values.get(k).copied())));
    cols.push(record.survived.to_string());
    cols.push(opt(record.fell_at_s));
    cols.push(csv_field(record.error.as_deref().unwrap_or("")));
    for (_, get) in metric_columns() {
        cols.push(opt(record.metrics.as_ref().and_then(get)));
    }
    cols.join(",")
}

/// The paths of a results folder's two files.
pub fn paths(dir: &Path) -> (PathBuf, PathBuf) {
    (dir.join("results.jsonl"), dir.join("results.csv"))
}

/// The CSV beside a JSON Lines file.
pub fn csv_path(jsonl: &Path) -> PathBuf {
    jsonl.with_extension("csv")
}

/// Appends records to both files.
pub struct Writer {
    jsonl: BufWriter<File>,
    csv: BufWriter<File>,
    keys: Vec<String>,
    paths: (PathBuf, PathBuf),
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> String + '_ {
    move |e| format!("{}: {e}", path.display())
}

impl Writer {
    /// New files at `jsonl` and its `.csv`, which must not exist yet.
    pub fn create(jsonl: &Path, header: &Header) -> Result<Writer, String> {
        let csv = csv_path(jsonl);
        for p in [jsonl, &csv] {
            if p.exists() {
                return Err(format!(
                    "{}: exists already; continue it with --resume {} or choose another --out",
                    p.display(),
                    jsonl.display()
                ));
            }
        }
        let open = |p: &Path| File::create(p).map_err(io(p));
        let mut w = Writer {
            jsonl: BufWriter::new(open(jsonl)?),
            csv: BufWriter::new(open(&csv)?),
            keys: header.job.keys(),
            paths: (jsonl.to_path_buf(), csv),
        };
        let line = serde_json::to_string(header).map_err(|e| e.to_string())?;
        writeln!(w.jsonl, "{line}").map_err(io(jsonl))?;
        writeln!(w.csv, "{}", csv_header(&w.keys)).map_err(io(&w.paths.1))?;
        w.flush()?;
        Ok(w)
    }

    /// Continues the file at `jsonl` after its `valid_bytes` (the header and whole records),
    /// rewriting the CSV from the records.
    pub fn resume(jsonl: &Path, header: &Header, valid_bytes: u64) -> Result<Writer, String> {
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(jsonl)
            .map_err(io(jsonl))?;
        file.set_len(valid_bytes).map_err(io(jsonl))?;
        let keys = header.job.keys();
        let csv = csv_path(jsonl);
        let mut out = BufWriter::new(File::create(&csv).map_err(io(&csv))?);
        writeln!(out, "{}", csv_header(&keys)).map_err(io(&csv))?;
        let (_, records) = read(jsonl)?;
        for record in records {
            writeln!(out, "{}", csv_row(&record?, &keys)).map_err(io(&csv))?;
        }
        let mut file = file;
        file.seek(std::io::SeekFrom::End(0)).map_err(io(jsonl))?;
        Ok(Writer {
            jsonl: BufWriter::new(file),
            csv: out,
            keys,
            paths: (jsonl.to_path_buf(), csv),
        })
    }

    pub fn append(&mut self, record: &Record) -> Result<(), String> {
        let line = serde_json::to_string(record).map_err(|e| e.to_string())?;
        writeln!(self.jsonl, "{line}").map_err(io(&self.paths.0))?;
        writeln!(self.csv, "{}", csv_row(record, &self.keys)).map_err(io(&self.paths.1))
    }

    /// Appends a record line exactly as read (merging copies lines byte for byte).
    pub fn append_line(&mut self, line: &str, record: &Record) -> Result<(), String> {
        writeln!(self.jsonl, "{line}").map_err(io(&self.paths.0))?;
        writeln!(self.csv, "{}", csv_row(record, &self.keys)).map_err(io(&self.paths.1))
    }

    pub fn flush(&mut self) -> Result<(), String> {
        self.jsonl.flush().map_err(io(&self.paths.0))?;
        self.csv.flush().map_err(io(&self.paths.1))
    }
}

/// What reading a results file found besides its records.
#[derive(Clone, Debug, PartialEq)]
pub struct Extent {
    /// Records read (whole lines, in order).
    pub records: u64,
    /// Bytes of the header and those records: where a resumed job continues.
    pub valid_bytes: u64,
    /// A last line without its newline (a job killed mid-write), left out.
    pub torn_tail: bool,
}

/// The header of a results file and an iterator over its records, checked line by line (a
/// record out of order or not a record is an error naming the file and line). The [`Extent`]
/// is known once the iterator is exhausted, so [`scan`] gives it.
pub fn read(path: &Path) -> Result<(Header, impl Iterator<Item = Result<Record, String>>), String> {
    let (header, lines) = open(path)?;
    let first = header.first;
    let end = header.end;
    let origin = path.display().to_string();
    let mut expected = first;
    let iter = lines.filter_map(move |item| match item {
        Err(e) => Some(Err(e)),
        Ok(Line::Torn) => None,
        Ok(Line::Record(line_no, text)) => Some(parse_record(&origin, line_no, &text).and_then(
            |r| {
                if r.index != expected || r.index >= end {
                    Err(format!(
                        "{origin}:{line_no}: run {} where run {expected} was expected: not a results file of this job",
                        r.index
                    ))
                } else {
                    expected += 1;
                    Ok(r)
                }
            },
        )),
    });
    Ok((header, iter))
}

fn parse_record(origin: &str, line_no: usize, text: &str) -> Result<Record, String> {
    serde_json::from_str(text)
        .map_err(|e| format!("{origin}:{line_no}: not a results record ({e}): corrupt file"))
}

enum Line {
    Record(usize, String),
    Torn,
}

fn open(path: &Path) -> Result<(Header, impl Iterator<Item = Result<Line, String>>), String> {
    let origin = path.display().to_string();
    let file = File::open(path).map_err(io(path))?;
    let mut reader = BufReader::new(file);
    let mut first = String::new();
    reader.read_line(&mut first).map_err(io(path))?;
    if !first.ends_with('\n') {
        return Err(format!(
            "{origin}: not a balancebot results file (no header line)"
        ));
    }
    let value: serde_json::Value = serde_json::from_str(&first).map_err(|_| {
        format!("{origin}: not a balancebot results file (its first line is not JSON)")
    })?;
    match value.get("balancebot_lab").and_then(|v| v.as_u64()) {
        Some(v) if v == u64::from(FORMAT) => {}
        Some(v) => {
            return Err(format!(
                "{origin}: results format {v}, this balancebot reads format {FORMAT}"
            ));
        }
        None => {
            return Err(format!(
                "{origin}: not a balancebot results file (no `balancebot_lab` header)"
            ));
        }
    }
    let header: Header = serde_json::from_value(value)
        .map_err(|e| format!("{origin}: a results header this balancebot cannot read: {e}"))?;
    let mut line_no = 1;
    let mut done = false;
    let iter = std::iter::from_fn(move || {
        if done {
            return None;
        }
        let mut text = String::new();
        match reader.read_line(&mut text) {
            Err(e) => {
                done = true;
                Some(Err(format!("{origin}: {e}")))
            }
            Ok(0) => None,
            Ok(_) => {
                line_no += 1;
                if text.ends_with('\n') {
                    text.pop();
                    Some(Ok(Line::Record(line_no, text)))
                } else {
                    done = true;
                    Some(Ok(Line::Torn))
                }
            }
        }
    });
    Ok((header, iter))
}

/// Reads a whole results file through: its header and extent (every record checked).
pub fn scan(path: &Path) -> Result<(Header, Extent), String> {
    let (header, lines) = open(path)?;
    let origin = path.display().to_string();
    let header_bytes = serde_json::to_string(&header)
        .map_err(|e| e.to_string())?
        .len() as u64
        + 1;
    let mut extent = Extent {
        records: 0,
        valid_bytes: header_bytes,
        torn_tail: false,
    };
    let mut expected = header.first;
    for line in lines {
        match line? {
            Line::Torn => extent.torn_tail = true,
            Line::Record(line_no, text) => {
                let r = parse_record(&origin, line_no, &text)?;
                if r.index != expected || r.index >= header.end {
                    return Err(format!(
                        "{origin}:{line_no}: run {} where run {expected} was expected: corrupt or foreign results",
                        r.index
                    ));
                }
                expected += 1;
                extent.records += 1;
                extent.valid_bytes += text.len() as u64 + 1;
            }
        }
    }
    Ok((header, extent))
}

/// Joins the shards of one job into `out` (and its CSV): exactly the file one machine writes.
/// Every shard must be there once, complete, of the same job.
pub fn merge(shards: &[PathBuf], out: &Path) -> Result<Header, String> {
    if shards.is_empty() {
        return Err("merge needs the shards' results files".into());
    }
    let mut found: Vec<(Header, PathBuf)> = Vec::new();
    for path in shards {
        let (header, extent) = scan(path)?;
        if let Some((first, first_path)) = found.first()
            && (first.fingerprint != header.fingerprint || first.whole() != header.whole())
        {
            return Err(format!(
                "{}: results of another job than {} (fingerprint {} against {})",
                path.display(),
                first_path.display(),
                header.fingerprint,
                first.fingerprint
            ));
        }
        if extent.records != header.end - header.first {
            return Err(format!(
                "{}: incomplete shard ({} of its {} runs); finish it with --resume {}",
                path.display(),
                extent.records,
                header.end - header.first,
                path.display()
            ));
        }
        found.push((header, path.clone()));
    }
    let count = found[0].0.shard.map_or(1, |s| s.count);
    let mut by_index: Vec<Option<PathBuf>> = vec![None; count as usize];
    for (header, path) in &found {
        let index = match header.shard {
            Some(s) if s.count == count => s.index,
            Some(s) => {
                return Err(format!(
                    "{}: shard {}/{} beside shards of {count}",
                    path.display(),
                    s.index,
                    s.count
                ));
            }
            None if count == 1 => 0,
            None => return Err(format!("{}: not a shard", path.display())),
        };
        if let Some(other) = &by_index[index as usize] {
            return Err(format!(
                "shard {index}/{count} given twice: {} and {}",
                other.display(),
                path.display()
            ));
        }
        by_index[index as usize] = Some(path.clone());
    }
    if let Some(missing) = by_index.iter().position(Option::is_none) {
        return Err(format!("shard {missing}/{count} is missing"));
    }
    let whole = found[0].0.whole();
    let mut writer = Writer::create(out, &whole)?;
    for path in by_index.into_iter().flatten() {
        let (_, lines) = open(&path)?;
        let origin = path.display().to_string();
        for line in lines {
            if let Line::Record(line_no, text) = line? {
                let record = parse_record(&origin, line_no, &text)?;
                writer.append_line(&text, &record)?;
            }
        }
    }
    writer.flush()?;
    Ok(whole)
}

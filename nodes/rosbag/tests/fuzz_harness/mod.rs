//! What every fuzz target of the rosbag crate checks for one input, shared by the cargo-fuzz
//! targets (`fuzz/fuzz_targets/*.rs` include this file by path) and by the bounded-time
//! `cargo test` harness (`tests/fuzz.rs`, which replays the seed corpus and the regressions and
//! runs proptest over bytes), so CI and a long fuzzing run check the same properties:
//!
//! - no input panics, aborts, hangs or makes a reader allocate without bound (the allocation
//!   bound itself is asserted by `tests/hostile_alloc.rs`);
//! - every error displays on one line;
//! - [`cdr::decode`] and [`FieldExtractor::extract`] agree on every numeric leaf they both read;
//! - a bag that `recover` wrote opens and reads through, with the messages it reported.
#![allow(dead_code)]

use rosbag::cdr::{self, FieldExtractor, Value};
use rosbag::msgdef::{Arity, BaseType, Schema};
use rosbag::{Bag, recover};
use std::cell::RefCell;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

thread_local! {
    /// One scratch folder per thread (fuzzers and test threads write one input at a time).
    static SCRATCH: RefCell<Option<tempfile::TempDir>> = const { RefCell::new(None) };
}

/// Runs `f` with an empty scratch folder of this thread.
fn with_scratch<R>(f: impl FnOnce(&Path) -> R) -> R {
    SCRATCH.with(|cell| {
        let mut slot = cell.borrow_mut();
        let dir = slot.get_or_insert_with(|| {
            // /dev/shm keeps a fuzzer's millions of small writes off the disk when it exists
            let shm = Path::new("/dev/shm");
            let parent = if shm.is_dir() {
                shm.to_path_buf()
            } else {
                std::env::temp_dir()
            };
            tempfile::Builder::new()
                .prefix("rosbag-fuzz-")
                .tempdir_in(parent)
                .expect("scratch folder")
        });
        for entry in std::fs::read_dir(dir.path())
            .expect("scratch folder")
            .flatten()
        {
            let path = entry.path();
            let _ = if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            };
        }
        f(dir.path())
    })
}

fn one_line(error: &impl std::fmt::Display) {
    let text = error.to_string();
    assert!(!text.contains('\n') && !text.contains('\r'), "{text:?}");
}

/// Up to `limit` numeric leaf paths of the root type (`a.b`, `c[0].d`), arrays by their first
/// element.
pub fn numeric_paths(schema: &Schema, limit: usize) -> Vec<String> {
    fn walk(
        schema: &Schema,
        index: usize,
        prefix: &str,
        depth: usize,
        out: &mut Vec<String>,
        limit: usize,
    ) {
        if depth > 8 {
            return;
        }
        for field in &schema.types[index].fields {
            if out.len() >= limit {
                return;
            }
            let name = if prefix.is_empty() {
                field.name.clone()
            } else {
                format!("{prefix}.{}", field.name)
            };
            let name = match field.arity {
                Arity::Single => name,
                Arity::Fixed(0) => continue,
                _ => format!("{name}[0]"),
            };
            match &field.base {
                BaseType::Primitive(p) if p.is_numeric() => out.push(name),
                BaseType::Primitive(_) => {}
                BaseType::Nested(nested) => walk(schema, *nested, &name, depth + 1, out, limit),
            }
        }
    }
    let mut out = Vec::new();
    walk(schema, schema.root, "", 0, &mut out, limit);
    out
}

/// Decodes `data` with `schema` both ways and checks that they agree.
pub fn decode_both_ways(schema: &Schema, extractors: &[(String, FieldExtractor)], data: &[u8]) {
    let decoded = cdr::decode(schema, data);
    if let Err(error) = &decoded {
        one_line(error);
    }
    for (path, extractor) in extractors {
        let extracted = extractor.extract(data);
        match (&decoded, &extracted) {
            (Ok(value), Ok(number)) => {
                let from_tree = value.at(path).and_then(Value::as_f64);
                assert!(
                    from_tree.is_some_and(
                        |v| v.to_bits() == number.to_bits() || (v.is_nan() && number.is_nan())
                    ),
                    "{path}: decode gives {from_tree:?}, extract {number}"
                );
            }
            (_, Err(error)) => one_line(error),
            _ => {}
        }
    }
}

/// Extractors for the first few numeric leaves of `schema`.
pub fn extractors(schema: &Schema) -> Vec<(String, FieldExtractor)> {
    numeric_paths(schema, 12)
        .into_iter()
        .filter_map(|path| {
            let extractor = FieldExtractor::new(schema, &path).ok()?;
            Some((path, extractor))
        })
        .collect()
}

/// A schema text (up to the first NUL byte) parsed, hashed and used to decode the bytes after
/// the NUL.
pub fn schema_and_message(data: &[u8]) {
    let (text, message) = match data.iter().position(|&b| b == 0) {
        Some(split) => (&data[..split], &data[split + 1..]),
        None => (data, &[][..]),
    };
    let text = String::from_utf8_lossy(text);
    let schema = match Schema::parse("fuzz/msg/Root", &text) {
        Ok(schema) => schema,
        Err(error) => {
            one_line(&error);
            return;
        }
    };
    let _ = rosbag::typehash::rihs01(&schema);
    let extractors = extractors(&schema);
    decode_both_ways(&schema, &extractors, message);
}

/// Schemas of the topics this project and rosbag2's fixtures record; the first byte of a CDR
/// input picks one.
pub const SCHEMAS: &[(&str, &str)] = &[
    (
        "balancebot_msgs/msg/StateEstimate",
        "std_msgs/Header header\nfloat64 position\nfloat64 velocity\nfloat64 tilt\nfloat64 tilt_rate\n\
================================================================================\n\
MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
================================================================================\n\
MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n",
    ),
    (
        "test_msgs/msg/BasicTypes",
        "bool bool_value\nbyte byte_value\nchar char_value\nfloat32 float32_value\nfloat64 float64_value\n\
int8 int8_value\nuint8 uint8_value\nint16 int16_value\nuint16 uint16_value\nint32 int32_value\n\
uint32 uint32_value\nint64 int64_value\nuint64 uint64_value\n",
    ),
    (
        "test_msgs/msg/Mixed",
        "string<=10 bounded\nwstring wide\nfloat64[3] fixed\nint16[] unbounded\nuint8[<=4] small\n\
string[] names\nwstring[2] wides\nInner[] inners\nInner[2] pair\nEmpty nothing\nEmpty[] nothings\n\
================================================================================\n\
MSG: test_msgs/Inner\nint32 a\nstring b\nfloat64[] c\n\
================================================================================\n\
MSG: test_msgs/Empty\n",
    ),
    (
        "sensor_msgs/msg/JointState",
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n\
================================================================================\n\
MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
================================================================================\n\
MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n",
    ),
];

/// One CDR message of one of [`SCHEMAS`] (the first byte picks it).
pub fn cdr_message(data: &[u8]) {
    let Some((&pick, message)) = data.split_first() else {
        return;
    };
    thread_local! {
        static PARSED: Vec<Parsed> = SCHEMAS
            .iter()
            .map(|(name, text)| {
                let schema = Schema::parse(name, text).expect("built-in schema");
                let extractors = extractors(&schema);
                (schema, extractors)
            })
            .collect();
    }
    PARSED.with(|parsed| {
        let (schema, extractors) = &parsed[usize::from(pick) % parsed.len()];
        decode_both_ways(schema, extractors, message);
    });
}

/// A topic's schema and the extractors of its first numeric leaves.
type Parsed = (Schema, Vec<(String, FieldExtractor)>);

/// Everything the CLI does with a bag (`bag info`, `analyze`): open, list, read every message
/// and decode it with its topic's schema.
pub fn read_bag(path: &Path) {
    let bag = match Bag::open(path) {
        Ok(bag) => bag,
        Err(error) => {
            one_line(&error);
            return;
        }
    };
    if let Err(error) = bag.contents() {
        one_line(&error);
    }
    let mut schemas: HashMap<usize, Option<Parsed>> = HashMap::new();
    let read = bag.read(|topic, message| {
        let parsed = schemas.entry(topic.index).or_insert_with(|| {
            let schema = Schema::parse(&topic.type_name, &topic.schema_text).ok()?;
            let extractors = extractors(&schema);
            Some((schema, extractors))
        });
        if let Some((schema, extractors)) = parsed {
            decode_both_ways(schema, extractors, message.data);
        }
        Ok(())
    });
    if let Err(error) = read {
        one_line(&error);
    }
}

/// `data` as a bare `.mcap` file, read as the CLI reads a bag.
pub fn mcap_file(data: &[u8]) {
    with_scratch(|dir| {
        let path = dir.join("input.mcap");
        std::fs::write(&path, data).expect("scratch write");
        read_bag(&path);
    });
}

/// `bag recover` of `data` as a killed recording: whatever it saves is a valid bag.
pub fn recover_file(data: &[u8]) {
    with_scratch(|dir| {
        let input = dir.join("killed_0.mcap");
        std::fs::write(&input, data).expect("scratch write");
        let output = dir.join("recovered");
        check_recovery(&input, &output);
    });
}

/// Recovers `input` into `output` and reads the result back.
pub fn check_recovery(input: &Path, output: &PathBuf) {
    match recover::recover(input, output) {
        Ok(report) => {
            let bag = Bag::open(output).unwrap_or_else(|e| panic!("recovered bag: {e}"));
            let contents = bag
                .read(|_, _| Ok(()))
                .unwrap_or_else(|e| panic!("recovered bag: {e}"));
            assert_eq!(contents.message_count, report.messages);
            for file in &report.files {
                if let Some(why) = &file.stopped_by {
                    assert!(!why.contains('\n'), "{why:?}");
                }
            }
        }
        Err(error) => one_line(&error),
    }
}

//! The rosbag fuzz targets in bounded time, as CI runs them: the seed corpus (rosbag2's own
//! bags in tests/fixtures, a bag of our writer, the seeds in fuzz/seeds), every input a fuzzer
//! ever crashed on (fuzz/regressions), and proptest over mutated bags, CDR bytes and schema
//! texts. Each input goes through the same checks as in `cargo fuzz` (tests/fuzz_harness).
//! The long runs and their figures: BENCHMARKS.md, "Fuzzing".

mod fuzz_harness;

use fuzz_harness as harness;
use proptest::prelude::*;
use rosbag::cdr::CdrWriter;
use rosbag::qos::Qos;
use rosbag::{BagWriter, TopicSpec, WriterOptions};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Every file under `dir` (recursively), sorted.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            out.extend(files_under(&path));
        } else {
            out.push(path);
        }
    }
    out.sort();
    out
}

/// The inputs of one target in the repository: fuzz/seeds/<target> and fuzz/regressions/<target>.
fn committed_inputs(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    ["seeds", "regressions"]
        .iter()
        .flat_map(|kind| files_under(&repo().join("fuzz").join(kind).join(target)))
        .map(|path| {
            let data = std::fs::read(&path).unwrap();
            (path, data)
        })
        .collect()
}

/// A small bag of our own writer: two topics, a metadata record, zstd chunks.
fn own_bag() -> &'static [u8] {
    static BAG: OnceLock<Vec<u8>> = OnceLock::new();
    BAG.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("bag");
        let mut writer = BagWriter::create(
            &out,
            WriterOptions {
                chunk_size: 2048,
                ..WriterOptions::default()
            },
        )
        .unwrap();
        let (name, schema) = harness::SCHEMAS[0];
        let state = writer
            .add_topic(TopicSpec::new("/state", name, schema, &[Qos::reliable()]).unwrap())
            .unwrap();
        let float = writer
            .add_topic(
                TopicSpec::new(
                    "/v",
                    "std_msgs/msg/Float64",
                    "float64 data\n",
                    &[Qos::best_effort()],
                )
                .unwrap(),
            )
            .unwrap();
        writer
            .add_metadata("balancebot", [("k".to_string(), "v".to_string())].into())
            .unwrap();
        for i in 0..200u64 {
            let mut cdr = CdrWriter::new();
            cdr.time(i as i64 * 1_000_000)
                .string("base_link")
                .f64(i as f64)
                .f64(0.5)
                .f64(-0.25)
                .f64(1e-3);
            writer
                .write(state, i * 1_000_000, i, &cdr.into_bytes())
                .unwrap();
            let mut cdr = CdrWriter::new();
            cdr.f64(i as f64 * 0.1);
            writer
                .write(float, i * 1_000_000, i, &cdr.into_bytes())
                .unwrap();
        }
        writer.finish().unwrap();
        std::fs::read(out.join("bag_0.mcap")).unwrap()
    })
}

/// The .mcap files of tests/fixtures/rosbag2-jazzy (rosbag2's own bags) and ours.
fn seed_bags() -> &'static [Vec<u8>] {
    static BAGS: OnceLock<Vec<Vec<u8>>> = OnceLock::new();
    BAGS.get_or_init(|| {
        let mut bags: Vec<Vec<u8>> = files_under(&repo().join("tests/fixtures/rosbag2-jazzy"))
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
            .map(|p| std::fs::read(p).unwrap())
            .collect();
        bags.push(own_bag().to_vec());
        bags
    })
}

#[test]
fn seed_bags_and_regressions_read_and_recover() {
    assert!(seed_bags().len() >= 15);
    for bag in seed_bags() {
        harness::mcap_file(bag);
        harness::recover_file(bag);
    }
    for target in ["mcap_read", "bag_recover"] {
        for (path, data) in committed_inputs(target) {
            eprintln!("{}", path.display());
            harness::mcap_file(&data);
            harness::recover_file(&data);
        }
    }
}

#[test]
fn fixture_folders_read_and_recover() {
    let fixtures = repo().join("tests/fixtures/rosbag2-jazzy");
    for folder in [
        "talker",
        "bag_with_topics_and_service_events",
        "multiple_files",
        "wbag",
    ] {
        harness::read_bag(&fixtures.join(folder));
        let out = tempfile::tempdir().unwrap();
        harness::check_recovery(&fixtures.join(folder), &out.path().join("recovered"));
    }
}

#[test]
fn committed_cdr_and_schema_inputs() {
    for (path, data) in committed_inputs("cdr_decode") {
        eprintln!("{}", path.display());
        harness::cdr_message(&data);
    }
    for (path, data) in committed_inputs("msgdef_parse") {
        eprintln!("{}", path.display());
        harness::schema_and_message(&data);
    }
}

/// A bag with `edits` applied: bytes overwritten, a run of bytes inserted, the end cut.
fn mutated(bag: &[u8], edits: &[(usize, u8)], insert: &(usize, Vec<u8>), cut: usize) -> Vec<u8> {
    let mut data = bag.to_vec();
    for &(offset, byte) in edits {
        let len = data.len();
        data[offset % len] = byte;
    }
    let at = insert.0 % (data.len() + 1);
    data.splice(at..at, insert.1.iter().copied());
    let keep = data.len() - cut % (data.len() / 4 + 1);
    data.truncate(keep);
    data
}

/// Overwrites with lengths and counts that hostile files claim: 0, 2^31, 2^32 − 1, 2^63 …
fn hostile_u64() -> impl Strategy<Value = [u8; 8]> {
    prop_oneof![
        Just(u64::MAX),
        Just(1u64 << 63),
        Just(u64::from(u32::MAX)),
        Just(1u64 << 31),
        Just(1u64 << 40),
        Just(0u64),
        any::<u64>(),
    ]
    .prop_map(u64::to_le_bytes)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 160,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn mutated_bags_never_crash(
        pick in any::<prop::sample::Index>(),
        edits in prop::collection::vec((any::<usize>(), any::<u8>()), 0..6),
        long in prop::collection::vec((any::<usize>(), hostile_u64()), 0..3),
        insert in (any::<usize>(), prop::collection::vec(any::<u8>(), 0..16)),
        cut in any::<usize>(),
    ) {
        let bag = pick.get(seed_bags());
        let mut data = mutated(bag, &edits, &insert, cut);
        for (offset, bytes) in long {
            if data.len() > 8 {
                let at = offset % (data.len() - 8);
                data[at..at + 8].copy_from_slice(&bytes);
            }
        }
        harness::mcap_file(&data);
        harness::recover_file(&data);
    }

    #[test]
    fn random_bytes_after_the_magic_never_crash(tail in prop::collection::vec(any::<u8>(), 0..512)) {
        let mut data = b"\x89MCAP0\r\n".to_vec();
        data.extend_from_slice(&tail);
        harness::mcap_file(&data);
        harness::recover_file(&data);
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 2000,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn cdr_bytes_never_crash(data in prop::collection::vec(any::<u8>(), 0..256)) {
        harness::cdr_message(&data);
    }

    #[test]
    fn cdr_with_hostile_counts_never_crash(
        pick in any::<u8>(),
        data in prop::collection::vec(any::<u8>(), 0..128),
        counts in prop::collection::vec((any::<usize>(), prop_oneof![Just(u32::MAX), Just(1u32 << 31), any::<u32>()]), 1..4),
    ) {
        let mut data = [&[pick, 0, 1, 0, 0][..], &data].concat();
        for (offset, count) in counts {
            let at = 5 + offset % (data.len() - 4);
            let end = (at + 4).min(data.len());
            data[at..end].copy_from_slice(&count.to_le_bytes()[..end - at]);
        }
        harness::cdr_message(&data);
    }
}

/// A schema line: a type (primitive, nested, in any array form) and a name, or a constant.
fn schema_line() -> impl Strategy<Value = String> {
    let base = prop_oneof![
        Just("float64".to_string()),
        Just("int8".to_string()),
        Just("string".to_string()),
        Just("wstring".to_string()),
        Just("string<=3".to_string()),
        Just("bool".to_string()),
        Just("A".to_string()),
        Just("B".to_string()),
        Just("fuzz/C".to_string()),
        Just("Missing".to_string()),
        "[a-z]{1,3}(/[A-Z][a-z]{0,2})?".prop_map(|s| s),
    ];
    let arity = prop_oneof![
        Just(String::new()),
        Just("[]".to_string()),
        Just("[3]".to_string()),
        Just("[0]".to_string()),
        Just("[<=2]".to_string()),
        Just("[4294967296]".to_string()),
        Just("[18446744073709551615]".to_string()),
        (0usize..100_000_000_000).prop_map(|n| format!("[{n}]")),
    ];
    prop_oneof![
        4 => (base, arity, "[a-z_]{1,4}").prop_map(|(b, a, n)| format!("{b}{a} {n}")),
        1 => "[A-Z]{1,3}".prop_map(|n| format!("int32 {n}=3")),
        1 => "[ -~]{0,12}",
    ]
}

fn schema_section(name: &'static str) -> impl Strategy<Value = String> {
    prop::collection::vec(schema_line(), 0..5).prop_map(move |lines| {
        format!("================================================================================\nMSG: {name}\n{}\n", lines.join("\n"))
    })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 1000,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn schema_texts_never_crash(
        root in prop::collection::vec(schema_line(), 0..6),
        a in prop::option::of(schema_section("fuzz/A")),
        b in prop::option::of(schema_section("fuzz/B")),
        c in prop::option::of(schema_section("fuzz/C")),
        message in prop::collection::vec(any::<u8>(), 0..96),
    ) {
        let mut text = root.join("\n");
        text.push('\n');
        for section in [a, b, c].into_iter().flatten() {
            text.push_str(&section);
        }
        let mut data = text.into_bytes();
        data.push(0);
        data.extend_from_slice(&[0, 1, 0, 0]);
        data.extend_from_slice(&message);
        harness::schema_and_message(&data);
    }

    #[test]
    fn schema_bytes_never_crash(data in prop::collection::vec(any::<u8>(), 0..256)) {
        harness::schema_and_message(&data);
    }
}

/// Writes the starting corpora of the bag, CDR and schema targets into `$FUZZ_CORPUS/<target>`
/// from the fixtures, our own bag and any bags under `$FUZZ_EXTRA_BAGS` (fuzz/seed.sh runs it).
#[test]
#[ignore = "writes fuzzing corpora; run by fuzz/seed.sh"]
fn write_seed_corpus() {
    use rosbag::Bag;
    use rosbag::msgdef::Schema;
    let corpus = PathBuf::from(std::env::var("FUZZ_CORPUS").expect("FUZZ_CORPUS"));
    let mut bags: Vec<PathBuf> = files_under(&repo().join("tests/fixtures/rosbag2-jazzy"))
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    if let Ok(extra) = std::env::var("FUZZ_EXTRA_BAGS") {
        bags.extend(
            files_under(Path::new(&extra))
                .into_iter()
                .filter(|p| p.extension().is_some_and(|e| e == "mcap")),
        );
    }
    let own = corpus.join("own_bag.mcap");
    std::fs::create_dir_all(&corpus).unwrap();
    std::fs::write(&own, own_bag()).unwrap();
    bags.push(own.clone());
    let write = |target: &str, name: String, data: &[u8]| {
        let dir = corpus.join(target);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(name), data).unwrap();
    };
    for (n, path) in bags.iter().enumerate() {
        let data = std::fs::read(path).unwrap();
        write("mcap_read", format!("bag{n}.mcap"), &data);
        write("bag_recover", format!("bag{n}.mcap"), &data);
        let bag = Bag::open(path).unwrap();
        let mut seen = std::collections::HashMap::<usize, usize>::new();
        bag.read(|topic, message| {
            let count = seen.entry(topic.index).or_default();
            *count += 1;
            if *count > 3 {
                return Ok(());
            }
            let mut seed = topic.schema_text.clone().into_bytes();
            seed.push(0);
            seed.extend_from_slice(message.data);
            write(
                "msgdef_parse",
                format!("bag{n}-topic{}-{count}", topic.index),
                &seed,
            );
            let normalized = rosbag::msgdef::normalize_type_name(&topic.type_name);
            if let Some(pick) = harness::SCHEMAS
                .iter()
                .position(|(name, _)| *name == normalized)
            {
                let seed = [&[pick as u8][..], message.data].concat();
                write(
                    "cdr_decode",
                    format!("bag{n}-topic{}-{count}", topic.index),
                    &seed,
                );
            }
            Ok(())
        })
        .unwrap();
    }
    std::fs::remove_file(own).unwrap();
    // the mixed schema of SCHEMAS[2], every field filled in
    let mut cdr = CdrWriter::new();
    cdr.string("bounded").u32(2).u16(0x48).u16(0x49);
    cdr.f64(1.0).f64(2.0).f64(3.0);
    cdr.sequence_len(2).i16(-1).i16(2);
    cdr.sequence_len(1).u8(7);
    cdr.sequence_len(2).string("a").string("bc");
    cdr.u32(1).u16(0x41).u32(0);
    cdr.sequence_len(1)
        .i32(5)
        .string("x")
        .sequence_len(1)
        .f64(0.5);
    cdr.i32(1)
        .string("")
        .sequence_len(0)
        .i32(2)
        .string("y")
        .sequence_len(0);
    cdr.u8(0).sequence_len(2).u8(0).u8(0);
    write(
        "cdr_decode",
        "mixed".into(),
        &[&[2u8][..], &cdr.into_bytes()].concat(),
    );
    let (_, text) = harness::SCHEMAS[2];
    let _ = Schema::parse("test_msgs/msg/Mixed", text).unwrap();
}

// --- Regressions: each input that crashed a reader, as a test of its own ---------------------

fn write_temp(data: &[u8]) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("input.mcap");
    std::fs::write(&path, data).unwrap();
    (dir, path)
}

fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut out = vec![opcode];
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
    out
}

fn mcap_string(text: &str) -> Vec<u8> {
    [&(text.len() as u32).to_le_bytes()[..], text.as_bytes()].concat()
}

/// A file: magic, header, `records`, footer without summary, magic.
fn mcap_file(records: &[Vec<u8>]) -> Vec<u8> {
    let mut out = b"\x89MCAP0\r\n".to_vec();
    out.extend(record(
        0x01,
        &[mcap_string("ros2"), mcap_string("t")].concat(),
    ));
    for r in records {
        out.extend_from_slice(r);
    }
    out.extend(record(0x02, &[0u8; 20]));
    out.extend_from_slice(b"\x89MCAP0\r\n");
    out
}

/// Found by `cargo fuzz run mcap_read` (fuzz/regressions/mcap_read/uncompressed-chunk-overrun):
/// inside an uncompressed chunk, a record whose length runs past the chunk's end made mcap
/// 0.26's reader subtract past zero (a panic with overflow checks; without them it read on
/// through the records after the chunk as if they were inside it). Chunks are now walked by
/// rosbag, every length checked against what the chunk holds.
#[test]
fn a_record_overrunning_its_uncompressed_chunk_is_an_error() {
    let schema = record(
        0x03,
        &[
            &1u16.to_le_bytes()[..],
            &mcap_string("std_msgs/msg/Float64"),
            &mcap_string("ros2msg"),
            &mcap_string("float64 data\n"),
        ]
        .concat(),
    );
    let channel = record(
        0x04,
        &[
            &1u16.to_le_bytes()[..],
            &1u16.to_le_bytes(),
            &mcap_string("/x"),
            &mcap_string("cdr"),
            &0u32.to_le_bytes(),
        ]
        .concat(),
    );
    let mut inner = [schema.clone(), channel.clone()].concat();
    // a message claiming 64 bytes where the chunk holds 20 more
    let mut message = vec![0x05];
    message.extend_from_slice(&64u64.to_le_bytes());
    message.extend_from_slice(&[1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
    inner.extend_from_slice(&message);
    let mut chunk = Vec::new();
    chunk.extend_from_slice(&[0u8; 16]);
    chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes());
    chunk.extend_from_slice(&0u32.to_le_bytes());
    chunk.extend_from_slice(&mcap_string(""));
    chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes());
    chunk.extend_from_slice(&inner);
    // after the chunk, a message record of its own: the old reader took it for chunk content
    let mut after = vec![
        1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    ];
    after.extend_from_slice(&CdrWriter::new().f64(1.0).clone().into_bytes());
    let data = mcap_file(&[schema, channel, record(0x06, &chunk), record(0x05, &after)]);
    let (_dir, path) = write_temp(&data);
    let bag = rosbag::Bag::open(&path).unwrap();
    let error = bag.read(|_, _| Ok(())).unwrap_err().to_string();
    assert!(
        error.contains("Chunk ended in the middle of a record"),
        "{error}"
    );
    harness::mcap_file(&data);
    harness::recover_file(&data);
}

/// An attachment record without its CRC: mcap 0.26's record parser sliced past its end (a
/// panic in any build). Found by `cargo fuzz run bag_recover`; the layout is now checked first.
#[test]
fn an_attachment_without_its_crc_is_an_error() {
    let mut body = Vec::new();
    body.extend_from_slice(&[0u8; 16]);
    body.extend_from_slice(&mcap_string(""));
    body.extend_from_slice(&mcap_string(""));
    body.extend_from_slice(&0u64.to_le_bytes());
    let data = mcap_file(&[record(0x09, &body)]);
    let (dir, path) = write_temp(&data);
    let report = rosbag::recover::recover(&path, &dir.path().join("out")).unwrap();
    let stopped = report.files[0].stopped_by.as_deref().unwrap_or_default();
    assert!(
        stopped.contains("opcode 0x09") && stopped.contains("only 0 are left"),
        "{stopped}"
    );
    harness::mcap_file(&data);
}

/// A summary whose metadata index points past the end of the address space: mcap 0.26's
/// `read::metadata` added offset and length unchecked and sliced with the wrapped sum (a panic
/// in any build). Found by reading the code behind `bag info`; rosbag reads indexed metadata
/// itself now.
#[test]
fn a_metadata_index_beyond_the_file_is_an_error() {
    let mut data = own_bag().to_vec();
    let needle = [&[0x0Du8][..], &30u64.to_le_bytes()].concat();
    let at = data
        .windows(needle.len())
        .position(|w| w == needle)
        .expect("a metadata index record of the `balancebot` record");
    data[at + 9..at + 17].copy_from_slice(&(u64::MAX - 5).to_le_bytes());
    // the footer's summary CRC, zeroed so the edit is not caught as a bad CRC first
    let crc_at = data.len() - 8 - 4;
    data[crc_at..crc_at + 4].fill(0);
    let (_dir, path) = write_temp(&data);
    let error = rosbag::Bag::open(&path)
        .unwrap()
        .contents()
        .unwrap_err()
        .to_string();
    assert!(error.contains("Index offset"), "{error}");
    harness::mcap_file(&data);
}

/// Found by the proptest schema harness above (`schema_texts_never_crash`): a fixed array
/// `float64[137438953472]` made `decode` allocate for every element the schema promised before
/// reading one (an abort). Fixed counts are checked against the bytes left now.
#[test]
fn a_fixed_array_longer_than_the_message_is_an_error() {
    let schema = rosbag::msgdef::Schema::parse("a/msg/B", "float64[137438953472] x\n").unwrap();
    let error = rosbag::cdr::decode(&schema, &[0, 1, 0, 0, 0, 0, 0, 0]).unwrap_err();
    assert!(
        matches!(error, rosbag::cdr::CdrError::Truncated { .. }),
        "{error}"
    );
    let extractor = rosbag::cdr::FieldExtractor::new(&schema, "x[137438953471]").unwrap();
    assert!(extractor.extract(&[0, 1, 0, 0]).is_err());
}

/// Found by `schema_bytes_never_crash`: a schema line holding a lone carriage return was
/// quoted in the error, which then spanned two lines.
#[test]
fn schema_errors_stay_on_one_line() {
    let error = rosbag::msgdef::Schema::parse("a/msg/B", "uint8 a\n===\nx\ry\n").unwrap_err();
    let error = format!("{error}");
    assert!(!error.contains('\r') && !error.contains('\n'), "{error:?}");
}

/// A chain of 30 000 nested types: checking it for cycles recursed once per type (a stack
/// overflow on a test thread), and resolving 20 000 unqualified names compared every name with
/// every type (quadratic). Both are bounded now: nesting stops at `MAX_DEPTH`, names are looked
/// up in a map.
#[test]
fn deep_and_wide_schemas_are_refused_or_parsed_quickly() {
    use std::fmt::Write as _;
    let mut deep = String::from("T1 next\n");
    for i in 1..30_000 {
        let _ = write!(deep, "====\nMSG: p/T{i}\nT{} next\n", i + 1);
    }
    deep.push_str("====\nMSG: p/T30000\nuint8 end\n");
    let started = std::time::Instant::now();
    let error = rosbag::msgdef::Schema::parse("p/msg/Root", &deep).unwrap_err();
    assert!(error.to_string().contains("more than 64 levels"), "{error}");
    let mut wide = String::new();
    for i in 0..20_000 {
        let _ = writeln!(wide, "W{i} f{i}");
    }
    for i in 0..20_000 {
        let _ = write!(wide, "====\nMSG: q{i}/W{i}\nuint8 v\n");
    }
    let schema = rosbag::msgdef::Schema::parse("p/msg/Wide", &wide).unwrap();
    assert_eq!(schema.types.len(), 20_001);
    assert!(started.elapsed().as_secs() < 20, "{:?}", started.elapsed());
}

/// `T[0]` arrays take no bytes: refused (rosidl refuses them too), so that every type takes at
/// least one byte and a count can always be checked against the bytes left.
#[test]
fn zero_length_arrays_are_refused() {
    let error = rosbag::msgdef::Schema::parse("a/msg/B", "uint8[0] nothing\n").unwrap_err();
    assert!(error.to_string().contains("bad array type"), "{error}");
}

/// Found by `cargo fuzz run mcap_read` and `bag_recover` (fuzz/regressions/*/schema-of-no-types):
/// a channel without a schema gets the type name "", and `Schema::parse("", "")` gave a schema
/// of no types, past whose end decoding and hashing indexed (a panic).
#[test]
fn a_schema_of_no_types_is_an_error() {
    for (name, text) in [("", ""), ("", "\n\n"), ("", "   ")] {
        let error = rosbag::msgdef::Schema::parse(name, text).unwrap_err();
        assert!(
            error.to_string().contains("no message definition"),
            "{error}"
        );
    }
    // an empty text of a named type is a type without fields, as before
    let schema = rosbag::msgdef::Schema::parse("std_msgs/msg/Empty", "").unwrap();
    assert!(schema.root_type().fields.is_empty());
}

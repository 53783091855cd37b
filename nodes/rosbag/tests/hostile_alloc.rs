//! Hostile files never make a reader allocate more than a bounded amount: a counting global
//! allocator (per thread, so the tests of this binary can run in parallel) records the peak of
//! live heap bytes while a reader works through a small file that claims gigabytes (a record,
//! a chunk's sizes, a CDR sequence count of 2^32 − 1, a schema's fixed array of 10^12
//! elements). The bound is [`rosbag::reader::MIN_RECORD_LIMIT`] (what a reader may hold for one
//! record of a small file) plus a little; the allocator refuses any single request over
//! [`REFUSE_ABOVE`], so a regression aborts this test binary instead of the machine.

use rosbag::cdr::{self, CdrWriter};
use rosbag::msgdef::Schema;
use rosbag::qos::Qos;
use rosbag::{Bag, BagWriter, TopicSpec, WriterOptions, recover};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;

/// Single allocations larger than this fail (the test binary then aborts with "memory
/// allocation of N bytes failed").
const REFUSE_ABOVE: usize = 512 << 20;

struct Counting;

thread_local! {
    static LIVE: Cell<usize> = const { Cell::new(0) };
    static PEAK: Cell<usize> = const { Cell::new(0) };
}

fn grow(bytes: usize) {
    let _ = LIVE.try_with(|live| {
        let now = live.get() + bytes;
        live.set(now);
        let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now)));
    });
}

fn shrink(bytes: usize) {
    let _ = LIVE.try_with(|live| live.set(live.get().saturating_sub(bytes)));
}

// SAFETY: every call goes to the system allocator unchanged; the counters are plain
// thread-local cells with const initialisers (no allocation, no destructor).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > REFUSE_ABOVE {
            return std::ptr::null_mut();
        }
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            grow(layout.size());
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > REFUSE_ABOVE {
            return std::ptr::null_mut();
        }
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            grow(layout.size());
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        shrink(layout.size());
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > REFUSE_ABOVE {
            return std::ptr::null_mut();
        }
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            shrink(layout.size());
            grow(new_size);
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Peak live heap bytes of this thread while `f` runs, above what was live before it.
fn peak_during<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let base = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(base));
    let result = f();
    (result, PEAK.with(Cell::get) - base)
}

/// What a reader may hold for one record of a small file, plus slack for the reader's own
/// bookkeeping (maps, topic lists, error strings).
fn bound() -> usize {
    rosbag::reader::MIN_RECORD_LIMIT + (2 << 20)
}

// --- MCAP records by hand -------------------------------------------------------------------

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    record_claiming(opcode, body.len() as u64, body)
}

/// A record whose length field says `claimed` whatever the body holds.
fn record_claiming(opcode: u8, claimed: u64, body: &[u8]) -> Vec<u8> {
    let mut out = vec![opcode];
    out.extend_from_slice(&claimed.to_le_bytes());
    out.extend_from_slice(body);
    out
}

fn string(text: &str) -> Vec<u8> {
    let mut out = (text.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(text.as_bytes());
    out
}

fn header() -> Vec<u8> {
    record(0x01, &[string("ros2"), string("hostile")].concat())
}

/// A chunk header claiming `uncompressed` bytes and `compressed` bytes of records, followed
/// by `records`.
fn chunk(uncompressed: u64, compression: &str, compressed: u64, records: &[u8]) -> Vec<u8> {
    let mut body = Vec::new();
    body.extend_from_slice(&0u64.to_le_bytes());
    body.extend_from_slice(&0u64.to_le_bytes());
    body.extend_from_slice(&uncompressed.to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes());
    body.extend_from_slice(&string(compression));
    body.extend_from_slice(&compressed.to_le_bytes());
    body.extend_from_slice(records);
    record(0x06, &body)
}

fn file(records: &[Vec<u8>], end_magic: bool) -> Vec<u8> {
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&header());
    for r in records {
        out.extend_from_slice(r);
    }
    if end_magic {
        // footer without a summary, then the end magic
        out.extend_from_slice(&record(0x02, &[0u8; 20]));
        out.extend_from_slice(MAGIC);
    }
    out
}

/// A zstd frame that decompresses to `n` zero bytes (an RLE block per 128 KiB), a few bytes
/// per block: a small file that honestly inflates.
fn zstd_zeros(n: usize) -> Vec<u8> {
    let mut out = vec![0x28, 0xb5, 0x2f, 0xfd, 0x00]; // magic, frame header without size
    // Frame_Header_Descriptor 0x00 needs a window descriptor: 0x50 is a 2^20-byte window
    out.push(0x50);
    let mut left = n;
    while left > 0 {
        let size = left.min(128 * 1024);
        left -= size;
        let last = u32::from(left == 0);
        let block = last | (1 << 1) | ((size as u32) << 3); // RLE block
        out.extend_from_slice(&block.to_le_bytes()[..3]);
        out.push(0);
    }
    out
}

/// Every reader of a file: bag open, contents, a pass over the messages decoding each, and
/// recovery.
fn read_everything(path: &Path) {
    if let Ok(bag) = Bag::open(path) {
        let _ = bag.contents();
        let _ = bag.read(|topic, message| {
            if let Ok(schema) = Schema::parse(&topic.type_name, &topic.schema_text) {
                let _ = cdr::decode(&schema, message.data);
            }
            Ok(())
        });
    }
    let out = tempfile::tempdir().unwrap();
    let _ = recover::recover(path, &out.path().join("recovered"));
}

fn assert_bounded(name: &str, data: &[u8]) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("{name}.mcap"));
    std::fs::write(&path, data).unwrap();
    let ((), peak) = peak_during(|| read_everything(&path));
    assert!(
        peak <= bound(),
        "{name}: peak {peak} bytes > bound {} bytes",
        bound()
    );
}

#[test]
fn a_record_claiming_exabytes() {
    for claimed in [u64::MAX, 1 << 62, 1 << 40, 4 << 30] {
        for opcode in [0x01, 0x03, 0x04, 0x05, 0x06, 0x09, 0x0C, 0x0F] {
            let data = file(&[record_claiming(opcode, claimed, &[0u8; 64])], true);
            assert_bounded(&format!("record-{opcode:02x}-{claimed}"), &data);
            let data = file(&[record_claiming(opcode, claimed, &[0u8; 64])], false);
            assert_bounded(&format!("record-{opcode:02x}-{claimed}-cut"), &data);
        }
    }
}

#[test]
fn a_chunk_claiming_gigabytes() {
    let message = record(0x05, &[0u8; 30]);
    for uncompressed in [u64::MAX, 4 << 30, 1 << 40] {
        for (compression, records) in [
            ("", message.clone()),
            ("zstd", zstd_zeros(4096)),
            ("lz4", vec![0u8; 64]),
        ] {
            for compressed in [records.len() as u64, u64::MAX, 4 << 30] {
                let data = file(
                    &[chunk(uncompressed, compression, compressed, &records)],
                    true,
                );
                assert_bounded(
                    &format!("chunk-{compression}-{uncompressed}-{compressed}"),
                    &data,
                );
            }
        }
    }
}

#[test]
fn a_compressed_record_claiming_gigabytes() {
    // inside a zstd chunk: a message record whose length field claims 4 GiB
    let mut inner = record_claiming(0x05, 4 << 30, &[0u8; 32]);
    inner.resize(4096, 0);
    let compressed = zstd_literal(&inner);
    let data = file(
        &[chunk(4 << 30, "zstd", compressed.len() as u64, &compressed)],
        true,
    );
    assert_bounded("compressed-record", &data);
}

/// A zstd frame holding `data` as one raw block (no compression).
fn zstd_literal(data: &[u8]) -> Vec<u8> {
    let mut out = vec![0x28, 0xb5, 0x2f, 0xfd, 0x00, 0x50];
    let block = 1 | ((data.len() as u32) << 3); // last, raw
    out.extend_from_slice(&block.to_le_bytes()[..3]);
    out.extend_from_slice(data);
    out
}

#[test]
fn a_zstd_bomb_costs_at_most_the_record_limit() {
    // 64 MiB of zeros in a few KB: the chunk is inflated, but never beyond the record limit
    let zeros = zstd_zeros(64 << 20);
    let data = file(&[chunk(64 << 20, "zstd", zeros.len() as u64, &zeros)], true);
    assert!(data.len() < 4096);
    assert_bounded("zstd-bomb", &data);
    // and one that inflates beyond what its header declares stops at the declaration
    let zeros = zstd_zeros(256 << 20);
    let data = file(&[chunk(1 << 20, "zstd", zeros.len() as u64, &zeros)], true);
    assert_bounded("zstd-bomb-undeclared", &data);
}

/// A real bag of our writer with one topic of `schema_text` and one message.
fn bag_with(schema_text: &str, message: &[u8]) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bag");
    let mut writer = BagWriter::create(&out, WriterOptions::default()).unwrap();
    let topic = writer
        .add_topic(TopicSpec {
            name: "/hostile".into(),
            type_name: "fuzz/msg/Hostile".into(),
            schema_encoding: "ros2msg".into(),
            schema_text: schema_text.into(),
            qos_text: rosbag::qos::to_yaml(&[Qos::reliable()]),
            type_hash: String::new(),
        })
        .unwrap();
    writer.write(topic, 1, 1, message).unwrap();
    writer.finish().unwrap();
    std::fs::read(out.join("bag_0.mcap")).unwrap()
}

#[test]
fn a_cdr_sequence_count_of_2_pow_32() {
    for schema in [
        "float64[] data\n",
        "string[] names\n",
        "Inner[] items\n================================================================================\nMSG: fuzz/Inner\n",
    ] {
        let mut message = CdrWriter::new();
        message.u32(u32::MAX);
        let mut bytes = message.into_bytes();
        bytes.extend_from_slice(&[0u8; 16]);
        assert_bounded("sequence", &bag_with(schema, &bytes));
    }
}

#[test]
fn a_schema_with_a_fixed_array_of_a_trillion() {
    for schema in [
        "float64[1000000000000] data\n",
        "Inner[1000000000000] items\n================================================================================\nMSG: fuzz/Inner\nuint8[0] nothing\n",
        "string[4294967296] names\n",
    ] {
        let mut bytes = CdrWriter::new().into_bytes();
        bytes.extend_from_slice(&[0u8; 64]);
        assert_bounded("fixed-array", &bag_with(schema, &bytes));
    }
}

#[test]
fn the_bound_catches_a_reader_that_trusts_a_count() {
    // the counter itself: an allocation sized by a hostile count shows in the peak
    let count = 48usize << 20;
    let ((), peak) = peak_during(|| {
        let v: Vec<u8> = Vec::with_capacity(count);
        drop(v);
    });
    assert!(peak >= count, "{peak}");
}

/// Found by `cargo fuzz run mcap_read` and `bag_recover` (libFuzzer's malloc limit; the inputs
/// are in fuzz/regressions): mcap 0.26 allocates a string field's claimed length before reading
/// it, so a 100-byte channel record claiming a 1.9 GB topic name allocated 1.9 GB. Layouts are
/// checked against the record's body first.
#[test]
fn a_string_claiming_4_gib() {
    let huge = u32::MAX - 16;
    // in the data section: a channel whose topic name claims 4 GiB
    let mut channel = vec![1, 0, 1, 0];
    channel.extend_from_slice(&huge.to_le_bytes());
    channel.extend_from_slice(b"/topic");
    let data = file(&[record(0x04, &channel)], true);
    assert_bounded("channel-topic", &data);
    // a schema name, a metadata key, an attachment's media type
    let mut schema = vec![1, 0];
    schema.extend_from_slice(&huge.to_le_bytes());
    assert_bounded("schema-name", &file(&[record(0x03, &schema)], true));
    let mut metadata = string("m");
    metadata.extend_from_slice(&64u32.to_le_bytes());
    metadata.extend_from_slice(&huge.to_le_bytes());
    metadata.extend_from_slice(&[0u8; 60]);
    assert_bounded("metadata-key", &file(&[record(0x0C, &metadata)], true));
    let mut attachment = vec![0u8; 16];
    attachment.extend_from_slice(&string("a"));
    attachment.extend_from_slice(&huge.to_le_bytes());
    assert_bounded(
        "attachment-media-type",
        &file(&[record(0x09, &attachment)], true),
    );
    // in the summary section, which `bag info` reads first
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&header());
    out.extend_from_slice(&record(0x0F, &[0u8; 4]));
    let summary_start = out.len() as u64;
    out.extend_from_slice(&record(0x03, &schema));
    let mut footer = summary_start.to_le_bytes().to_vec();
    footer.extend_from_slice(&[0u8; 12]);
    out.extend_from_slice(&record(0x02, &footer));
    out.extend_from_slice(MAGIC);
    assert_bounded("summary-schema-name", &out);
}

//! Streaming bag reader: a rosbag2 folder (metadata.yaml, split files in order) or a bare
//! `.mcap` file. Passes over the messages read the file through one chunk-sized buffer (plain
//! reads: pages of a memory map stay in the process's resident set once touched, so a map would
//! grow RSS to the file's size); the summary and the magic checks use a map, which touches only
//! the few pages they read.
//!
//! Topics come from the MCAP channels, never from metadata.yaml (rosbag2 itself has written
//! metadata.yaml files whose QoS text disagrees with the channels); metadata.yaml only gives
//! the order of the split files.

use crate::error::{BagError, Problem, io_error};
use crate::records;
use mcap::records::Record;
use memmap2::Mmap;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::Read as _;
use std::path::{Path, PathBuf};

/// Channel-metadata keys rosbag2 writes.
pub const QOS_KEY: &str = "offered_qos_profiles";
pub const TYPE_HASH_KEY: &str = "topic_type_hash";

/// The most a reader holds for one record (and as compressed input for it) when the file is
/// smaller than this: a record inside a compressed chunk may inflate beyond the file's size,
/// bytes. A hostile small file (a record or chunk claiming gigabytes) costs at most this.
pub const MIN_RECORD_LIMIT: usize = 64 << 20;
/// The most a reader ever holds for one record, whatever the file's size, bytes.
pub const MAX_RECORD_LIMIT: usize = 1 << 30;

/// The record-length limit for a file of `file_len` bytes: the file's size, within
/// [`MIN_RECORD_LIMIT`, `MAX_RECORD_LIMIT`].
pub fn record_limit(file_len: u64) -> usize {
    usize::try_from(file_len)
        .unwrap_or(usize::MAX)
        .clamp(MIN_RECORD_LIMIT, MAX_RECORD_LIMIT)
}

/// One topic of a bag (the same name and type across split files is one topic).
#[derive(Clone, Debug, PartialEq)]
pub struct Topic {
    /// Position in [`BagContents::topics`]; what [`Bag::read`] hands to its callback.
    pub index: usize,
    pub name: String,
    /// The schema name as stored (`pkg/msg/Type`, or old-style `pkg/Type`).
    pub type_name: String,
    pub schema_encoding: String,
    pub schema_text: String,
    pub message_encoding: String,
    /// The `offered_qos_profiles` text of the channel, if any.
    pub qos_text: Option<String>,
    /// The `topic_type_hash` of the channel, if any (may be empty).
    pub type_hash: Option<String>,
    pub message_count: u64,
}

/// One MCAP metadata record (provenance, the `rosbag2` record, …).
#[derive(Clone, Debug, PartialEq)]
pub struct MetadataRecord {
    pub name: String,
    pub entries: BTreeMap<String, String>,
}

/// What a pass over a bag found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BagContents {
    pub topics: Vec<Topic>,
    pub metadata: Vec<MetadataRecord>,
    pub message_count: u64,
    /// Smallest and largest log time, ns.
    pub log_time_range: Option<(u64, u64)>,
}

/// A message handed to [`Bag::read`]'s callback.
#[derive(Clone, Copy, Debug)]
pub struct MessageView<'a> {
    pub log_time: u64,
    pub publish_time: u64,
    pub data: &'a [u8],
}

/// An opened bag: its files, validated (non-empty, MCAP magic at both ends).
#[derive(Debug)]
pub struct Bag {
    path: PathBuf,
    files: Vec<PathBuf>,
}

/// A file mapped into memory after the basic checks.
pub(crate) struct MappedFile {
    pub path: PathBuf,
    pub map: Mmap,
}

/// Maps `path` and checks its start magic; `require_end` also checks the end magic.
pub(crate) fn map_file(path: &Path, require_end: bool) -> Result<MappedFile, BagError> {
    let file = File::open(path).map_err(|e| io_error(path, e))?;
    let len = file.metadata().map_err(|e| io_error(path, e))?.len();
    if len == 0 {
        return Err(BagError::new(path, Problem::ZeroLength));
    }
    // SAFETY: the map is read-only; a file changed by another process while mapped could show
    // torn data, which the MCAP parser then reports as corrupt rather than reading out of bounds.
    let map = unsafe { Mmap::map(&file) }.map_err(|e| io_error(path, e))?;
    if map.len() < mcap::MAGIC.len() || &map[..mcap::MAGIC.len()] != mcap::MAGIC {
        return Err(BagError::new(path, Problem::WrongMagic));
    }
    if require_end && (map.len() < 2 * mcap::MAGIC.len() || &map[map.len() - 8..] != mcap::MAGIC) {
        return Err(BagError::new(
            path,
            Problem::Truncated(
                "no end magic (the recording did not finish); `balancebot bag recover` saves its complete chunks"
                    .into(),
            ),
        ));
    }
    Ok(MappedFile {
        path: path.to_path_buf(),
        map,
    })
}

/// `name_12.mcap` → (`name`, 12), so split files sort numerically.
pub(crate) fn split_key(path: &Path) -> (String, u64, String) {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    match stem.rsplit_once('_') {
        Some((base, number)) if number.parse::<u64>().is_ok() => {
            (base.to_string(), number.parse().unwrap_or(0), stem.clone())
        }
        _ => (stem.clone(), 0, stem),
    }
}

/// The .mcap files of a bag folder, in recording order.
pub(crate) fn bag_files(path: &Path) -> Result<Vec<PathBuf>, BagError> {
    let metadata_path = path.join("metadata.yaml");
    if metadata_path.is_file() {
        let text =
            std::fs::read_to_string(&metadata_path).map_err(|e| io_error(&metadata_path, e))?;
        let yaml: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text)
            .map_err(|e| BagError::new(&metadata_path, Problem::BadMetadata(e.to_string())))?;
        let info = &yaml["rosbag2_bagfile_information"];
        if info.is_null() {
            return Err(BagError::new(
                &metadata_path,
                Problem::BadMetadata("no `rosbag2_bagfile_information`".into()),
            ));
        }
        if let Some(storage) = info["storage_identifier"].as_str()
            && storage != "mcap"
        {
            return Err(BagError::new(
                &metadata_path,
                Problem::NotABag(format!("storage `{storage}` is not supported (only mcap)")),
            ));
        }
        let paths = info["relative_file_paths"].as_sequence().ok_or_else(|| {
            BagError::new(
                &metadata_path,
                Problem::BadMetadata("no `relative_file_paths` list".into()),
            )
        })?;
        let mut files = Vec::new();
        for entry in paths {
            let relative = entry.as_str().ok_or_else(|| {
                BagError::new(
                    &metadata_path,
                    Problem::BadMetadata("a relative_file_paths entry is not a string".into()),
                )
            })?;
            let file = path.join(relative);
            if !file.is_file() {
                return Err(BagError::new(
                    &metadata_path,
                    Problem::BadMetadata(format!("lists `{relative}`, which does not exist")),
                ));
            }
            files.push(file);
        }
        if files.is_empty() {
            return Err(BagError::new(
                &metadata_path,
                Problem::BadMetadata("`relative_file_paths` is empty".into()),
            ));
        }
        return Ok(files);
    }
    let entries = std::fs::read_dir(path).map_err(|e| io_error(path, e))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    if files.is_empty() {
        return Err(BagError::new(
            path,
            Problem::NotABag("the folder has neither metadata.yaml nor .mcap files".into()),
        ));
    }
    files.sort_by_key(|p| split_key(p));
    Ok(files)
}

/// Why a parse error in the middle of a file happened: a cut file reports an EOF.
pub(crate) fn mcap_problem(error: &records::ReadError) -> Problem {
    let text = error.to_string();
    if error.is_cut() {
        Problem::Truncated(format!(
            "{text}; `balancebot bag recover` saves its complete chunks"
        ))
    } else {
        Problem::Corrupt(text)
    }
}

/// Per-file state while records stream by.
#[derive(Default)]
struct FileState {
    schemas: HashMap<u16, (String, String, String)>,
    /// Channel id → topic index.
    channels: HashMap<u16, usize>,
}

impl Bag {
    /// Opens a bag folder or a bare `.mcap` file, checking every file's magic bytes.
    pub fn open(path: impl AsRef<Path>) -> Result<Bag, BagError> {
        let path = path.as_ref();
        let metadata = std::fs::metadata(path).map_err(|e| io_error(path, e))?;
        let files = if metadata.is_dir() {
            bag_files(path)?
        } else {
            vec![path.to_path_buf()]
        };
        for file in &files {
            map_file(file, true)?;
        }
        Ok(Bag {
            path: path.to_path_buf(),
            files,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Topics, per-topic counts and metadata records, from each file's summary (statistics)
    /// where it has one, otherwise by reading the file through.
    pub fn contents(&self) -> Result<BagContents, BagError> {
        let mut contents = BagContents::default();
        for path in &self.files {
            let file = map_file(path, true)?;
            if !summarise_file(&file, &mut contents)? {
                scan_file(&file.path, &mut contents, &mut |_, _| Ok(()))?;
            }
        }
        Ok(contents)
    }

    /// Streams every message of every file in order, calling `on_message` with its topic.
    /// Returns what the pass found (topics with counts, metadata records).
    pub fn read<F>(&self, mut on_message: F) -> Result<BagContents, BagError>
    where
        F: FnMut(&Topic, MessageView<'_>) -> Result<(), String>,
    {
        let mut contents = BagContents::default();
        for path in &self.files {
            map_file(path, true)?;
            scan_file(path, &mut contents, &mut on_message)?;
        }
        Ok(contents)
    }
}

fn topic_index(
    contents: &mut BagContents,
    name: &str,
    schema: Option<&(String, String, String)>,
    message_encoding: &str,
    metadata: &BTreeMap<String, String>,
) -> usize {
    let (type_name, schema_encoding, schema_text) = schema.cloned().unwrap_or_default();
    if let Some(topic) = contents
        .topics
        .iter()
        .find(|t| t.name == name && t.type_name == type_name)
    {
        return topic.index;
    }
    let index = contents.topics.len();
    contents.topics.push(Topic {
        index,
        name: name.to_string(),
        type_name,
        schema_encoding,
        schema_text,
        message_encoding: message_encoding.to_string(),
        qos_text: metadata.get(QOS_KEY).cloned(),
        type_hash: metadata.get(TYPE_HASH_KEY).cloned(),
        message_count: 0,
    });
    index
}

fn note_time(contents: &mut BagContents, start: u64, end: u64) {
    contents.log_time_range = Some(match contents.log_time_range {
        None => (start, end),
        Some((a, b)) => (a.min(start), b.max(end)),
    });
}

/// Fills `contents` from the file's summary; `false` when it has none with statistics.
fn summarise_file(file: &MappedFile, contents: &mut BagContents) -> Result<bool, BagError> {
    let fail = |error: records::ReadError| BagError::new(&file.path, mcap_problem(&error));
    let Some(summary) = records::read_summary(&file.map).map_err(fail)? else {
        return Ok(false);
    };
    let Some(stats) = &summary.stats else {
        return Ok(false);
    };
    for (id, channel) in &summary.channels {
        let schema = summary.schemas.get(&channel.schema_id);
        let index = topic_index(
            contents,
            &channel.topic,
            schema,
            &channel.message_encoding,
            &channel.metadata,
        );
        contents.topics[index].message_count +=
            stats.channel_message_counts.get(id).copied().unwrap_or(0);
    }
    contents.message_count += stats.message_count;
    if stats.message_count > 0 {
        note_time(contents, stats.message_start_time, stats.message_end_time);
    }
    for index in &summary.metadata_indexes {
        let record = records::indexed_metadata(&file.map, index).map_err(fail)?;
        contents.metadata.push(MetadataRecord {
            name: record.name,
            entries: record.metadata,
        });
    }
    Ok(true)
}

/// Why a pass over a file's records ended early.
pub(crate) enum StreamError {
    /// The file could not be read, or the caller's callback failed.
    Bag(BagError),
    /// A record is cut, malformed or larger than [`record_limit`] allows.
    Record(records::ReadError),
}

/// Streams the records of one file's data section that a reader uses (schemas, channels,
/// messages, metadata, attachments, the data end; index and summary records are skipped
/// unparsed): memory stays at about one chunk (at most [`record_limit`] of the file's size,
/// compressed and inflated), whatever the file's size or what its length fields claim. Reading
/// stops at the end of the data section, when `on_record` returns `Ok(false)`, or, with
/// `to_end_of_file` (a killed recording, read up to its cut), at the end of the file.
///
/// Chunks are inflated and walked here rather than by mcap's reader, whose walk over an
/// uncompressed chunk trusts the inner records' lengths (an overflow, found by fuzzing).
pub(crate) fn stream_records<F>(
    path: &Path,
    to_end_of_file: bool,
    mut on_record: F,
) -> Result<(), StreamError>
where
    F: FnMut(Record<'_>) -> Result<bool, BagError>,
{
    let mut input = File::open(path).map_err(|e| StreamError::Bag(io_error(path, e)))?;
    let length = input
        .metadata()
        .map_err(|e| StreamError::Bag(io_error(path, e)))?
        .len();
    let limit = record_limit(length);
    let mut reader = mcap::sans_io::LinearReader::new_with_options(
        mcap::sans_io::LinearReaderOptions::default()
            // a damaged length field cannot make the reader allocate more than this
            .with_record_length_limit(limit)
            .with_emit_chunks(true)
            .with_validate_chunk_crcs(false)
            .with_skip_end_magic(to_end_of_file),
    );
    let mut inflated = Vec::new();
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event.map_err(|e| StreamError::Record(e.into()))? {
            mcap::sans_io::LinearReadEvent::ReadRequest(need) => {
                let read = input
                    .read(reader.insert(need))
                    .map_err(|e| StreamError::Bag(io_error(path, e)))?;
                reader.notify_read(read);
                continue;
            }
            mcap::sans_io::LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        let mut hand_over = |opcode: u8, body: &[u8]| -> Result<bool, StreamError> {
            match records::parse_wanted(opcode, body).map_err(StreamError::Record)? {
                Some(record) => on_record(record).map_err(StreamError::Bag),
                None => Ok(true),
            }
        };
        let go_on = if opcode == mcap::records::op::CHUNK {
            let content =
                records::chunk_records(data, limit, &mut inflated).map_err(StreamError::Record)?;
            records::walk_records(content, &mut hand_over, || {
                StreamError::Record(mcap::McapError::UnexpectedEoc.into())
            })?
        } else {
            hand_over(opcode, data)?
        };
        if !go_on {
            break;
        }
    }
    Ok(())
}

/// Reads one file's data section record by record (see [`stream_records`]).
fn scan_file<F>(path: &Path, contents: &mut BagContents, on_message: &mut F) -> Result<(), BagError>
where
    F: FnMut(&Topic, MessageView<'_>) -> Result<(), String>,
{
    let mut state = FileState::default();
    let outcome = stream_records(path, false, |record| {
        match record {
            Record::Schema { header, data } => {
                state.schemas.insert(
                    header.id,
                    (
                        header.name,
                        header.encoding,
                        String::from_utf8_lossy(&data).into_owned(),
                    ),
                );
            }
            Record::Channel(channel) if !state.channels.contains_key(&channel.id) => {
                let schema = state.schemas.get(&channel.schema_id);
                let index = topic_index(
                    contents,
                    &channel.topic,
                    schema,
                    &channel.message_encoding,
                    &channel.metadata,
                );
                state.channels.insert(channel.id, index);
            }
            Record::Message { header, data } => {
                let Some(&index) = state.channels.get(&header.channel_id) else {
                    return Err(BagError::new(
                        path,
                        Problem::Corrupt(format!(
                            "a message refers to unknown channel {}",
                            header.channel_id
                        )),
                    ));
                };
                let topic = &mut contents.topics[index];
                topic.message_count += 1;
                contents.message_count += 1;
                let topic = &contents.topics[index];
                on_message(
                    topic,
                    MessageView {
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                        data: &data,
                    },
                )
                .map_err(|message| {
                    BagError::new(path, Problem::Decode(format!("{}: {message}", topic.name)))
                })?;
                note_time(contents, header.log_time, header.log_time);
            }
            Record::Metadata(record) => contents.metadata.push(MetadataRecord {
                name: record.name,
                entries: record.metadata,
            }),
            // The summary repeats schemas and channels; the data section has said it all.
            Record::DataEnd(_) => return Ok(false),
            _ => {}
        }
        Ok(true)
    });
    match outcome {
        Ok(()) => Ok(()),
        Err(StreamError::Bag(error)) => Err(error),
        Err(StreamError::Record(error)) => Err(BagError::new(path, mcap_problem(&error))),
    }
}

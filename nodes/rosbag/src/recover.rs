//! Recovery of a bag whose recording was killed: every message of every complete chunk (and
//! any messages written outside chunks) is rewritten into a new, valid bag.
//!
//! The input is never modified. A file is read record by record without requiring the end
//! magic; reading stops at the first record that is cut or unreadable, which for a killed
//! writer is the chunk it had not finished. Memory is about one record, as for the reader
//! ([`crate::reader::record_limit`]), whatever the file's length fields claim.

use crate::error::{BagError, Problem, io_error};
use crate::msgdef::Schema;
use crate::reader::{
    QOS_KEY, StreamError, TYPE_HASH_KEY, bag_files, map_file, split_key, stream_records,
};
use crate::typehash;
use crate::writer::{BagWriter, TopicId, TopicSpec, WriterOptions};
use mcap::records::Record;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// What recovery saved from one input file.
#[derive(Clone, Debug, PartialEq)]
pub struct RecoveredFile {
    pub path: PathBuf,
    pub messages: u64,
    /// Why reading stopped before the end of the file, if it did.
    pub stopped_by: Option<String>,
}

/// The outcome of [`recover`].
#[derive(Clone, Debug, PartialEq)]
pub struct RecoverReport {
    /// The new bag folder.
    pub output: PathBuf,
    pub files: Vec<RecoveredFile>,
    pub messages: u64,
    /// (topic, messages saved), in order of first appearance.
    pub topic_counts: Vec<(String, u64)>,
}

/// Default output for `input`: a sibling folder `<name>-recovered`.
pub fn default_output(input: &Path) -> PathBuf {
    let stem = if input.is_dir() {
        input.file_name()
    } else {
        input.file_stem()
    }
    .map(|s| s.to_string_lossy().into_owned())
    .unwrap_or_else(|| "bag".into());
    input
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .join(format!("{stem}-recovered"))
}

/// Rewrites what can be read of `input` (a bag folder or a `.mcap` file) into the new bag
/// folder `output`.
pub fn recover(input: &Path, output: &Path) -> Result<RecoverReport, BagError> {
    let metadata = std::fs::metadata(input).map_err(|e| io_error(input, e))?;
    let files = if metadata.is_dir() {
        recover_input_files(input)?
    } else {
        vec![input.to_path_buf()]
    };
    let mut writer = BagWriter::create(output, WriterOptions::default())?;
    let mut report_files = Vec::new();
    let mut topic_ids: HashMap<(String, String), TopicId> = HashMap::new();
    for path in &files {
        map_file(path, false)?;
        let mut schemas: HashMap<u16, (String, String, String)> = HashMap::new();
        let mut channels: HashMap<u16, TopicId> = HashMap::new();
        let mut messages = 0u64;
        let outcome = stream_records(path, true, |record| {
            match record {
                Record::Schema { header, data } => {
                    schemas.insert(
                        header.id,
                        (
                            header.name,
                            header.encoding,
                            String::from_utf8_lossy(&data).into_owned(),
                        ),
                    );
                }
                Record::Channel(channel) => {
                    let (type_name, schema_encoding, schema_text) =
                        schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                    let key = (channel.topic.clone(), type_name.clone());
                    let id = match topic_ids.get(&key) {
                        Some(&id) => id,
                        None => {
                            let type_hash = channel
                                .metadata
                                .get(TYPE_HASH_KEY)
                                .cloned()
                                .or_else(|| {
                                    Schema::parse(&type_name, &schema_text)
                                        .ok()
                                        .map(|s| typehash::rihs01(&s))
                                })
                                .unwrap_or_default();
                            let spec = TopicSpec {
                                name: channel.topic.clone(),
                                type_name,
                                schema_encoding,
                                schema_text,
                                qos_text: channel
                                    .metadata
                                    .get(QOS_KEY)
                                    .cloned()
                                    .unwrap_or_default(),
                                type_hash,
                            };
                            let id = writer.add_topic(spec)?;
                            topic_ids.insert(key, id);
                            id
                        }
                    };
                    channels.insert(channel.id, id);
                }
                Record::Message { header, data } => {
                    if let Some(&id) = channels.get(&header.channel_id) {
                        writer.write(id, header.log_time, header.publish_time, &data)?;
                        messages += 1;
                    }
                }
                Record::Metadata(record) if record.name != "rosbag2" => {
                    writer.add_metadata(&record.name, record.metadata)?;
                }
                Record::Attachment { header, data, .. } => {
                    writer.attach(&header.name, &header.media_type, header.log_time, &data)?;
                }
                Record::DataEnd(_) => return Ok(false),
                _ => {}
            }
            Ok(true)
        });
        let stopped_by = match outcome {
            Ok(()) => None,
            Err(StreamError::Record(error)) => Some(error.to_string().replace(['\n', '\r'], " ")),
            Err(StreamError::Bag(error)) => return Err(error),
        };
        report_files.push(RecoveredFile {
            path: path.clone(),
            messages,
            stopped_by,
        });
    }
    let summary = writer.finish()?;
    Ok(RecoverReport {
        output: output.to_path_buf(),
        messages: summary.message_count,
        topic_counts: summary.topic_counts,
        files: report_files,
    })
}

/// The files of a bag folder; a metadata.yaml may be absent or stale after a crash.
fn recover_input_files(input: &Path) -> Result<Vec<PathBuf>, BagError> {
    match bag_files(input) {
        Ok(files) => Ok(files),
        Err(error) if matches!(error.problem, Problem::BadMetadata(_)) => {
            // Fall back to the .mcap files present.
            let entries = std::fs::read_dir(input).map_err(|e| io_error(input, e))?;
            let mut files: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
                .collect();
            files.sort_by_key(|p| split_key(p));
            if files.is_empty() {
                return Err(error);
            }
            Ok(files)
        }
        Err(error) => Err(error),
    }
}

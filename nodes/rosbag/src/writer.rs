//! rosbag2 (Jazzy, version 9) bag writer: a folder `<dir>/` holding `<name>_<n>.mcap` files
//! and, once finished, `metadata.yaml`.
//!
//! Each file has profile `ros2`, `ros2msg` schemas, `cdr` channels with `offered_qos_profiles`
//! and `topic_type_hash`, zstd chunks, message indexes, statistics and a summary, and at the
//! end the `rosbag2` metadata record. A topic's QoS profiles are made once and written to its
//! channel as YAML text (MCAP metadata maps strings to strings) and to metadata.yaml and the
//! `rosbag2` record as a YAML sequence (what Jazzy's rosbag2 requires of a version 9 bag), the
//! same profiles in both, because readers (rosbags) compare the two.
//!
//! Durability: a chunk is closed and handed to the OS when it reaches
//! [`WriterOptions::chunk_size`], after [`WriterOptions::flush_interval`] of wall time, or after
//! [`WriterOptions::flush_every_messages`] messages, whichever comes first; a crash loses at most
//! the open chunk, and [`crate::recover`] saves the rest. metadata.yaml is written only by
//! [`BagWriter::finish`]: a provisional one would list no messages, and rosbags trusts it over
//! the file, silently reading nothing; a folder with `.mcap` files and no metadata.yaml is
//! instead recognised by [`crate::Bag::open`] and reported as an unfinished recording.

use crate::error::{BagError, Problem, io_error};
use crate::metadata::{
    BagMetadata, FileInformation, Nanoseconds, NanosecondsSinceEpoch, TopicMetadata,
    TopicWithMessageCount,
};
use crate::msgdef::Schema;
use crate::qos::{self, Qos};
use crate::reader::{QOS_KEY, TYPE_HASH_KEY};
use crate::typehash;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How a bag is written.
#[derive(Clone, Debug)]
pub struct WriterOptions {
    /// zstd-compress chunks (rosbag2's presets do; its plain default does not).
    pub compress: bool,
    /// Uncompressed bytes after which a chunk is closed (rosbag2's default: 768 KiB).
    pub chunk_size: u64,
    /// Longest wall time a message waits in an open chunk before it is flushed.
    pub flush_interval: Duration,
    /// Most messages held in an open chunk before it is flushed.
    pub flush_every_messages: u64,
    /// Start a new file once the current one holds this many bytes of message data.
    pub max_file_bytes: Option<u64>,
    /// Start a new file once the current one spans this much log time, ns.
    pub max_file_duration_ns: Option<u64>,
    /// Top-level `custom_data` of metadata.yaml (e.g. provenance in short form).
    pub custom_data: BTreeMap<String, String>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compress: true,
            chunk_size: 768 * 1024,
            flush_interval: Duration::from_millis(500),
            flush_every_messages: 100_000,
            max_file_bytes: None,
            max_file_duration_ns: None,
            custom_data: BTreeMap::new(),
        }
    }
}

/// A topic to record: name, type, complete `ros2msg` schema and offered QoS.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicSpec {
    pub name: String,
    pub type_name: String,
    pub schema_encoding: String,
    pub schema_text: String,
    /// The `offered_qos_profiles` YAML text of the channel, verbatim; metadata.yaml holds the
    /// same profiles parsed, as a sequence.
    pub qos_text: String,
    /// `RIHS01_…` or empty.
    pub type_hash: String,
}

impl TopicSpec {
    /// A `ros2msg` topic; the schema must parse (every dependency present), and its RIHS01
    /// hash is computed from it.
    pub fn new(
        name: &str,
        type_name: &str,
        schema_text: &str,
        qos: &[Qos],
    ) -> Result<Self, String> {
        let schema = Schema::parse(type_name, schema_text)
            .map_err(|e| format!("topic {name} ({type_name}): {e}"))?;
        Ok(Self {
            name: name.to_string(),
            type_name: type_name.to_string(),
            schema_encoding: "ros2msg".into(),
            schema_text: schema_text.to_string(),
            qos_text: qos::to_yaml(qos),
            type_hash: typehash::rihs01(&schema),
        })
    }
}

/// A registered topic, for [`BagWriter::write`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TopicId(usize);

struct TopicState {
    spec: TopicSpec,
    /// Channel id in the current file.
    channel_id: u16,
    message_count: u64,
}

struct FileState {
    relative_path: String,
    message_count: u64,
    data_bytes: u64,
    time_range: Option<(u64, u64)>,
}

/// What a finished bag holds.
#[derive(Clone, Debug, PartialEq)]
pub struct BagSummary {
    pub directory: PathBuf,
    pub files: Vec<PathBuf>,
    pub message_count: u64,
    /// (topic, messages) in registration order.
    pub topic_counts: Vec<(String, u64)>,
}

/// Writes one bag. Call [`finish`](Self::finish) for a complete bag (summary, metadata.yaml).
pub struct BagWriter {
    directory: PathBuf,
    name: String,
    options: WriterOptions,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    topics: Vec<TopicState>,
    topic_by_name: HashMap<String, TopicId>,
    /// Provenance records, repeated in every split file.
    metadata_records: Vec<mcap::records::Metadata>,
    files: Vec<FileState>,
    messages_since_flush: u64,
    last_flush: Instant,
    time_range: Option<(u64, u64)>,
}

impl BagWriter {
    /// Creates the folder `directory` (which must not exist or be empty) and its first file
    /// `<name>_0.mcap`, `name` being the folder's name.
    pub fn create(directory: impl AsRef<Path>, options: WriterOptions) -> Result<Self, BagError> {
        let directory = directory.as_ref().to_path_buf();
        if directory.exists() {
            let mut entries = std::fs::read_dir(&directory).map_err(|e| io_error(&directory, e))?;
            if entries.next().is_some() {
                return Err(BagError::new(
                    &directory,
                    Problem::Other("bag folder exists and is not empty".into()),
                ));
            }
        }
        std::fs::create_dir_all(&directory).map_err(|e| io_error(&directory, e))?;
        let name = directory
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .filter(|n| !n.is_empty() && n != "." && n != "..")
            .ok_or_else(|| {
                BagError::new(
                    &directory,
                    Problem::Other("the bag folder needs a name".into()),
                )
            })?;
        let mut writer = Self {
            directory,
            name,
            options,
            mcap: None,
            topics: Vec::new(),
            topic_by_name: HashMap::new(),
            metadata_records: Vec::new(),
            files: Vec::new(),
            messages_since_flush: 0,
            last_flush: Instant::now(),
            time_range: None,
        };
        writer.open_next_file()?;
        Ok(writer)
    }

    pub fn directory(&self) -> &Path {
        &self.directory
    }

    fn current_path(&self) -> PathBuf {
        match self.files.last() {
            Some(file) => self.directory.join(&file.relative_path),
            None => self.directory.clone(),
        }
    }

    fn fail(&self, error: impl std::fmt::Display) -> BagError {
        BagError::new(&self.current_path(), Problem::Other(error.to_string()))
    }

    fn open_next_file(&mut self) -> Result<(), BagError> {
        let relative_path = format!("{}_{}.mcap", self.name, self.files.len());
        let path = self.directory.join(&relative_path);
        let file = File::create(&path).map_err(|e| io_error(&path, e))?;
        let compression = self.options.compress.then_some(mcap::Compression::Zstd);
        // One compression thread: on two cores the default's worker pool was slower (measured).
        let mcap = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("balancebot-rosbag/", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .compression_threads(0)
            .chunk_size(Some(self.options.chunk_size))
            .create(BufWriter::with_capacity(1 << 16, file))
            .map_err(|e| BagError::new(&path, Problem::Other(e.to_string())))?;
        self.mcap = Some(mcap);
        self.files.push(FileState {
            relative_path,
            message_count: 0,
            data_bytes: 0,
            time_range: None,
        });
        for index in 0..self.topics.len() {
            self.topics[index].channel_id = self.add_channel(&self.topics[index].spec.clone())?;
        }
        let records = self.metadata_records.clone();
        for record in &records {
            self.mcap_writer()?
                .write_metadata(record)
                .map_err(|e| self.fail(e))?;
        }
        Ok(())
    }

    fn mcap_writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>, BagError> {
        let path = self.current_path();
        self.mcap
            .as_mut()
            .ok_or_else(|| BagError::new(&path, Problem::Other("bag already finished".into())))
    }

    fn add_channel(&mut self, spec: &TopicSpec) -> Result<u16, BagError> {
        let mut metadata = BTreeMap::new();
        metadata.insert(QOS_KEY.to_string(), spec.qos_text.clone());
        metadata.insert(TYPE_HASH_KEY.to_string(), spec.type_hash.clone());
        let path = self.current_path();
        let fail = |e: mcap::McapError| BagError::new(&path, Problem::Other(e.to_string()));
        let writer = self.mcap_writer()?;
        let schema_id = writer
            .add_schema(
                &spec.type_name,
                &spec.schema_encoding,
                spec.schema_text.as_bytes(),
            )
            .map_err(fail)?;
        writer
            .add_channel(schema_id, &spec.name, "cdr", &metadata)
            .map_err(fail)
    }

    /// Registers a topic; registering the same spec again returns the same id.
    pub fn add_topic(&mut self, spec: TopicSpec) -> Result<TopicId, BagError> {
        if let Some(&id) = self.topic_by_name.get(&spec.name) {
            if self.topics[id.0].spec == spec {
                return Ok(id);
            }
            return Err(self.fail(format!(
                "topic {} registered twice with different type, schema or QoS",
                spec.name
            )));
        }
        let channel_id = self.add_channel(&spec)?;
        let id = TopicId(self.topics.len());
        self.topic_by_name.insert(spec.name.clone(), id);
        self.topics.push(TopicState {
            spec,
            channel_id,
            message_count: 0,
        });
        Ok(id)
    }

    /// The id of a registered topic.
    pub fn topic_id(&self, name: &str) -> Option<TopicId> {
        self.topic_by_name.get(name).copied()
    }

    /// Adds a provenance metadata record (repeated in every split file).
    pub fn add_metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), BagError> {
        let record = mcap::records::Metadata {
            name: name.to_string(),
            metadata: entries,
        };
        self.mcap_writer()?
            .write_metadata(&record)
            .map_err(|e| self.fail(e))?;
        self.metadata_records.push(record);
        Ok(())
    }

    /// Attaches a file (e.g. a parameter file used for the run) to the current file.
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        let attachment = mcap::Attachment {
            log_time: log_time_ns,
            create_time: log_time_ns,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data: std::borrow::Cow::Borrowed(data),
        };
        self.mcap_writer()?
            .attach(&attachment)
            .map_err(|e| self.fail(e))
    }

    /// Writes one CDR message: `log_time_ns` is the receive time (sim time under sim time),
    /// `publish_time_ns` the source timestamp.
    pub fn write(
        &mut self,
        topic: TopicId,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        if topic.0 >= self.topics.len() {
            return Err(self.fail("write to an unregistered topic"));
        }
        self.split_if_due(log_time_ns)?;
        let header = mcap::records::MessageHeader {
            channel_id: self.topics[topic.0].channel_id,
            sequence: 0,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.mcap_writer()?
            .write_to_known_channel(&header, data)
            .map_err(|e| self.fail(e))?;
        self.topics[topic.0].message_count += 1;
        let file = self.files.last_mut().expect("a file is always open");
        file.message_count += 1;
        file.data_bytes += data.len() as u64;
        file.time_range = Some(widen(file.time_range, log_time_ns));
        self.time_range = Some(widen(self.time_range, log_time_ns));
        self.messages_since_flush += 1;
        if self.messages_since_flush >= self.options.flush_every_messages {
            self.flush()?;
        } else {
            self.flush_if_due()?;
        }
        Ok(())
    }

    /// Writes to a topic by name.
    pub fn write_topic(
        &mut self,
        topic: &str,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        let id = self
            .topic_id(topic)
            .ok_or_else(|| self.fail(format!("topic {topic} is not registered")))?;
        self.write(id, log_time_ns, publish_time_ns, data)
    }

    /// Flushes when the flush interval has passed since the last flush; call it from a timer so
    /// an idle recorder still flushes.
    pub fn flush_if_due(&mut self) -> Result<(), BagError> {
        if self.messages_since_flush > 0 && self.last_flush.elapsed() >= self.options.flush_interval
        {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the open chunk and hands it to the OS: everything written so far survives a crash
    /// of this process.
    pub fn flush(&mut self) -> Result<(), BagError> {
        self.mcap_writer()?.flush().map_err(|e| self.fail(e))?;
        self.messages_since_flush = 0;
        self.last_flush = Instant::now();
        Ok(())
    }

    fn split_if_due(&mut self, log_time_ns: u64) -> Result<(), BagError> {
        let file = self.files.last().expect("a file is always open");
        if file.message_count == 0 {
            return Ok(());
        }
        let too_big = self
            .options
            .max_file_bytes
            .is_some_and(|max| file.data_bytes >= max);
        let too_long = match (self.options.max_file_duration_ns, file.time_range) {
            (Some(max), Some((start, _))) => log_time_ns.saturating_sub(start) >= max,
            _ => false,
        };
        if too_big || too_long {
            self.finish_file()?;
            self.open_next_file()?;
        }
        Ok(())
    }

    fn bag_metadata(&self) -> BagMetadata {
        let (start, end) = self.time_range.unwrap_or((0, 0));
        BagMetadata {
            version: crate::metadata::VERSION,
            storage_identifier: "mcap".into(),
            duration: Nanoseconds {
                nanoseconds: end - start,
            },
            starting_time: NanosecondsSinceEpoch {
                nanoseconds_since_epoch: start,
            },
            message_count: self.topics.iter().map(|t| t.message_count).sum(),
            topics_with_message_count: self
                .topics
                .iter()
                .map(|t| TopicWithMessageCount {
                    topic_metadata: TopicMetadata {
                        name: t.spec.name.clone(),
                        type_name: t.spec.type_name.clone(),
                        serialization_format: "cdr".into(),
                        // the same profiles as the channel's text (rosbags compares the two)
                        offered_qos_profiles: qos::parse(&t.spec.qos_text).unwrap_or_default(),
                        type_description_hash: t.spec.type_hash.clone(),
                    },
                    message_count: t.message_count,
                })
                .collect(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: self.files.iter().map(|f| f.relative_path.clone()).collect(),
            files: self
                .files
                .iter()
                .map(|f| {
                    let (start, end) = f.time_range.unwrap_or((0, 0));
                    FileInformation {
                        path: f.relative_path.clone(),
                        starting_time: NanosecondsSinceEpoch {
                            nanoseconds_since_epoch: start,
                        },
                        duration: Nanoseconds {
                            nanoseconds: end - start,
                        },
                        message_count: f.message_count,
                    }
                })
                .collect(),
            custom_data: self.options.custom_data.clone(),
            ros_distro: "jazzy".into(),
        }
    }

    /// Writes the `rosbag2` record and the summary of the current file and closes it.
    fn finish_file(&mut self) -> Result<(), BagError> {
        let serialized = self
            .bag_metadata()
            .to_record_yaml()
            .map_err(|e| self.fail(e))?;
        let mut entries = BTreeMap::new();
        entries.insert("serialized_metadata".to_string(), serialized);
        let record = mcap::records::Metadata {
            name: "rosbag2".into(),
            metadata: entries,
        };
        let path = self.current_path();
        let mut mcap = self
            .mcap
            .take()
            .ok_or_else(|| BagError::new(&path, Problem::Other("bag already finished".into())))?;
        let fail = |e: mcap::McapError| BagError::new(&path, Problem::Other(e.to_string()));
        mcap.write_metadata(&record).map_err(fail)?;
        mcap.finish().map_err(fail)?;
        use std::io::Write as _;
        mcap.into_inner().flush().map_err(|e| io_error(&path, e))?;
        Ok(())
    }

    /// Completes the bag: closes the last file (summary, statistics, indexes, `rosbag2`
    /// record) and writes metadata.yaml.
    pub fn finish(mut self) -> Result<BagSummary, BagError> {
        self.finish_file()?;
        let yaml_path = self.directory.join("metadata.yaml");
        let text = self
            .bag_metadata()
            .to_file_yaml()
            .map_err(|e| BagError::new(&yaml_path, Problem::Other(e)))?;
        std::fs::write(&yaml_path, text).map_err(|e| io_error(&yaml_path, e))?;
        Ok(BagSummary {
            directory: self.directory.clone(),
            files: self
                .files
                .iter()
                .map(|f| self.directory.join(&f.relative_path))
                .collect(),
            message_count: self.topics.iter().map(|t| t.message_count).sum(),
            topic_counts: self
                .topics
                .iter()
                .map(|t| (t.spec.name.clone(), t.message_count))
                .collect(),
        })
    }
}

fn widen(range: Option<(u64, u64)>, time: u64) -> (u64, u64) {
    match range {
        None => (time, time),
        Some((start, end)) => (start.min(time), end.max(time)),
    }
}

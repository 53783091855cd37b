//! MCAP records read from untrusted files with bounded memory: every length a record claims is
//! checked against the bytes that hold it before mcap's parser sees the record.
//!
//! mcap 0.26 is the parser, but three of its paths trust a file's lengths (each found by
//! fuzzing, each a regression test in `tests/fuzz.rs`): its string fields allocate whatever
//! their length prefix says (up to 4 GiB from a 100-byte record), its walk over an uncompressed
//! chunk subtracts an inner record's length from what the chunk holds without a check, and its
//! attachment parser and `read::metadata` slice past a record's end. So this module checks a
//! record's layout first ([`check_layout`]), inflates and walks chunks itself
//! ([`chunk_records`], [`walk_records`]), and reads the summary section itself
//! ([`read_summary`]) instead of `mcap::Summary::read`.

use mcap::McapError;
use mcap::records::{self, Record, op};
use std::collections::{BTreeMap, HashMap};
use std::fmt;

/// Why records could not be read.
#[derive(Debug)]
pub(crate) enum ReadError {
    /// mcap's reader or parser refused them.
    Mcap(McapError),
    /// A length inside a record runs past its end.
    Layout { opcode: u8, needed: u64, left: u64 },
}

impl ReadError {
    /// Whether the file simply ends too early (a cut recording) rather than being malformed.
    pub(crate) fn is_cut(&self) -> bool {
        matches!(
            self,
            ReadError::Mcap(McapError::UnexpectedEof | McapError::UnexpectedEoc)
        )
    }
}

impl From<McapError> for ReadError {
    fn from(error: McapError) -> Self {
        ReadError::Mcap(error)
    }
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReadError::Mcap(error) => write!(f, "{error}"),
            ReadError::Layout {
                opcode,
                needed,
                left,
            } => write!(
                f,
                "a record (opcode {opcode:#04x}) holds a field of {needed} bytes where only {left} are left"
            ),
        }
    }
}

/// Opcode and length before every record.
const OPCODE_AND_LENGTH: usize = 9;

/// A cursor over one record's body that checks each field against the bytes left.
struct Layout<'a> {
    opcode: u8,
    body: &'a [u8],
    at: usize,
}

impl<'a> Layout<'a> {
    fn skip(&mut self, len: u64) -> Result<&'a [u8], ReadError> {
        let left = self.body.len() - self.at;
        match usize::try_from(len) {
            Ok(len) if len <= left => {
                let bytes = &self.body[self.at..self.at + len];
                self.at += len;
                Ok(bytes)
            }
            _ => Err(ReadError::Layout {
                opcode: self.opcode,
                needed: len,
                left: left as u64,
            }),
        }
    }

    fn u32(&mut self) -> Result<u64, ReadError> {
        let bytes = self.skip(4)?;
        Ok(u64::from(u32::from_le_bytes([
            bytes[0], bytes[1], bytes[2], bytes[3],
        ])))
    }

    fn u64(&mut self) -> Result<u64, ReadError> {
        let mut array = [0u8; 8];
        array.copy_from_slice(self.skip(8)?);
        Ok(u64::from_le_bytes(array))
    }

    /// A u32-length-prefixed string or byte array.
    fn string(&mut self) -> Result<(), ReadError> {
        let len = self.u32()?;
        self.skip(len).map(drop)
    }

    /// A map: its length in bytes, then `entry` repeated until they are used up.
    fn map(
        &mut self,
        entry: impl Fn(&mut Layout<'a>) -> Result<(), ReadError>,
    ) -> Result<(), ReadError> {
        let len = self.u32()?;
        let mut inner = Layout {
            opcode: self.opcode,
            body: self.skip(len)?,
            at: 0,
        };
        while inner.at < inner.body.len() {
            entry(&mut inner)?;
        }
        Ok(())
    }
}

/// Checks that every length inside a record of the kinds this crate parses fits in its body,
/// so that mcap's parser allocates at most the body's size.
pub(crate) fn check_layout(opcode: u8, body: &[u8]) -> Result<(), ReadError> {
    let mut r = Layout {
        opcode,
        body,
        at: 0,
    };
    let string_pair = |r: &mut Layout<'_>| {
        r.string()?;
        r.string()
    };
    match opcode {
        op::SCHEMA => {
            r.skip(2)?;
            r.string()?;
            r.string()?;
            r.string()
        }
        op::CHANNEL => {
            r.skip(4)?;
            r.string()?;
            r.string()?;
            r.map(string_pair)
        }
        op::METADATA => {
            r.string()?;
            r.map(string_pair)
        }
        op::ATTACHMENT => {
            r.skip(16)?;
            r.string()?;
            r.string()?;
            let len = r.u64()?;
            r.skip(len)?;
            r.skip(4).map(drop)
        }
        op::CHUNK => {
            r.skip(28)?;
            r.string()?;
            let len = r.u64()?;
            r.skip(len).map(drop)
        }
        op::STATISTICS => {
            r.skip(8 + 2 + 4 * 4 + 16)?;
            r.map(|r| r.skip(10).map(drop))
        }
        op::METADATA_INDEX => {
            r.skip(16)?;
            r.string()
        }
        op::MESSAGE => r.skip(22).map(drop),
        op::DATA_END => r.skip(4).map(drop),
        _ => Ok(()),
    }
}

/// Parses a record this crate uses (schemas, channels, messages, metadata, attachments, the
/// data end), its layout checked first; `None` for the others (indexes, statistics, summary
/// offsets, chunks inside chunks, unknown opcodes), which are skipped unread.
pub(crate) fn parse_wanted(opcode: u8, body: &[u8]) -> Result<Option<Record<'_>>, ReadError> {
    match opcode {
        op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA | op::DATA_END | op::ATTACHMENT => {
            check_layout(opcode, body)?;
            Ok(Some(mcap::parse_record(opcode, body)?))
        }
        _ => Ok(None),
    }
}

/// The records of a chunk record's body: its own bytes when uncompressed, else inflated into
/// `buffer` (at most `limit` bytes, and exactly the size its header declares).
pub(crate) fn chunk_records<'a>(
    body: &'a [u8],
    limit: usize,
    buffer: &'a mut Vec<u8>,
) -> Result<&'a [u8], ReadError> {
    use std::io::Read as _;
    check_layout(op::CHUNK, body)?;
    let Record::Chunk { header, data } = mcap::parse_record(op::CHUNK, body)? else {
        return Err(McapError::UnexpectedEoc.into());
    };
    let declared = usize::try_from(header.uncompressed_size)
        .ok()
        .filter(|&size| size <= limit)
        .ok_or(McapError::ChunkTooLarge(header.uncompressed_size))?;
    let compressed: &'a [u8] = match data {
        std::borrow::Cow::Borrowed(data) => data,
        // parse_record borrows from its input; an owned copy would be a new mcap behaviour
        std::borrow::Cow::Owned(_) => return Err(McapError::UnexpectedEoc.into()),
    };
    let inflate = |reader: &mut dyn std::io::Read, buffer: &mut Vec<u8>| {
        buffer.clear();
        buffer.reserve(declared.min(compressed.len().saturating_mul(64)));
        // one byte more than declared shows a chunk that inflates beyond its header
        reader
            .take(declared as u64 + 1)
            .read_to_end(buffer)
            .map_err(|e| McapError::DecompressionError(e.to_string()))
    };
    let inflated = match header.compression.as_str() {
        "" => return Ok(compressed),
        "zstd" => {
            let mut decoder = zstd::stream::read::Decoder::with_buffer(compressed)
                .map_err(|e| McapError::DecompressionError(e.to_string()))?;
            inflate(&mut decoder, buffer)?
        }
        "lz4" => {
            let mut decoder = lz4::Decoder::new(compressed)
                .map_err(|e| McapError::DecompressionError(e.to_string()))?;
            inflate(&mut decoder, buffer)?
        }
        other => return Err(McapError::UnsupportedCompression(other.to_string()).into()),
    };
    if inflated != declared {
        return Err(ReadError::Mcap(McapError::DecompressionError(format!(
            "chunk inflates to {}{} bytes, its header says {declared}",
            if inflated > declared {
                "more than "
            } else {
                ""
            },
            inflated.min(declared)
        ))));
    }
    Ok(&buffer[..])
}

/// Splits `rest` into records (opcode, body), each length checked against what is left, and
/// hands each to `on_record`; stops early when it returns `Ok(false)` (then `Ok(false)`).
pub(crate) fn walk_records<E>(
    mut rest: &[u8],
    mut on_record: impl FnMut(u8, &[u8]) -> Result<bool, E>,
    cut: impl Fn() -> E,
) -> Result<bool, E> {
    while !rest.is_empty() {
        if rest.len() < OPCODE_AND_LENGTH {
            return Err(cut());
        }
        let opcode = rest[0];
        let mut length = [0u8; 8];
        length.copy_from_slice(&rest[1..OPCODE_AND_LENGTH]);
        let Some(length) = usize::try_from(u64::from_le_bytes(length))
            .ok()
            .filter(|&length| length <= rest.len() - OPCODE_AND_LENGTH)
        else {
            return Err(cut());
        };
        let (body, after) = rest[OPCODE_AND_LENGTH..].split_at(length);
        rest = after;
        if !on_record(opcode, body)? {
            return Ok(false);
        }
    }
    Ok(true)
}

/// What a file's summary section says (the parts this crate uses).
#[derive(Default)]
pub(crate) struct Summary {
    /// Schema id → (name, encoding, text).
    pub schemas: HashMap<u16, (String, String, String)>,
    pub channels: BTreeMap<u16, records::Channel>,
    pub stats: Option<records::Statistics>,
    pub metadata_indexes: Vec<records::MetadataIndex>,
}

/// Reads the summary section of a whole file in memory: `None` when the footer says there is
/// none. Every record is bounds- and layout-checked; the summary CRC is not checked (a bad
/// summary gives wrong counts, never a crash).
pub(crate) fn read_summary(file: &[u8]) -> Result<Option<Summary>, ReadError> {
    const MAGIC_LEN: usize = 8;
    const FOOTER_BODY: usize = 20;
    let footer_at = file
        .len()
        .checked_sub(MAGIC_LEN + OPCODE_AND_LENGTH + FOOTER_BODY)
        .filter(|&at| at >= MAGIC_LEN)
        .ok_or(McapError::BadFooter)?;
    let footer = &file[footer_at..file.len() - MAGIC_LEN];
    if footer[0] != op::FOOTER || footer[1..OPCODE_AND_LENGTH] != (FOOTER_BODY as u64).to_le_bytes()
    {
        return Err(McapError::BadFooter.into());
    }
    let mut start = [0u8; 8];
    start.copy_from_slice(&footer[OPCODE_AND_LENGTH..OPCODE_AND_LENGTH + 8]);
    let start = u64::from_le_bytes(start);
    if start == 0 {
        return Ok(None);
    }
    let section = usize::try_from(start)
        .ok()
        .filter(|&start| (MAGIC_LEN..=footer_at).contains(&start))
        .map(|start| &file[start..footer_at])
        .ok_or(McapError::BadFooter)?;
    let mut summary = Summary::default();
    walk_records(
        section,
        |opcode, body| {
            if !matches!(
                opcode,
                op::SCHEMA | op::CHANNEL | op::STATISTICS | op::METADATA_INDEX
            ) {
                return Ok(true);
            }
            check_layout(opcode, body)?;
            match mcap::parse_record(opcode, body)? {
                Record::Schema { header, data } => {
                    summary.schemas.insert(
                        header.id,
                        (
                            header.name,
                            header.encoding,
                            String::from_utf8_lossy(&data).into_owned(),
                        ),
                    );
                }
                Record::Channel(channel) => {
                    summary.channels.insert(channel.id, channel);
                }
                Record::Statistics(stats) => summary.stats = Some(stats),
                Record::MetadataIndex(index) => summary.metadata_indexes.push(index),
                _ => {}
            }
            Ok(true)
        },
        || ReadError::Mcap(McapError::UnexpectedEoc),
    )?;
    Ok(Some(summary))
}

/// The metadata record an index of the summary points to (mcap's `read::metadata` adds the
/// index's offset and length unchecked).
pub(crate) fn indexed_metadata(
    file: &[u8],
    index: &records::MetadataIndex,
) -> Result<records::Metadata, ReadError> {
    let start = usize::try_from(index.offset).map_err(|_| McapError::BadIndex)?;
    let length = usize::try_from(index.length).map_err(|_| McapError::BadIndex)?;
    let record = start
        .checked_add(length)
        .and_then(|end| file.get(start..end))
        .ok_or(McapError::BadIndex)?;
    if record.len() < OPCODE_AND_LENGTH || record[0] != op::METADATA {
        return Err(McapError::BadIndex.into());
    }
    let body = &record[OPCODE_AND_LENGTH..];
    check_layout(op::METADATA, body)?;
    match mcap::parse_record(op::METADATA, body)? {
        Record::Metadata(metadata) => Ok(metadata),
        _ => Err(McapError::BadIndex.into()),
    }
}

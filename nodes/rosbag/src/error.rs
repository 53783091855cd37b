//! One-line bag errors that name the file and the problem.

use std::fmt;
use std::path::{Path, PathBuf};

/// What is wrong with a bag or one of its files.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Problem {
    /// The path does not exist or cannot be read.
    Io(String),
    ZeroLength,
    /// The file does not start with the MCAP magic.
    WrongMagic,
    /// The file ends before its summary and end magic (a recording that did not finish).
    Truncated(String),
    /// MCAP records that cannot be parsed.
    Corrupt(String),
    /// A folder with neither metadata.yaml nor .mcap files, or a metadata.yaml of another kind.
    NotABag(String),
    /// A metadata.yaml that cannot be parsed or names missing files.
    BadMetadata(String),
    /// A topic whose schema is not `ros2msg` or whose messages are not `cdr`.
    UnsupportedEncoding(String),
    /// A schema text that does not parse.
    Schema(String),
    /// A message that does not decode with its schema.
    Decode(String),
    /// Anything else, e.g. writing failed or a requested topic is absent.
    Other(String),
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(message) => write!(f, "{message}"),
            Self::ZeroLength => f.write_str("zero-length file, not an MCAP bag"),
            Self::WrongMagic => f.write_str("not an MCAP file (wrong magic bytes)"),
            Self::Truncated(message) => write!(f, "truncated MCAP file: {message}"),
            Self::Corrupt(message) => write!(f, "corrupt MCAP file: {message}"),
            Self::NotABag(message) => write!(f, "not a rosbag2 bag: {message}"),
            Self::BadMetadata(message) => write!(f, "bad metadata.yaml: {message}"),
            Self::UnsupportedEncoding(message) => write!(f, "unsupported encoding: {message}"),
            Self::Schema(message) => write!(f, "bad schema: {message}"),
            Self::Decode(message) => write!(f, "cannot decode message: {message}"),
            Self::Other(message) => f.write_str(message),
        }
    }
}

/// A [`Problem`] with the file (or bag folder) it concerns. Displays on one line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BagError {
    pub path: PathBuf,
    pub problem: Problem,
}

impl BagError {
    pub fn new(path: &Path, problem: Problem) -> Self {
        Self {
            path: path.to_path_buf(),
            problem,
        }
    }
}

impl fmt::Display for BagError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Messages from libraries may span lines; keep ours to one.
        let problem = self.problem.to_string().replace(['\n', '\r'], " ");
        write!(f, "{}: {problem}", self.path.display())
    }
}

impl std::error::Error for BagError {}

/// Maps an I/O error on `path` to a [`BagError`].
pub(crate) fn io_error(path: &Path, error: std::io::Error) -> BagError {
    BagError::new(path, Problem::Io(error.to_string()))
}

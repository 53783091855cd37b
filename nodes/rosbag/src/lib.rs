//! rosbag2 (Jazzy, MCAP, format version 9) bags without ROS: `ros2msg` schemas, dynamic CDR
//! decoding, a streaming reader, a writer, and recovery of killed recordings.
//!
//! - [`msgdef::Schema`] parses a schema text with its dependencies;
//! - [`cdr::decode`] turns a message into a [`cdr::Value`] tree, and [`cdr::FieldExtractor`]
//!   reads one number by path without building the tree;
//! - [`Bag`] opens a bag folder or bare `.mcap` file and streams its messages;
//! - [`BagWriter`] records a bag that rosbag2, `rosbags` and the `mcap` tools read;
//! - [`recover::recover`] rewrites the complete chunks of a killed recording into a new bag.
//!
//! Every error is a [`BagError`]: one line naming the file and the problem.

pub mod cdr;
pub mod error;
pub mod metadata;
pub mod msgdef;
pub mod qos;
pub mod reader;
mod records;
pub mod recover;
pub mod typehash;
pub mod writer;

pub use error::{BagError, Problem};
pub use reader::{Bag, BagContents, MessageView, MetadataRecord, Topic};
pub use writer::{BagSummary, BagWriter, TopicId, TopicSpec, WriterOptions};

//! metadata.yaml (`rosbag2_bagfile_information`, version 9) and the `rosbag2` MCAP metadata
//! record, which holds the same document without its top-level key.

use crate::qos::Qos;
use serde::Serialize;
use std::collections::BTreeMap;

/// The bag format version written: Jazzy's.
pub const VERSION: u32 = 9;

#[derive(Clone, Debug, Serialize)]
pub struct Nanoseconds {
    pub nanoseconds: u64,
}

#[derive(Clone, Debug, Serialize)]
pub struct NanosecondsSinceEpoch {
    pub nanoseconds_since_epoch: u64,
}

#[derive(Clone, Debug, Serialize)]
pub struct TopicMetadata {
    pub name: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub serialization_format: String,
    /// A YAML *sequence* of QoS maps: rosbag2 reads version ≥ 9 with
    /// `decode_for_version<std::vector<rclcpp::QoS>>`, which refuses anything but a sequence
    /// (versions 4–8 held a YAML string here; the MCAP channel metadata still does, because
    /// MCAP metadata maps strings to strings).
    pub offered_qos_profiles: Vec<Qos>,
    pub type_description_hash: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct TopicWithMessageCount {
    pub topic_metadata: TopicMetadata,
    pub message_count: u64,
}

#[derive(Clone, Debug, Serialize)]
pub struct FileInformation {
    pub path: String,
    pub starting_time: NanosecondsSinceEpoch,
    pub duration: Nanoseconds,
    pub message_count: u64,
}

/// The bag metadata, field for field in rosbag2's order.
#[derive(Clone, Debug, Serialize)]
pub struct BagMetadata {
    pub version: u32,
    pub storage_identifier: String,
    pub duration: Nanoseconds,
    pub starting_time: NanosecondsSinceEpoch,
    pub message_count: u64,
    pub topics_with_message_count: Vec<TopicWithMessageCount>,
    pub compression_format: String,
    pub compression_mode: String,
    pub relative_file_paths: Vec<String>,
    pub files: Vec<FileInformation>,
    pub custom_data: BTreeMap<String, String>,
    pub ros_distro: String,
}

#[derive(Serialize)]
struct MetadataFile<'a> {
    rosbag2_bagfile_information: &'a BagMetadata,
}

impl BagMetadata {
    /// The text of metadata.yaml.
    pub fn to_file_yaml(&self) -> Result<String, String> {
        serde_yaml_ng::to_string(&MetadataFile {
            rosbag2_bagfile_information: self,
        })
        .map_err(|e| e.to_string())
    }

    /// The `serialized_metadata` value of the `rosbag2` MCAP metadata record.
    pub fn to_record_yaml(&self) -> Result<String, String> {
        serde_yaml_ng::to_string(self).map_err(|e| e.to_string())
    }
}

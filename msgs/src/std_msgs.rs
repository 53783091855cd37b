//! `std_msgs`: the standard header.

use crate::builtin_interfaces::Time;
use crate::type_names::ros_message;
use serde::{Deserialize, Serialize};

/// `std_msgs/msg/Header`: when the data holds and in which frame.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}
ros_message!(Header, "std_msgs", "Header");

impl Header {
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Header {
        Header {
            stamp,
            frame_id: frame_id.into(),
        }
    }
}

//! `rcl_interfaces`: the `/rosout` log record.

use crate::builtin_interfaces::Time;
use crate::type_names::ros_message;
use serde::{Deserialize, Serialize};

/// `rcl_interfaces/msg/Log`, as nodes publish it on `/rosout`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Log {
    pub stamp: Time,
    /// One of the `Log::DEBUG` … `Log::FATAL` levels.
    pub level: u8,
    pub name: String,
    pub msg: String,
    pub file: String,
    pub function: String,
    pub line: u32,
}
ros_message!(Log, "rcl_interfaces", "Log");

impl Log {
    pub const DEBUG: u8 = 10;
    pub const INFO: u8 = 20;
    pub const WARN: u8 = 30;
    pub const ERROR: u8 = 40;
    pub const FATAL: u8 = 50;
}

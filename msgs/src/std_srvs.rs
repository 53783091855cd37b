//! `std_srvs`: the argument-less Trigger service.

use crate::type_names::ros_service;
use serde::{Deserialize, Serialize};

/// `std_srvs/srv/Trigger` (marker type naming the service).
#[derive(Clone, Copy, Debug)]
pub struct Trigger;

/// The empty request; IDL gives an empty struct one `uint8` member, so it does here too.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TriggerRequest {
    pub structure_needs_at_least_one_member: u8,
}

#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TriggerResponse {
    pub success: bool,
    pub message: String,
}
ros_service!(
    Trigger,
    TriggerRequest,
    TriggerResponse,
    "std_srvs",
    "Trigger"
);

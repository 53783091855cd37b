//! `rosgraph_msgs`: the simulation clock on `/clock`.

use crate::builtin_interfaces::Time;
use crate::type_names::ros_message;
use serde::{Deserialize, Serialize};

/// `rosgraph_msgs/msg/Clock`: what nodes with `use_sim_time` read as "now".
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Clock {
    pub clock: Time,
}
ros_message!(Clock, "rosgraph_msgs", "Clock");

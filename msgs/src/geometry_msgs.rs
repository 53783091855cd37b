//! `geometry_msgs`: orientation and 3-vectors.

use crate::type_names::ros_message;
use serde::{Deserialize, Serialize};

/// `geometry_msgs/msg/Quaternion`: orientation as (x, y, z, w).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}
ros_message!(Quaternion, "geometry_msgs", "Quaternion");

impl Default for Quaternion {
    /// The identity rotation, as the `.msg` defaults (`w = 1`) say.
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    /// The rotation by `pitch` radians about +y (REP-103 pitch: positive tips +x downwards).
    pub fn from_pitch(pitch: f64) -> Quaternion {
        let half = pitch / 2.0;
        Quaternion {
            x: 0.0,
            y: half.sin(),
            z: 0.0,
            w: half.cos(),
        }
    }
}

/// `geometry_msgs/msg/Vector3`: a free vector.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}
ros_message!(Vector3, "geometry_msgs", "Vector3");

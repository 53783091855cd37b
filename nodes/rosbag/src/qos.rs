//! QoS profiles as rosbag2 stores them: a YAML list, string enums in Jazzy (v9), integers before.

use serde::Serialize;
use serde_yaml_ng::Value as Yaml;

/// `{sec, nsec}` as rosbag2 writes durations; "infinite" is rmw's `9223372036.854775807 s`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct QosDuration {
    pub sec: u64,
    pub nsec: u64,
}

impl QosDuration {
    pub const INFINITE: Self = Self {
        sec: 9_223_372_036,
        nsec: 854_775_807,
    };
}

/// One offered QoS profile. Enum fields hold the Jazzy string names (`reliable`,
/// `best_effort`, `volatile`, `transient_local`, `keep_last`, `unknown`, …). Serialized, it is
/// the map that metadata.yaml version 9 holds for each profile, fields in rosbag2's order.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Qos {
    pub history: String,
    pub depth: u64,
    pub reliability: String,
    pub durability: String,
    pub deadline: QosDuration,
    pub lifespan: QosDuration,
    pub liveliness: String,
    pub liveliness_lease_duration: QosDuration,
    pub avoid_ros_namespace_conventions: bool,
}

impl Qos {
    /// What rosbag2's recorder writes for a reliable, volatile publisher: DDS discovery does not
    /// tell history or depth, so they are `unknown` and 0.
    pub fn reliable() -> Self {
        Self {
            history: "unknown".into(),
            depth: 0,
            reliability: "reliable".into(),
            durability: "volatile".into(),
            deadline: QosDuration::INFINITE,
            lifespan: QosDuration::INFINITE,
            liveliness: "automatic".into(),
            liveliness_lease_duration: QosDuration::INFINITE,
            avoid_ros_namespace_conventions: false,
        }
    }

    /// A best-effort, volatile publisher (rclcpp's sensor-data profile).
    pub fn best_effort() -> Self {
        Self {
            reliability: "best_effort".into(),
            ..Self::reliable()
        }
    }

    /// A reliable, transient-local publisher (latched topics such as `/robot_description`).
    pub fn transient_local() -> Self {
        Self {
            durability: "transient_local".into(),
            ..Self::reliable()
        }
    }
}

/// The YAML list text rosbag2 stores in an MCAP channel's `offered_qos_profiles` (metadata.yaml
/// version 9 holds the same list as a YAML sequence, see [`crate::metadata`]).
pub fn to_yaml(profiles: &[Qos]) -> String {
    let duration = |name: &str, d: QosDuration| {
        format!("  {name}:\n    sec: {}\n    nsec: {}\n", d.sec, d.nsec)
    };
    let mut text = String::new();
    for qos in profiles {
        text.push_str(&format!(
            "- history: {}\n  depth: {}\n  reliability: {}\n  durability: {}\n",
            qos.history, qos.depth, qos.reliability, qos.durability
        ));
        text.push_str(&duration("deadline", qos.deadline));
        text.push_str(&duration("lifespan", qos.lifespan));
        text.push_str(&format!("  liveliness: {}\n", qos.liveliness));
        text.push_str(&duration(
            "liveliness_lease_duration",
            qos.liveliness_lease_duration,
        ));
        text.push_str(&format!(
            "  avoid_ros_namespace_conventions: {}\n",
            qos.avoid_ros_namespace_conventions
        ));
    }
    // rosbag2 writes no trailing newline.
    text.trim_end().to_string()
}

/// rmw's integer enum values (bags before v9) to their names.
fn enum_name(kind: &str, value: &Yaml) -> String {
    if let Some(text) = value.as_str() {
        return text.to_string();
    }
    let number = value.as_u64().unwrap_or(u64::MAX);
    let names: &[&str] = match kind {
        "history" => &["system_default", "keep_last", "keep_all", "unknown"],
        "reliability" => &[
            "system_default",
            "reliable",
            "best_effort",
            "unknown",
            "best_available",
        ],
        "durability" => &[
            "system_default",
            "transient_local",
            "volatile",
            "unknown",
            "best_available",
        ],
        "liveliness" => &[
            "system_default",
            "automatic",
            "",
            "manual_by_topic",
            "unknown",
            "best_available",
        ],
        _ => &[],
    };
    names
        .get(number as usize)
        .map_or_else(|| number.to_string(), |n| n.to_string())
}

/// Parses a stored QoS list, integer or string enums. `None` when it is not such a list.
pub fn parse(text: &str) -> Option<Vec<Qos>> {
    let value: Yaml = serde_yaml_ng::from_str(text).ok()?;
    let list = match value {
        Yaml::Sequence(list) => list,
        Yaml::Null => Vec::new(),
        _ => return None,
    };
    let duration = |entry: &Yaml, key: &str| -> QosDuration {
        let d = &entry[key];
        QosDuration {
            sec: d["sec"].as_u64().unwrap_or(0),
            nsec: d["nsec"].as_u64().unwrap_or(0),
        }
    };
    Some(
        list.iter()
            .map(|entry| Qos {
                history: enum_name("history", &entry["history"]),
                depth: entry["depth"].as_u64().unwrap_or(0),
                reliability: enum_name("reliability", &entry["reliability"]),
                durability: enum_name("durability", &entry["durability"]),
                deadline: duration(entry, "deadline"),
                lifespan: duration(entry, "lifespan"),
                liveliness: enum_name("liveliness", &entry["liveliness"]),
                liveliness_lease_duration: duration(entry, "liveliness_lease_duration"),
                avoid_ros_namespace_conventions: entry["avoid_ros_namespace_conventions"]
                    .as_bool()
                    .unwrap_or(false),
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_reads_integer_enums() {
        let text = to_yaml(&[Qos::best_effort()]);
        assert_eq!(parse(&text).unwrap(), vec![Qos::best_effort()]);
        let old = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n  avoid_ros_namespace_conventions: false";
        let parsed = parse(old).unwrap();
        assert_eq!(parsed[0].history, "unknown");
        assert_eq!(parsed[0].reliability, "reliable");
        assert_eq!(parsed[0].durability, "volatile");
        assert_eq!(parsed[0].liveliness, "automatic");
    }
}

//! rosbag2's `ros2msg` schema texts: a type's `.msg` definition followed by every type it uses.

use std::collections::BTreeSet;

/// A line of 80 `=`, as rosbag2 puts it between definitions.
const SEPARATOR: &str =
    "================================================================================";

/// `(package, kind, name, text)`: the real Jazzy `.msg`/`.srv` texts, and balancebot's own.
const DEFINITIONS: &[(&str, &str, &str, &str)] = &[
    (
        "builtin_interfaces",
        "msg",
        "Time",
        include_str!("../definitions/builtin_interfaces/msg/Time.msg"),
    ),
    (
        "std_msgs",
        "msg",
        "Header",
        include_str!("../definitions/std_msgs/msg/Header.msg"),
    ),
    (
        "geometry_msgs",
        "msg",
        "Quaternion",
        include_str!("../definitions/geometry_msgs/msg/Quaternion.msg"),
    ),
    (
        "geometry_msgs",
        "msg",
        "Vector3",
        include_str!("../definitions/geometry_msgs/msg/Vector3.msg"),
    ),
    (
        "sensor_msgs",
        "msg",
        "Imu",
        include_str!("../definitions/sensor_msgs/msg/Imu.msg"),
    ),
    (
        "sensor_msgs",
        "msg",
        "JointState",
        include_str!("../definitions/sensor_msgs/msg/JointState.msg"),
    ),
    (
        "rosgraph_msgs",
        "msg",
        "Clock",
        include_str!("../definitions/rosgraph_msgs/msg/Clock.msg"),
    ),
    (
        "rcl_interfaces",
        "msg",
        "Log",
        include_str!("../definitions/rcl_interfaces/msg/Log.msg"),
    ),
    (
        "std_srvs",
        "srv",
        "Trigger",
        include_str!("../definitions/std_srvs/srv/Trigger.srv"),
    ),
    (
        "balancebot_msgs",
        "msg",
        "StateEstimate",
        include_str!("../balancebot_msgs/msg/StateEstimate.msg"),
    ),
    (
        "balancebot_msgs",
        "msg",
        "VoltageCommand",
        include_str!("../balancebot_msgs/msg/VoltageCommand.msg"),
    ),
    (
        "balancebot_msgs",
        "msg",
        "AppliedDisturbance",
        include_str!("../balancebot_msgs/msg/AppliedDisturbance.msg"),
    ),
    (
        "balancebot_msgs",
        "msg",
        "ControllerStatus",
        include_str!("../balancebot_msgs/msg/ControllerStatus.msg"),
    ),
    (
        "balancebot_msgs",
        "msg",
        "BridgeStatus",
        include_str!("../balancebot_msgs/msg/BridgeStatus.msg"),
    ),
    (
        "balancebot_msgs",
        "srv",
        "SetStrategy",
        include_str!("../balancebot_msgs/srv/SetStrategy.srv"),
    ),
];

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// The `.msg` text of a message type (`pkg/msg/Type` or `pkg/Type`), or of one half of a
/// service (`pkg/srv/Type_Request`, `pkg/srv/Type_Response`).
pub fn ros2msg_text(type_name: &str) -> Option<&'static str> {
    let (package, kind, name) = split_type_name(type_name)?;
    if kind == "srv" {
        let (service, half) = name
            .strip_suffix("_Request")
            .map(|s| (s, 0))
            .or_else(|| name.strip_suffix("_Response").map(|s| (s, 1)))?;
        let text = lookup(package, "srv", service)?;
        return split_service(text).map(|halves| halves[half]);
    }
    lookup(package, "msg", name)
}

/// The complete rosbag2 `ros2msg` schema of `type_name` (e.g. `sensor_msgs/msg/Imu`): its own
/// text, then each type it depends on once, depth first in sorted order, each introduced by a
/// line of 80 `=` and `MSG: pkg/Type`. `None` for a type this crate does not know.
pub fn ros2msg_schema(type_name: &str) -> Option<String> {
    let (package, _, _) = split_type_name(type_name)?;
    let root = ros2msg_text(type_name)?;
    let mut schema = root.trim_end().to_string();
    schema.push('\n');
    let mut seen = BTreeSet::new();
    append_dependencies(root, package, &mut seen, &mut schema)?;
    Some(schema)
}

fn append_dependencies(
    text: &str,
    package: &str,
    seen: &mut BTreeSet<String>,
    schema: &mut String,
) -> Option<()> {
    for dependency in dependencies(text, package) {
        if !seen.insert(dependency.clone()) {
            continue;
        }
        let (dep_package, _, _) = split_type_name(&dependency)?;
        let dep_text = ros2msg_text(&dependency)?;
        schema.push_str(SEPARATOR);
        schema.push_str("\nMSG: ");
        schema.push_str(&dependency);
        schema.push('\n');
        schema.push_str(dep_text.trim_end());
        schema.push('\n');
        append_dependencies(dep_text, dep_package, seen, schema)?;
    }
    Some(())
}

/// The non-primitive field types of a `.msg` text as `pkg/Type`, sorted, each once.
fn dependencies(text: &str, package: &str) -> BTreeSet<String> {
    text.lines()
        .filter_map(|line| line.split('#').next()?.split_whitespace().next())
        .filter_map(|field_type| {
            let base = field_type.split(['[', '<']).next()?;
            if base.is_empty() || PRIMITIVES.contains(&base) {
                None
            } else if base.contains('/') {
                Some(base.to_string())
            } else if base == "Header" {
                // rosidl's legacy alias, kept from ROS 1.
                Some("std_msgs/Header".to_string())
            } else {
                Some(format!("{package}/{base}"))
            }
        })
        .collect()
}

/// `(package, kind, name)` of `pkg/msg/Type`, `pkg/srv/Type…` or `pkg/Type` (a message).
fn split_type_name(type_name: &str) -> Option<(&str, &str, &str)> {
    let parts: Vec<&str> = type_name.split('/').collect();
    match parts[..] {
        [package, name] if !package.is_empty() && !name.is_empty() => Some((package, "msg", name)),
        [package, kind, name] if !package.is_empty() && !name.is_empty() => {
            Some((package, kind, name))
        }
        _ => None,
    }
}

fn lookup(package: &str, kind: &str, name: &str) -> Option<&'static str> {
    DEFINITIONS
        .iter()
        .find(|(p, k, n, _)| *p == package && *k == kind && *n == name)
        .map(|(_, _, _, text)| *text)
}

/// The request and response texts of a `.srv`, split at its `---` line.
fn split_service(text: &'static str) -> Option<[&'static str; 2]> {
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        if line.trim_end() == "---" {
            return Some([&text[..offset], &text[offset + line.len()..]]);
        }
        offset += line.len();
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn imu_schema_lists_each_dependency_once_depth_first_sorted() {
        let schema = ros2msg_schema("sensor_msgs/msg/Imu").unwrap();
        let headers: Vec<&str> = schema.lines().filter(|l| l.starts_with("MSG: ")).collect();
        assert_eq!(
            headers,
            [
                "MSG: geometry_msgs/Quaternion",
                "MSG: geometry_msgs/Vector3",
                "MSG: std_msgs/Header",
                "MSG: builtin_interfaces/Time",
            ]
        );
        assert!(schema.starts_with("# This is a message to hold data from an IMU"));
        assert_eq!(schema.lines().filter(|l| *l == SEPARATOR).count(), 4);
        assert!(schema.contains("float64[9] orientation_covariance"));
    }

    #[test]
    fn every_type_has_a_complete_schema() {
        let types = [
            "builtin_interfaces/msg/Time",
            "std_msgs/msg/Header",
            "geometry_msgs/msg/Quaternion",
            "geometry_msgs/msg/Vector3",
            "sensor_msgs/msg/Imu",
            "sensor_msgs/msg/JointState",
            "rosgraph_msgs/msg/Clock",
            "rcl_interfaces/msg/Log",
            "std_srvs/srv/Trigger_Request",
            "std_srvs/srv/Trigger_Response",
            "balancebot_msgs/msg/StateEstimate",
            "balancebot_msgs/msg/VoltageCommand",
            "balancebot_msgs/msg/AppliedDisturbance",
            "balancebot_msgs/msg/ControllerStatus",
            "balancebot_msgs/msg/BridgeStatus",
            "balancebot_msgs/srv/SetStrategy_Request",
            "balancebot_msgs/srv/SetStrategy_Response",
        ];
        for type_name in types {
            let schema = ros2msg_schema(type_name).unwrap_or_else(|| panic!("{type_name}"));
            let (root_package, _, _) = split_type_name(type_name).unwrap();
            let sections: Vec<&str> = schema.split(&format!("{SEPARATOR}\n")).collect();
            let mut defined = BTreeSet::new();
            let mut needed = dependencies(sections[0], root_package);
            for section in &sections[1..] {
                let (first, text) = section.split_once('\n').unwrap();
                let name = first.strip_prefix("MSG: ").unwrap();
                assert!(
                    defined.insert(name.to_string()),
                    "{type_name}: {name} twice"
                );
                needed.extend(dependencies(text, split_type_name(name).unwrap().0));
            }
            assert_eq!(needed, defined, "{type_name}");
        }
        assert_eq!(
            ros2msg_schema("balancebot_msgs/StateEstimate"),
            ros2msg_schema("balancebot_msgs/msg/StateEstimate")
        );
    }

    #[test]
    fn service_halves_split_at_the_dashes() {
        assert_eq!(
            ros2msg_text("std_srvs/srv/Trigger_Request").map(str::trim),
            Some("")
        );
        let response = ros2msg_text("balancebot_msgs/srv/SetStrategy_Response").unwrap();
        assert!(response.contains("bool success") && !response.contains("---"));
    }

    #[test]
    fn unknown_or_malformed_names_give_none() {
        for name in [
            "",
            "/",
            "nope/msg/Nope",
            "sensor_msgs",
            "a/b/c/d",
            "std_srvs/srv/Trigger",
        ] {
            assert_eq!(ros2msg_schema(name), None, "{name}");
        }
    }
}

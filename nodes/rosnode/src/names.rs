//! ROS 2 name resolution as rcl does it: relative names under the namespace, `~` under the node,
//! then the first matching remap rule.

use crate::args::Remap;
use std::fmt;

/// A topic or service name that is not a valid ROS 2 name.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NameError(pub String);

impl fmt::Display for NameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NameError {}

/// Expands `name` to a fully qualified name for node `node_name` in `namespace` (no remaps).
pub fn expand(name: &str, namespace: &str, node_name: &str) -> Result<String, NameError> {
    let bad = |why: &str| NameError(format!("invalid ROS name '{name}': {why}"));
    if name.is_empty() {
        return Err(bad("empty"));
    }
    let namespace = crate::args::normalize_namespace(namespace);
    let under = |base: &str, rest: &str| {
        if base == "/" {
            format!("/{rest}")
        } else {
            format!("{base}/{rest}")
        }
    };
    let private = under(&namespace, node_name);
    let expanded = if name == "~" {
        private
    } else if let Some(rest) = name.strip_prefix("~/") {
        under(&private, rest)
    } else if name.starts_with('~') {
        return Err(bad("`~` must be followed by `/`"));
    } else if name.starts_with('/') {
        name.to_string()
    } else {
        under(&namespace, name)
    };
    validate(&expanded).map_err(|why| bad(&why))?;
    Ok(expanded)
}

/// Expands `name`, then applies the first remap rule (global, or for `node_name`) whose expanded
/// `from` equals it; the rule's `to` is expanded the same way.
pub fn resolve(
    name: &str,
    namespace: &str,
    node_name: &str,
    remaps: &[Remap],
) -> Result<String, NameError> {
    let expanded = expand(name, namespace, node_name)?;
    for rule in remaps {
        if rule.node.as_deref().is_some_and(|n| n != node_name) {
            continue;
        }
        if expand(&rule.from, namespace, node_name)? == expanded {
            return expand(&rule.to, namespace, node_name);
        }
    }
    Ok(expanded)
}

fn validate(full_name: &str) -> Result<(), String> {
    if full_name.len() > 1 && full_name.ends_with('/') {
        return Err("must not end with `/`".into());
    }
    for token in full_name.split('/').skip(1) {
        let first = token.chars().next();
        if token.is_empty() {
            return Err("must not contain `//`".into());
        }
        if first.is_some_and(|c| c.is_ascii_digit()) {
            return Err(format!("token '{token}' starts with a digit"));
        }
        if !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(format!(
                "token '{token}' may hold only letters, digits and `_`"
            ));
        }
        if token.contains("__") {
            return Err(format!("token '{token}' holds `__`"));
        }
    }
    Ok(())
}

/// The DDS topic of a ROS topic name: `/imu` → `rt/imu`.
pub fn dds_topic_name(full_name: &str) -> String {
    format!("rt{full_name}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn remap(node: Option<&str>, from: &str, to: &str) -> Remap {
        Remap {
            node: node.map(str::to_string),
            from: from.into(),
            to: to.into(),
        }
    }

    #[test]
    fn relative_private_and_absolute_names() {
        assert_eq!(expand("imu", "/", "ctl").unwrap(), "/imu");
        assert_eq!(expand("imu", "/robot", "ctl").unwrap(), "/robot/imu");
        assert_eq!(
            expand("~/status", "/robot", "ctl").unwrap(),
            "/robot/ctl/status"
        );
        assert_eq!(expand("~", "/", "ctl").unwrap(), "/ctl");
        assert_eq!(expand("/clock", "/robot", "ctl").unwrap(), "/clock");
        assert_eq!(expand("a/b", "robot/", "ctl").unwrap(), "/robot/a/b");
    }

    #[test]
    fn invalid_names_are_errors() {
        for bad in ["", "~x", "a//b", "1abc", "a b", "/a/", "a__b", "a-b"] {
            assert!(expand(bad, "/", "n").is_err(), "{bad}");
        }
    }

    #[test]
    fn remaps_match_on_expanded_names_and_respect_node_prefixes() {
        let rules = [
            remap(Some("other"), "imu", "/never"),
            remap(None, "/robot/imu", "imu_filtered"),
            remap(None, "imu", "/second_rule_never_reached"),
        ];
        assert_eq!(
            resolve("imu", "/robot", "ctl", &rules).unwrap(),
            "/robot/imu_filtered"
        );
        assert_eq!(
            resolve("/robot/imu", "/robot", "ctl", &rules).unwrap(),
            "/robot/imu_filtered"
        );
        assert_eq!(resolve("imu", "/robot", "other", &rules).unwrap(), "/never");
        assert_eq!(
            resolve("state", "/robot", "ctl", &rules).unwrap(),
            "/robot/state"
        );
        assert_eq!(dds_topic_name("/robot/imu"), "rt/robot/imu");
    }
}

//! The project's topics (the contract's table, `balancebot_msgs::topics`) with the QoS a
//! recorder and a player use.

use ros2_client::QosProfile;
use ros2_client::qos::History;
use rosbag::qos::Qos;
use rosnode::{qos, topics};

/// Samples a recorder's reader holds before it falls behind. A reliable keep-last reader
/// whose application has not taken its samples evicts the oldest, so the depth is the longest
/// the recorder may be descheduled without loss: 1 s at 100,000 msg/s. With 1000 (before) the
/// recorder and a bare subscriber alike lost up to 7 % at 10,000–100,000 msg/s on the loaded
/// 2-core machine, in holes mid-stream (`recorder_bench`, BENCHMARKS.md); with 100,000 none.
/// The cache only fills while the recorder lags, so the depth costs memory only then.
const RECORDER_DEPTH: usize = 100_000;

/// One topic of the table.
#[derive(Clone, Debug)]
pub struct CatalogueEntry {
    /// Name relative to the node's namespace (remappable), e.g. `controller/status`.
    pub name: &'static str,
    /// ROS 2 type, e.g. `sensor_msgs/msg/Imu`.
    pub type_name: &'static str,
    /// Publishers of the project offer this reliability: what the bag's QoS list records.
    pub offered_best_effort: bool,
}

impl CatalogueEntry {
    /// The recorder's reader: best-effort readers for best-effort (sensor) topics and for
    /// `clock` (matching every publisher, as rclcpp's ClockQoS does), reliable otherwise;
    /// deep enough to absorb bursts.
    pub fn recorder_qos(&self) -> QosProfile {
        let base = if self.offered_best_effort || self.name == topics::CLOCK {
            qos::sensor_data()
        } else {
            qos::reliable()
        };
        base.history(History::KeepLast {
            depth: RECORDER_DEPTH,
        })
    }

    /// The `offered_qos_profiles` entry of the bag: what the project's publisher offers.
    pub fn offered_qos(&self) -> Qos {
        if self.offered_best_effort {
            Qos::best_effort()
        } else {
            Qos::reliable()
        }
    }
}

/// The publisher QoS for replaying a topic: from the bag's offered profile when it has one,
/// else the project's default for the topic name, else reliable.
pub fn player_qos(name: &str, offered: Option<&[Qos]>) -> QosProfile {
    let best_effort = match offered.and_then(|list| list.first()) {
        Some(profile) => profile.reliability == "best_effort",
        None => catalogue()
            .iter()
            .find(|e| e.name == name.trim_start_matches('/'))
            .is_some_and(|e| e.offered_best_effort),
    };
    if best_effort {
        qos::sensor_data()
    } else if name.trim_start_matches('/') == topics::CLOCK {
        qos::clock_publisher()
    } else {
        qos::reliable()
    }
}

/// Every topic of the contract (`balancebot_msgs::topics::TOPICS`), `clock` first (it sets the
/// log time of the others).
pub fn catalogue() -> Vec<CatalogueEntry> {
    topics::TOPICS
        .iter()
        .map(|topic| CatalogueEntry {
            name: topic.name,
            type_name: topic.type_name,
            offered_best_effort: topic.qos.best_effort(),
        })
        .collect()
}

/// The catalogue entry whose type is `type_name`, if the project knows that type.
pub fn entry_for_type(type_name: &str) -> Option<CatalogueEntry> {
    catalogue().into_iter().find(|e| e.type_name == type_name)
}

/// Which topics to record or play: an explicit list, a pattern, or everything.
#[derive(Clone, Debug, Default)]
pub struct Selection {
    /// Names, relative (`state`) or absolute (`/state`); empty: no list.
    pub names: Vec<String>,
    /// Matched against the absolute name (`/controller/status`); `None`: no pattern.
    pub pattern: Option<regex::Regex>,
    /// Names never selected, whatever the list or pattern say (`ros2 bag record
    /// --exclude-topics`); relative or absolute.
    pub excluded: Vec<String>,
}

impl Selection {
    /// A selection from a list and a pattern text (empty text: no pattern).
    pub fn new(names: Vec<String>, pattern: &str) -> Result<Selection, String> {
        let pattern = if pattern.is_empty() {
            None
        } else {
            Some(regex::Regex::new(pattern).map_err(|e| format!("topics_regex: {e}"))?)
        };
        Ok(Selection {
            names,
            pattern,
            excluded: Vec::new(),
        })
    }

    /// The same selection without `names`.
    pub fn excluding(mut self, names: Vec<String>) -> Selection {
        self.excluded = names;
        self
    }

    /// With neither a list nor a pattern everything is selected; with both, either selects.
    pub fn selects(&self, absolute_name: &str) -> bool {
        let relative = absolute_name.trim_start_matches('/');
        let named = |n: &String| n == absolute_name || n.trim_start_matches('/') == relative;
        if self.excluded.iter().any(named) {
            return false;
        }
        if self.names.is_empty() && self.pattern.is_none() {
            return true;
        }
        self.names.iter().any(named)
            || self
                .pattern
                .as_ref()
                .is_some_and(|p| p.is_match(absolute_name))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_catalogue_type_has_a_complete_schema() {
        for entry in catalogue() {
            let schema = balancebot_msgs::ros2msg_schema(entry.type_name)
                .unwrap_or_else(|| panic!("no schema for {}", entry.type_name));
            rosbag::TopicSpec::new(
                &format!("/{}", entry.name),
                entry.type_name,
                &schema,
                &[entry.offered_qos()],
            )
            .unwrap();
        }
    }

    #[test]
    fn selection_by_list_pattern_or_default() {
        let all = Selection::new(vec![], "").unwrap();
        assert!(all.selects("/imu"));
        let list = Selection::new(vec!["state".into(), "/voltage_command".into()], "").unwrap();
        assert!(list.selects("/state") && list.selects("/voltage_command"));
        assert!(!list.selects("/imu"));
        let pattern = Selection::new(vec![], "^/controller/").unwrap();
        assert!(pattern.selects("/controller/status") && !pattern.selects("/state"));
        assert!(Selection::new(vec![], "(").is_err());
        let without_bridge = Selection::new(vec![], "")
            .unwrap()
            .excluding(vec!["hw_bridge/status".into()]);
        assert!(without_bridge.selects("/state") && !without_bridge.selects("/hw_bridge/status"));
        let listed_but_excluded = Selection::new(vec!["state".into()], "")
            .unwrap()
            .excluding(vec!["/state".into()]);
        assert!(!listed_but_excluded.selects("/state"));
    }

    #[test]
    fn sensor_topics_are_read_best_effort() {
        use ros2_client::qos::Reliability;
        let imu = catalogue().into_iter().find(|e| e.name == "imu").unwrap();
        assert_eq!(imu.recorder_qos().reliability, Reliability::BestEffort);
        let state = catalogue().into_iter().find(|e| e.name == "state").unwrap();
        assert!(matches!(
            state.recorder_qos().reliability,
            Reliability::Reliable { .. }
        ));
    }
}

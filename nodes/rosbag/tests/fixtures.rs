//! The bags rosbag2 itself wrote (vendored in tests/fixtures/rosbag2-jazzy): every one opens, lists its topics with the
//! counts of its MCAP statistics, and every message decodes with the bag's own schema.

use rosbag::Bag;
use rosbag::cdr::{self, Value};
use rosbag::msgdef::Schema;
use std::collections::HashMap;
use std::path::PathBuf;

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/rosbag2-jazzy")
}

fn counts(path: &str) -> Vec<(String, String, u64)> {
    let bag = Bag::open(fixtures().join(path)).unwrap_or_else(|e| panic!("{e}"));
    let contents = bag.contents().unwrap_or_else(|e| panic!("{e}"));
    contents
        .topics
        .iter()
        .map(|t| (t.name.clone(), t.type_name.clone(), t.message_count))
        .collect()
}

/// Reads every message and decodes it; returns the decoded values per topic.
fn decode_all(path: &str) -> HashMap<String, Vec<Value>> {
    let bag = Bag::open(fixtures().join(path)).unwrap();
    let mut schemas: HashMap<usize, Schema> = HashMap::new();
    let mut values: HashMap<String, Vec<Value>> = HashMap::new();
    let contents = bag
        .read(|topic, message| {
            let schema = match schemas.entry(topic.index) {
                std::collections::hash_map::Entry::Occupied(entry) => entry.into_mut(),
                std::collections::hash_map::Entry::Vacant(entry) => entry.insert(
                    Schema::parse(&topic.type_name, &topic.schema_text)
                        .map_err(|e| e.to_string())?,
                ),
            };
            let value = cdr::decode(schema, message.data).map_err(|e| e.to_string())?;
            values.entry(topic.name.clone()).or_default().push(value);
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{e}"));
    let scanned: u64 = contents.topics.iter().map(|t| t.message_count).sum();
    assert_eq!(
        scanned,
        values.values().map(|v| v.len() as u64).sum::<u64>()
    );
    values
}

const ALL: &[&str] = &[
    "talker",
    "bag_with_topics_and_service_events",
    "multiple_files",
    "wbag",
    "cdr_test_0.mcap",
    "wrong_rmw_test_0.mcap",
    "only_topics.mcap",
    "topics_and_services.mcap",
    "only_services.mcap",
    "rewriter_a_0.mcap",
    "rewriter_b_0.mcap",
    "test_bag_for_seek_0.mcap",
];

#[test]
fn every_fixture_opens_and_every_message_decodes() {
    for path in ALL {
        let listed = counts(path);
        let decoded = decode_all(path);
        for (name, _, count) in &listed {
            let got = decoded.get(name).map_or(0, |v| v.len() as u64);
            assert_eq!(got, *count, "{path} {name}");
        }
        eprintln!("{path}: {listed:?}");
    }
}

#[test]
fn talker_trusts_the_channels() {
    let topics = counts("talker");
    assert!(topics.contains(&("/topic".into(), "std_msgs/msg/String".into(), 10)));
    assert!(topics.contains(&("/rosout".into(), "rcl_interfaces/msg/Log".into(), 10)));
    let values = decode_all("talker");
    let text = values["/topic"][0].at("data").unwrap();
    assert!(
        matches!(text, Value::String(s) if s.starts_with("Hello, world!")),
        "{text:?}"
    );
}

#[test]
fn split_files_are_read_in_order() {
    assert_eq!(
        counts("multiple_files"),
        vec![(
            "/chatter".into(),
            "std_msgs/msg/String".into(),
            1324 + 1324 + 529
        )]
    );
    let wbag = counts("wbag");
    assert_eq!(wbag.len(), 8);
}

#[test]
fn cdr_test_values() {
    let values = decode_all("cdr_test_0.mcap");
    let basic = &values["/test_topic"][0];
    eprintln!("{basic:?}");
    assert_eq!(basic.at("int32_value"), Some(&Value::Int(123)));
    let arrays = &values["/array_topic"][0];
    let Some(Value::Array(strings)) = arrays.at("string_values") else {
        panic!("{arrays:?}")
    };
    assert_eq!(strings.len(), 3);
    assert!(arrays.at("alignment_check").is_some());
    eprintln!("{arrays:?}");
}

#[test]
fn old_style_names_and_no_leading_slash() {
    assert_eq!(
        counts("test_bag_for_seek_0.mcap"),
        vec![("topic1".into(), "test_msgs/BasicTypes".into(), 5)]
    );
    let rewriter = counts("rewriter_a_0.mcap");
    assert!(
        rewriter.iter().any(|(name, _, _)| name == "a_empty"),
        "{rewriter:?}"
    );
}

/// rosbag2 wrote the true RIHS01 hash of each service-event type; ours must agree.
#[test]
fn type_hashes_match_rosbag2() {
    let bag = Bag::open(fixtures().join("bag_with_topics_and_service_events")).unwrap();
    let contents = bag.contents().unwrap();
    let mut checked = 0;
    for topic in &contents.topics {
        let Some(hash) = topic.type_hash.as_deref().filter(|h| !h.is_empty()) else {
            continue;
        };
        let schema = Schema::parse(&topic.type_name, &topic.schema_text).unwrap();
        assert_eq!(rosbag::typehash::rihs01(&schema), hash, "{}", topic.name);
        checked += 1;
    }
    assert!(checked >= 3);
}

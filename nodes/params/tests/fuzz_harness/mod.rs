//! What the `params_load` fuzz target checks for one input, shared by the cargo-fuzz target
//! (`fuzz/fuzz_targets/params_load.rs` includes this file by path) and the bounded-time cargo
//! test (`tests/fuzz.rs`: seed corpus, regressions, proptest over bytes and structured files).
//!
//! Input: a parameter file's text, optionally followed by a NUL byte and `NODE.KEY:=VALUE`
//! override lines. Properties: nothing panics or hangs; every error is one line; a loaded set
//! reads back as a section of every node it names, and its parameter-file dump
//! ([`ParameterSet::to_params_file`], what the launcher hands a node) loads again to the same
//! keys and values.
#![allow(dead_code)]

use params::{ConfigError, ParamError, ParameterSet, Validate};
use serde::Deserialize;

/// Any section, untyped.
#[derive(Debug, PartialEq, Deserialize)]
#[serde(transparent)]
pub struct Untyped(pub serde_yaml_ng::Value);

impl Validate for Untyped {
    fn validate(&self) -> Result<(), ParamError> {
        Ok(())
    }
}

fn one_line(error: &ConfigError) {
    let text = error.to_string();
    assert!(!text.contains('\n') && !text.contains('\r'), "{text:?}");
}

/// The node names a parameter file's text seems to address (its unindented keys), plus the
/// project's own.
fn nodes_of(text: &str) -> Vec<String> {
    let mut nodes: Vec<String> = [
        "controller",
        "plant_sim",
        "disturbance",
        "balancebot",
        "/**",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for line in text.lines().take(64) {
        if let Some((key, _)) = line.split_once(':')
            && !key.starts_with([' ', '\t', '#', '-'])
            && !key.is_empty()
        {
            nodes.push(key.trim_matches(['"', '\'']).to_string());
        }
    }
    nodes.sort();
    nodes.dedup();
    nodes
}

/// Loads `data` (and its overrides) and checks the properties above.
pub fn load(data: &[u8]) {
    let (file, overrides) = match data.iter().position(|&b| b == 0) {
        Some(split) => (&data[..split], &data[split + 1..]),
        None => (data, &[][..]),
    };
    let Ok(text) = std::str::from_utf8(file) else {
        // load_file refuses it while reading (tests/fuzz.rs checks that message); load_str
        // takes only text
        return;
    };
    let mut set = ParameterSet::new();
    if let Err(error) = set.load_str(text, "fuzz.yaml") {
        one_line(&error);
        return;
    }
    for line in String::from_utf8_lossy(overrides).lines().take(16) {
        let Some((path, value)) = line.split_once(":=") else {
            continue;
        };
        let (node, key) = path.split_once('.').unwrap_or(("controller", path));
        if let Err(error) = set.set_override(node, key, value) {
            one_line(&error);
        }
    }
    for node in nodes_of(text) {
        match set.read::<Untyped>(&node, "") {
            Ok(_) => {}
            Err(error) => one_line(&error),
        }
        let keys = set.keys(&node);
        let dump = set.to_params_file(&node);
        let mut again = ParameterSet::new();
        again
            .load_str(&dump, "dump.yaml")
            .unwrap_or_else(|e| panic!("the dump of {node} does not load: {e}\n{dump}"));
        assert_eq!(again.keys(&node), keys, "{dump}");
        let first: Result<Untyped, _> = set.read(&node, "");
        let second: Result<Untyped, _> = again.read(&node, "");
        if let (Ok(first), Ok(second)) = (first, second) {
            assert_eq!(first, second, "{dump}");
        }
    }
}

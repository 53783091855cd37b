//! ROS 2 parameter files (`--params-file`): load, merge and read typed, validated sections, with
//! errors that name the file, the key and what is allowed.
//!
//! A file holds one section per node, as `ros2 run … --ros-args --params-file` expects:
//!
//! ```yaml
//! controller:            # node name, `/controller`, or `/**` for every node
//!   ros__parameters:
//!     strategy: lqr
//!     pd:
//!       kp: 2.8          # nested maps are ROS's dotted names: `pd.kp`
//! ```
//!
//! Later files and `-p key:=value` overrides win over earlier ones, key by key, as in ROS 2.
//!
//! ```
//! use params::{ParameterSet, Validate, ParamError};
//! #[derive(serde::Deserialize)]
//! #[serde(deny_unknown_fields)]
//! struct Pd { kp: f64, kd: f64 }
//! impl Validate for Pd {
//!     fn validate(&self) -> Result<(), ParamError> { params::require_non_negative("kp", self.kp) }
//! }
//! let mut set = ParameterSet::new();
//! set.load_str("controller:\n  ros__parameters:\n    pd: {kp: 2.8, kd: 0.027}\n", "inline.yaml").unwrap();
//! set.set_override("controller", "pd.kd", "0.03").unwrap();
//! let pd: Pd = set.read("controller", "pd").unwrap();
//! assert_eq!((pd.kp, pd.kd), (2.8, 0.03));
//! let err = set.load_str("controller:\n  ros__parameters:\n    pd: {kp: .nan}\n", "bad.yaml").unwrap_err();
//! assert!(err.to_string().contains("bad.yaml") && err.to_string().contains("pd.kp"));
//! ```

use serde::de::DeserializeOwned;
use serde_yaml_ng::{Mapping, Value};
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

/// A parameter value that a typed section rejected: the key (relative to the section) and why.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamError {
    pub key: String,
    pub problem: String,
}

impl ParamError {
    pub fn new(key: impl Into<String>, problem: impl Into<String>) -> Self {
        ParamError {
            key: key.into(),
            problem: problem.into(),
        }
    }

    /// The same error with `prefix.` put before its key (for nested sections).
    pub fn within(self, prefix: &str) -> Self {
        if prefix.is_empty() {
            self
        } else {
            ParamError::new(format!("{prefix}.{}", self.key), self.problem)
        }
    }
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "parameter '{}': {}", self.key, self.problem)
    }
}

impl std::error::Error for ParamError {}

/// Checks that a typed parameter section makes sense beyond its types (signs, ranges, shapes).
pub trait Validate {
    fn validate(&self) -> Result<(), ParamError>;
}

/// `value` as a message shows it: plainly between 1e-5 and 1e16 in magnitude (`0.02`, `-1.5`,
/// `1000`), in exponent form beyond (`1e-9`, `1e308`, where plain digits would run to hundreds).
pub fn number(value: f64) -> String {
    let magnitude = value.abs();
    if value == 0.0 || !value.is_finite() || (1e-5..1e16).contains(&magnitude) {
        format!("{value}")
    } else {
        format!("{value:e}")
    }
}

/// `value` must be finite.
pub fn require_finite(key: &str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ParamError::new(
            key,
            format!("must be a finite number (got {value})"),
        ))
    }
}

/// `value` must be finite and > 0.
pub fn require_positive(key: &str, value: f64) -> Result<(), ParamError> {
    require_finite(key, value)?;
    if value > 0.0 {
        Ok(())
    } else {
        Err(ParamError::new(
            key,
            format!("must be > 0 (got {})", number(value)),
        ))
    }
}

/// `value` must be finite and ≥ 0.
pub fn require_non_negative(key: &str, value: f64) -> Result<(), ParamError> {
    require_finite(key, value)?;
    if value >= 0.0 {
        Ok(())
    } else {
        Err(ParamError::new(
            key,
            format!("must be ≥ 0 (got {})", number(value)),
        ))
    }
}

/// `value` must be finite and within `[low, high]`.
pub fn require_in_range(key: &str, value: f64, low: f64, high: f64) -> Result<(), ParamError> {
    require_finite(key, value)?;
    if (low..=high).contains(&value) {
        Ok(())
    } else {
        Err(ParamError::new(
            key,
            format!(
                "must be within [{}, {}] (got {})",
                number(low),
                number(high),
                number(value)
            ),
        ))
    }
}

/// An error in the configuration, as one line naming the file, the key and the problem.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError(String);

impl ConfigError {
    /// An error about the configuration as a whole (not one key), e.g. an unknown preset.
    pub fn new(message: impl Into<String>) -> Self {
        ConfigError(message.into())
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // One line whatever a file's keys hold: control characters (a key may be `"a\nb"`)
        // are shown escaped.
        for c in self.0.chars() {
            if c.is_control() {
                write!(f, "{}", c.escape_default())?;
            } else {
                write!(f, "{c}")?;
            }
        }
        Ok(())
    }
}

impl std::error::Error for ConfigError {}

#[derive(Clone, Debug)]
struct Entry {
    value: Value,
    origin: String,
}

/// Every parameter of every node, merged from parameter files and overrides.
#[derive(Clone, Debug, Default)]
pub struct ParameterSet {
    /// node selector (`/**` or a node name without leading slash) → dotted key → entry
    sections: BTreeMap<String, BTreeMap<String, Entry>>,
    /// origins in load order, for messages about keys that no file set
    origins: Vec<String>,
}

const WILDCARD: &str = "/**";

/// Deepest nesting accepted in a parameter file's YAML, and most parts in a dotted key
/// (`a.b.c` has 3). ROS 2 parameter files nest a handful of levels; the bound keeps a hostile
/// file from costing quadratic parse time (YAML nested 100 000 brackets deep took minutes) or
/// the stack (a key of 100 000 parts was one recursion per part).
pub const MAX_DEPTH: usize = 64;

/// The deepest nesting of YAML flow collections (`[`, `{`) in `text`, quoted scalars and
/// comments skipped, with the line where it first exceeds `limit`.
fn flow_depth_beyond(text: &str, limit: usize) -> Option<usize> {
    let mut depth = 0usize;
    for (number, line) in text.lines().enumerate() {
        let mut chars = line.chars().peekable();
        let mut previous = ' ';
        while let Some(c) = chars.next() {
            match c {
                '#' if previous.is_whitespace() => break,
                '"' => {
                    while let Some(q) = chars.next() {
                        match q {
                            '\\' => {
                                chars.next();
                            }
                            '"' => break,
                            _ => {}
                        }
                    }
                }
                '\'' if !previous.is_alphanumeric() => {
                    for q in chars.by_ref() {
                        if q == '\'' {
                            break;
                        }
                    }
                }
                '[' | '{' => {
                    depth += 1;
                    if depth > limit {
                        return Some(number + 1);
                    }
                }
                ']' | '}' => depth = depth.saturating_sub(1),
                _ => {}
            }
            previous = c;
        }
    }
    None
}

/// A key of more than [`MAX_DEPTH`] dotted parts, shortened for a message.
fn too_deep(key: &str) -> Option<(String, String)> {
    let parts = key.split('.').count();
    (parts > MAX_DEPTH).then(|| {
        let shown: String = key.chars().take(48).collect();
        (
            format!("{shown}…"),
            format!("nests {parts} levels deep; at most {MAX_DEPTH} are allowed"),
        )
    })
}

impl ParameterSet {
    pub fn new() -> Self {
        Self::default()
    }

    /// Loads a ROS 2 parameter file; its keys override those already loaded.
    pub fn load_file(&mut self, path: &Path) -> Result<(), ConfigError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError(format!("{origin}: cannot read parameter file: {e}")))?;
        self.load_str(&text, &origin)
    }

    /// Loads parameter-file text; `origin` names it in error messages.
    pub fn load_str(&mut self, text: &str, origin: &str) -> Result<(), ConfigError> {
        let fail = |problem: String| ConfigError(format!("{origin}: {problem}"));
        if let Some(line) = flow_depth_beyond(text, MAX_DEPTH) {
            return Err(fail(format!(
                "not valid YAML: nests deeper than {MAX_DEPTH} levels at line {line}"
            )));
        }
        let root: Value =
            serde_yaml_ng::from_str(text).map_err(|e| fail(format!("not valid YAML: {e}")))?;
        let Value::Mapping(nodes) = root else {
            return Err(fail(
                "a parameter file must map node names to `ros__parameters` sections".into(),
            ));
        };
        let mut parsed = Vec::new();
        for (node, section) in nodes {
            let node =
                scalar_key(&node).ok_or_else(|| fail("node names must be strings".into()))?;
            let params = match section {
                Value::Mapping(mut m) if m.len() == 1 => m.remove("ros__parameters"),
                _ => None,
            };
            let Some(params) = params else {
                return Err(fail(format!(
                    "node '{node}' must hold exactly one key, `ros__parameters`"
                )));
            };
            // (found by fuzzing: a scalar here became a parameter with an empty name)
            let params = match params {
                Value::Mapping(_) => params,
                Value::Null => Value::Mapping(Mapping::new()),
                _ => {
                    return Err(fail(format!(
                        "node '{node}': `ros__parameters` must map parameter names to values"
                    )));
                }
            };
            let mut flat = Vec::new();
            flatten("", params, &mut flat).map_err(|(key, problem)| {
                fail(format!("parameter '{}': {problem}", qualified(&node, &key)))
            })?;
            if let Some((value, group)) = value_and_group(&flat) {
                return Err(fail(format!(
                    "parameter '{}': is set both as a value and as a group (`{group}`)",
                    qualified(&node, value)
                )));
            }
            parsed.push((selector(&node), flat));
        }
        for (node, flat) in parsed {
            let section = self.sections.entry(node).or_default();
            for (key, value) in flat {
                put(
                    section,
                    key,
                    Entry {
                        value,
                        origin: origin.to_string(),
                    },
                );
            }
        }
        self.origins.push(origin.to_string());
        Ok(())
    }

    /// A command-line override `key:=value` for `node` (value in YAML syntax, as `ros2 run -p`).
    pub fn set_override(&mut self, node: &str, key: &str, value: &str) -> Result<(), ConfigError> {
        self.set_override_from(node, key, value, "command line")
    }

    /// [`ParameterSet::set_override`] from somewhere else than the command line (a
    /// `set_parameters` request at run time): `origin` is what errors about the value name.
    pub fn set_override_from(
        &mut self,
        node: &str,
        key: &str,
        value: &str,
        origin: &str,
    ) -> Result<(), ConfigError> {
        if key.split('.').any(str::is_empty) {
            return Err(ConfigError(format!(
                "{origin}: parameter '{}': has an empty name part (ROS 2 parameter names have none)",
                qualified(node, key)
            )));
        }
        if let Some(problem) = too_deep(key).map(|(_, problem)| problem).or_else(|| {
            flow_depth_beyond(value, MAX_DEPTH)
                .map(|_| format!("not a value: nests deeper than {MAX_DEPTH} levels"))
        }) {
            return Err(ConfigError(format!(
                "{origin}: parameter '{}': {problem}",
                qualified(
                    node,
                    &too_deep(key).map_or_else(|| key.to_string(), |(k, _)| k)
                )
            )));
        }
        let parsed: Value = serde_yaml_ng::from_str(value).map_err(|e| {
            ConfigError(format!(
                "{origin}: parameter '{}': not a value: {e}",
                qualified(node, key)
            ))
        })?;
        let mut flat = Vec::new();
        flatten(key, parsed, &mut flat).map_err(|(key, problem)| {
            ConfigError(format!(
                "{origin}: parameter '{}': {problem}",
                qualified(node, &key)
            ))
        })?;
        let section = self.sections.entry(selector(node)).or_default();
        for (key, value) in flat {
            put(
                section,
                key,
                Entry {
                    value,
                    origin: origin.to_string(),
                },
            );
        }
        if !self.origins.iter().any(|o| o == origin) {
            self.origins.push(origin.to_string());
        }
        Ok(())
    }

    /// True when any loaded file or override sets a key for `node` under `prefix`.
    pub fn has(&self, node: &str, prefix: &str) -> bool {
        self.merged(node).keys().any(|k| under(k, prefix).is_some())
    }

    /// Reads the parameters of `node` under `prefix` (`""` for all) as a typed, validated section.
    /// Unknown keys, missing keys, wrong types and failed validation all give one line naming
    /// the file that set (or should set) the key, the full key, and what is allowed.
    pub fn read<T: DeserializeOwned + Validate>(
        &self,
        node: &str,
        prefix: &str,
    ) -> Result<T, ConfigError> {
        self.read_excluding(node, prefix, &[])
    }

    /// Like [`Self::read`], leaving out the groups `excluded` (relative to `prefix`): a node
    /// binary keeps its own run-time keys (e.g. `run.*`) beside a library's section, and each
    /// side reads its part with unknown-key checking intact.
    pub fn read_excluding<T: DeserializeOwned + Validate>(
        &self,
        node: &str,
        prefix: &str,
        excluded: &[&str],
    ) -> Result<T, ConfigError> {
        let merged = self.merged(node);
        let mut tree = Mapping::new();
        for (key, entry) in &merged {
            if let Some(rest) = under(key, prefix)
                && !excluded
                    .iter()
                    .any(|group| rest == *group || under(rest, group).is_some())
            {
                insert_dotted(&mut tree, rest, entry.value.clone());
            }
        }
        let value: T = serde_path_to_error::deserialize(Value::Mapping(tree)).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner().to_string();
            let (key, problem) = describe_serde_error(&path, &inner);
            self.error_at(node, &join(prefix, &key), &problem, &merged)
        })?;
        value
            .validate()
            .map_err(|e| self.error_at(node, &join(prefix, &e.key), &e.problem, &merged))?;
        Ok(value)
    }

    /// Checks that every key of `node` under `prefix` lies in one of the `allowed` groups (its
    /// first dotted part). For a section whose groups are only known at run time (a registry of
    /// plug-ins), so that a typo still gets the one-line "unknown key" error naming the file.
    pub fn check_groups(
        &self,
        node: &str,
        prefix: &str,
        allowed: &[&str],
    ) -> Result<(), ConfigError> {
        let merged = self.merged(node);
        for key in merged.keys() {
            let Some(rest) = under(key, prefix) else {
                continue;
            };
            let group = rest.split('.').next().unwrap_or(rest);
            if !allowed.contains(&group) {
                let list: Vec<String> = allowed.iter().map(|g| format!("`{g}`")).collect();
                return Err(self.error_at(
                    node,
                    &join(prefix, group),
                    &format!("unknown key; allowed keys here: {}", list.join(", ")),
                    &merged,
                ));
            }
        }
        Ok(())
    }

    /// A one-line error about `node`'s `key` (relative to the node), naming the file that set
    /// it (or, if none did, the files loaded), as [`Self::read`]'s errors do: for checks that
    /// span sections, such as a run's length against its control period.
    pub fn refuse(&self, node: &str, key: &str, problem: &str) -> ConfigError {
        self.error_at(node, key, problem, &self.merged(node))
    }

    /// The dotted keys set for `node` (wildcard section and its own), sorted.
    pub fn keys(&self, node: &str) -> Vec<String> {
        self.merged(node).into_keys().collect()
    }

    /// The merged parameters of `node` (wildcard section, then its own) as one ROS 2 parameter
    /// file holding a single section for it: what a launcher hands a node process as
    /// `--params-file`, so the node sees exactly the configuration the launcher resolved.
    pub fn to_params_file(&self, node: &str) -> String {
        let mut tree = Mapping::new();
        for (key, entry) in self.merged(node) {
            insert_dotted(&mut tree, &key, entry.value);
        }
        let mut section = Mapping::new();
        section.insert(
            Value::String("ros__parameters".into()),
            Value::Mapping(tree),
        );
        let mut root = Mapping::new();
        root.insert(Value::String(selector(node)), Value::Mapping(section));
        // a mapping of strings, numbers, booleans and sequences always serialises
        serde_yaml_ng::to_string(&Value::Mapping(root)).unwrap_or_default()
    }

    fn merged(&self, node: &str) -> BTreeMap<String, Entry> {
        let mut merged = BTreeMap::new();
        for sel in [WILDCARD.to_string(), selector(node)] {
            if let Some(section) = self.sections.get(&sel) {
                for (k, v) in section {
                    // a key set for this node wins over the wildcard, even from an earlier file:
                    // rclcpp applies `/**` first and the node's own section after it.
                    put(&mut merged, k.clone(), v.clone());
                }
            }
        }
        merged
    }

    fn error_at(
        &self,
        node: &str,
        key: &str,
        problem: &str,
        merged: &BTreeMap<String, Entry>,
    ) -> ConfigError {
        // the file that set this key, or one that set a key beside it, or every file loaded
        let origin = merged
            .get(key)
            .or_else(|| {
                let parent = key.rsplit_once('.').map(|(p, _)| p).unwrap_or("");
                merged
                    .iter()
                    .find(|(k, _)| under(k, parent).is_some())
                    .map(|(_, e)| e)
            })
            .map(|e| e.origin.clone())
            .unwrap_or_else(|| {
                if self.origins.is_empty() {
                    "no parameter file".to_string()
                } else {
                    self.origins.join(", ")
                }
            });
        ConfigError(format!(
            "{origin}: parameter '{}': {problem}",
            qualified(node, key)
        ))
    }
}

/// Sets `key` in `section`, replacing what a group and a value of the same name held: a later
/// `a: 1` replaces an earlier `a.b: 2` (and the other way round), as nested YAML would, so that
/// a section never holds both (its parameter-file dump could not).
fn put(section: &mut BTreeMap<String, Entry>, key: String, entry: Entry) {
    let mut end = 0;
    while let Some(dot) = key[end..].find('.') {
        section.remove(&key[..end + dot]);
        end += dot + 1;
    }
    let group = format!("{key}.");
    let below: Vec<String> = section
        .range(group.clone()..)
        .take_while(|(k, _)| k.starts_with(&group))
        .map(|(k, _)| k.clone())
        .collect();
    for k in below {
        section.remove(&k);
    }
    section.insert(key, entry);
}

/// A key of one file that is both a value and a group (`a: 1` beside `a.b: 2`), with a key of
/// that group.
fn value_and_group(flat: &[(String, Value)]) -> Option<(&str, &str)> {
    let keys: std::collections::HashSet<&str> = flat.iter().map(|(k, _)| k.as_str()).collect();
    flat.iter().find_map(|(key, _)| {
        key.match_indices('.')
            .map(|(dot, _)| &key[..dot])
            .find(|group| keys.contains(group))
            .map(|value| (value, key.as_str()))
    })
}

fn selector(node: &str) -> String {
    if node == WILDCARD {
        WILDCARD.to_string()
    } else {
        // `/controller`, `controller` and `/ns/controller` all address the node `controller`
        node.rsplit('/').next().unwrap_or(node).to_string()
    }
}

fn qualified(node: &str, key: &str) -> String {
    let node = selector(node);
    if key.is_empty() {
        node
    } else {
        format!("{node}.{key}")
    }
}

fn join(prefix: &str, key: &str) -> String {
    match (prefix.is_empty(), key.is_empty()) {
        (true, _) => key.to_string(),
        (_, true) => prefix.to_string(),
        _ => format!("{prefix}.{key}"),
    }
}

/// `key` relative to `prefix`, when it lies under it.
fn under<'a>(key: &'a str, prefix: &str) -> Option<&'a str> {
    if prefix.is_empty() {
        return Some(key);
    }
    key.strip_prefix(prefix)?.strip_prefix('.')
}

fn scalar_key(v: &Value) -> Option<String> {
    match v {
        Value::String(s) => Some(s.clone()),
        Value::Number(n) => Some(n.to_string()),
        Value::Bool(b) => Some(b.to_string()),
        _ => None,
    }
}

/// Nested maps become dotted keys (ROS 2's naming); sequences and scalars are leaves.
fn flatten(
    prefix: &str,
    value: Value,
    out: &mut Vec<(String, Value)>,
) -> Result<(), (String, String)> {
    match value {
        Value::Mapping(m) => {
            for (k, v) in m {
                let k = scalar_key(&k)
                    .ok_or_else(|| (prefix.to_string(), "keys must be strings".to_string()))?;
                if k.split('.').any(str::is_empty) {
                    return Err((
                        join(prefix, &k),
                        "has an empty name part (ROS 2 parameter names have none)".into(),
                    ));
                }
                flatten(&join(prefix, &k), v, out)?;
            }
            Ok(())
        }
        _ if too_deep(prefix).is_some() => Err(too_deep(prefix).unwrap_or_default()),
        Value::Sequence(items) => {
            for item in &items {
                check_leaf(prefix, item)?;
            }
            out.push((prefix.to_string(), Value::Sequence(items)));
            Ok(())
        }
        Value::Null => Err((
            prefix.to_string(),
            "has no value (ROS 2 parameters cannot be null)".into(),
        )),
        leaf => {
            check_leaf(prefix, &leaf)?;
            out.push((prefix.to_string(), leaf));
            Ok(())
        }
    }
}

fn check_leaf(key: &str, v: &Value) -> Result<(), (String, String)> {
    match v {
        Value::Number(n) if n.as_f64().is_some_and(|f| !f.is_finite()) => Err((
            key.to_string(),
            format!("must be a finite number (got {n})"),
        )),
        Value::Mapping(_) | Value::Sequence(_) => {
            Err((key.to_string(), "arrays may hold only scalars".to_string()))
        }
        Value::Tagged(_) => Err((
            key.to_string(),
            "YAML tags are not ROS 2 parameter values".into(),
        )),
        _ => Ok(()),
    }
}

fn insert_dotted(tree: &mut Mapping, key: &str, value: Value) {
    match key.split_once('.') {
        None => {
            tree.insert(Value::String(key.to_string()), value);
        }
        Some((head, rest)) => {
            let child = tree
                .entry(Value::String(head.to_string()))
                .or_insert_with(|| Value::Mapping(Mapping::new()));
            if !child.is_mapping() {
                *child = Value::Mapping(Mapping::new());
            }
            if let Value::Mapping(m) = child {
                insert_dotted(m, rest, value);
            }
        }
    }
}

/// Turns serde's message into (key relative to the section, problem) in plain words.
fn describe_serde_error(path: &str, message: &str) -> (String, String) {
    let path = if path == "." { "" } else { path };
    let quoted = |m: &str, lead: &str| -> Option<(String, String)> {
        let rest = m.strip_prefix(lead)?;
        let (name, tail) = rest.split_once('`')?;
        Some((
            name.to_string(),
            tail.trim_start_matches([',', ' ']).to_string(),
        ))
    };
    if let Some((field, _)) = quoted(message, "missing field `") {
        return (
            join(path, &field),
            "missing (this key is required)".to_string(),
        );
    }
    if let Some((field, expected)) = quoted(message, "unknown field `") {
        let allowed = expected
            .replace("expected one of ", "")
            .replace("expected ", "");
        // serde_path_to_error's path already ends at the unknown key
        let key = if path.rsplit('.').next() == Some(field.as_str()) {
            path.to_string()
        } else {
            join(path, &field)
        };
        return (key, format!("unknown key; allowed keys here: {allowed}"));
    }
    if let Some((variant, expected)) = quoted(message, "unknown variant `") {
        let allowed = expected
            .replace("expected one of ", "")
            .replace("expected ", "");
        return (
            path.to_string(),
            format!("unknown value '{variant}'; allowed: {allowed}"),
        );
    }
    (path.to_string(), message.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    struct Robot {
        mass_kg: f64,
        #[serde(default)]
        kind: Kind,
    }

    #[derive(Deserialize, Debug, Default, PartialEq)]
    #[serde(rename_all = "kebab-case")]
    enum Kind {
        #[default]
        Nonlinear,
        PaperLinear,
    }

    impl Validate for Robot {
        fn validate(&self) -> Result<(), ParamError> {
            require_positive("mass_kg", self.mass_kg)
        }
    }

    fn set(text: &str) -> ParameterSet {
        let mut s = ParameterSet::new();
        s.load_str(text, "config/robot.yaml").unwrap();
        s
    }

    #[test]
    fn reads_nested_section_and_wildcard() {
        let s = set(
            "/**:\n  ros__parameters:\n    robot: {mass_kg: 1.5}\nplant_sim:\n  ros__parameters:\n    robot:\n      kind: paper-linear\n",
        );
        let r: Robot = s.read("/plant_sim", "robot").unwrap();
        assert_eq!(r.mass_kg, 1.5);
        assert_eq!(r.kind, Kind::PaperLinear);
    }

    #[test]
    fn later_files_and_overrides_win() {
        let mut s = set("plant_sim:\n  ros__parameters:\n    robot: {mass_kg: 1.5}\n");
        s.load_str(
            "plant_sim:\n  ros__parameters:\n    robot.mass_kg: 2.0\n",
            "second.yaml",
        )
        .unwrap();
        assert_eq!(s.read::<Robot>("plant_sim", "robot").unwrap().mass_kg, 2.0);
        s.set_override("plant_sim", "robot.mass_kg", "3").unwrap();
        assert_eq!(s.read::<Robot>("plant_sim", "robot").unwrap().mass_kg, 3.0);
    }

    #[test]
    fn unknown_key_names_file_key_and_allowed() {
        let s = set("plant_sim:\n  ros__parameters:\n    robot: {mass_kg: 1.5, mas_kg: 2}\n");
        let e = s
            .read::<Robot>("plant_sim", "robot")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("config/robot.yaml: parameter 'plant_sim.robot.mas_kg': unknown key"),
            "{e}"
        );
        assert!(e.contains("mass_kg") && e.contains("kind"), "{e}");
    }

    #[test]
    fn missing_key_is_named() {
        let s = set("plant_sim:\n  ros__parameters:\n    robot: {kind: nonlinear}\n");
        let e = s
            .read::<Robot>("plant_sim", "robot")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "config/robot.yaml: parameter 'plant_sim.robot.mass_kg': missing (this key is required)"
        );
    }

    #[test]
    fn negative_mass_fails_validation() {
        let s = set("plant_sim:\n  ros__parameters:\n    robot: {mass_kg: -1.5}\n");
        let e = s
            .read::<Robot>("plant_sim", "robot")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "config/robot.yaml: parameter 'plant_sim.robot.mass_kg': must be > 0 (got -1.5)"
        );
    }

    #[test]
    fn non_finite_number_rejected_at_load() {
        let mut s = ParameterSet::new();
        for bad in [".nan", ".inf", "-.inf"] {
            let e = s
                .load_str(
                    &format!("plant_sim:\n  ros__parameters:\n    robot: {{mass_kg: {bad}}}\n"),
                    "x.yaml",
                )
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with(
                    "x.yaml: parameter 'plant_sim.robot.mass_kg': must be a finite number"
                ),
                "{e}"
            );
        }
    }

    #[test]
    fn unknown_variant_lists_allowed_values() {
        let s = set("plant_sim:\n  ros__parameters:\n    robot: {mass_kg: 1, kind: linear}\n");
        let e = s
            .read::<Robot>("plant_sim", "robot")
            .unwrap_err()
            .to_string();
        assert!(e.contains("'plant_sim.robot.kind': unknown value 'linear'; allowed: `nonlinear` or `paper-linear`"), "{e}");
    }

    #[test]
    fn excluded_groups_are_left_to_another_reader() {
        let s = set("plant_sim:\n  ros__parameters:\n    robot: {mass_kg: 1.5, run: {mode: x}}\n");
        assert!(s.read::<Robot>("plant_sim", "robot").is_err());
        let r: Robot = s.read_excluding("plant_sim", "robot", &["run"]).unwrap();
        assert_eq!(r.mass_kg, 1.5);
    }

    #[test]
    fn params_file_dump_reads_back_the_same_values() {
        let mut s = set(
            "/**:\n  ros__parameters:\n    robot: {mass_kg: 1.5}\nplant_sim:\n  ros__parameters:\n    robot:\n      kind: paper-linear\n",
        );
        s.set_override("plant_sim", "robot.mass_kg", "2.25")
            .unwrap();
        let text = s.to_params_file("/plant_sim");
        let mut back = ParameterSet::new();
        back.load_str(&text, "dump.yaml").unwrap();
        let r: Robot = back.read("plant_sim", "robot").unwrap();
        assert_eq!((r.mass_kg, r.kind), (2.25, Kind::PaperLinear));
        assert!(
            text.starts_with("plant_sim:\n  ros__parameters:\n"),
            "{text}"
        );
    }

    #[test]
    fn structure_errors_name_the_file() {
        let mut s = ParameterSet::new();
        let e = s
            .load_str("plant_sim:\n  robot: 1\n", "y.yaml")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("y.yaml: node 'plant_sim' must hold exactly one key"),
            "{e}"
        );
        let e = s.load_str("[1, 2", "z.yaml").unwrap_err().to_string();
        assert!(e.starts_with("z.yaml: not valid YAML"), "{e}");
    }
}

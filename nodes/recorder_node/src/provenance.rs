//! The provenance a launcher hands the recorder: key/value entries and files to attach.
//!
//! File format (YAML):
//! ```yaml
//! entries: {scenario: paper-impulse, controller: lqr, git_revision: 1a2b3c}
//! attachments: [bags/run-1.run/plant_sim.params.yaml]
//! ```

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Entries copied into metadata.yaml's `custom_data` too (short, human-facing).
pub const SUMMARY_KEYS: [&str; 5] = [
    "controller",
    "scenario",
    "software_version",
    "git_revision",
    "time_mode",
];

/// What to store about a run beside its messages.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Provenance {
    /// The `balancebot` metadata record (what `balancebot analyze` and `bag info` read).
    pub entries: BTreeMap<String, String>,
    /// Files stored as MCAP attachments (parameter files, scenario, preset).
    pub attachments: Vec<PathBuf>,
}

impl Provenance {
    /// Reads a provenance file; errors name it.
    pub fn load(path: &Path) -> Result<Provenance, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_yaml_ng::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// The entries that go to metadata.yaml's `custom_data`.
    pub fn summary(&self) -> BTreeMap<String, String> {
        self.entries
            .iter()
            .filter(|(k, _)| SUMMARY_KEYS.contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn provenance_file_parses_and_summarises() {
        let p: Provenance = serde_yaml_ng::from_str(
            "entries: {controller: lqr, plant_parameters: long}\nattachments: [a.yaml]\n",
        )
        .unwrap();
        assert_eq!(p.attachments, vec![PathBuf::from("a.yaml")]);
        assert_eq!(p.summary().len(), 1);
        assert!(serde_yaml_ng::from_str::<Provenance>("other: 1").is_err());
    }
}

//! ROS 2 command-line arguments (`--ros-args … [--]`), split from the node's own arguments.

use std::fmt;
use std::path::PathBuf;

/// A name remapping `from:=to`, optionally for one node only (`node:from:=to`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Remap {
    pub node: Option<String>,
    pub from: String,
    pub to: String,
}

/// A `-p name:=value` parameter override (value in YAML syntax).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParamOverride {
    pub name: String,
    pub value: String,
}

/// What `--ros-args` said. `__ns`/`__node` remaps are kept apart from name remaps.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RosArgs {
    pub remaps: Vec<Remap>,
    pub namespace: Option<String>,
    pub node_name: Option<String>,
    pub params: Vec<ParamOverride>,
    pub params_files: Vec<PathBuf>,
    /// `--log-level LEVEL` (or `name:=LEVEL` for one logger), as given.
    pub log_levels: Vec<String>,
    /// Arguments accepted but not acted upon (enclaves, log-output switches), one line each.
    pub warnings: Vec<String>,
}

/// A `--ros-args` section that does not parse.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ArgsError(pub String);

impl fmt::Display for ArgsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "--ros-args: {}", self.0)
    }
}

impl std::error::Error for ArgsError {}

impl RosArgs {
    /// Splits `args` (program name first, as `std::env::args()`) into the arguments for clap
    /// (program name included) and the ROS arguments. Several `--ros-args` sections may appear;
    /// each runs to the next `--` or the end.
    pub fn split<I, S>(args: I) -> Result<(Vec<String>, RosArgs), ArgsError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let mut own = Vec::new();
        let mut ros = RosArgs::default();
        let mut args = args.into_iter().map(Into::into);
        while let Some(arg) = args.next() {
            if arg != "--ros-args" {
                own.push(arg);
                continue;
            }
            while let Some(arg) = args.next() {
                if arg == "--" {
                    break;
                }
                if arg == "--ros-args" {
                    continue;
                }
                ros.take(&arg, &mut args)?;
            }
        }
        Ok((own, ros))
    }

    /// The ROS arguments of this process; the rest is returned for clap.
    pub fn from_env() -> Result<(Vec<String>, RosArgs), ArgsError> {
        RosArgs::split(std::env::args())
    }

    fn take(
        &mut self,
        flag: &str,
        rest: &mut impl Iterator<Item = String>,
    ) -> Result<(), ArgsError> {
        // `--remap=a:=b` and `-r a:=b` are both accepted, as rcl does.
        let (flag, inline) = match flag.split_once('=') {
            Some((f, v)) if f.starts_with("--") && !f.contains(":") => (f, Some(v.to_string())),
            _ => (flag, None),
        };
        let mut value = |what: &str| {
            inline
                .clone()
                .or_else(|| rest.next())
                .ok_or_else(|| ArgsError(format!("{flag} needs {what}")))
        };
        match flag {
            "-r" | "--remap" => self.add_remap(&value("a `from:=to` rule")?),
            "-p" | "--param" => {
                let rule = value("a `name:=value` pair")?;
                let (name, value) = rule
                    .split_once(":=")
                    .filter(|(name, _)| !name.is_empty())
                    .ok_or_else(|| ArgsError(format!("-p {rule}: expected name:=value")))?;
                self.params.push(ParamOverride {
                    name: name.to_string(),
                    value: value.to_string(),
                });
                Ok(())
            }
            "--params-file" => {
                self.params_files.push(PathBuf::from(value("a file")?));
                Ok(())
            }
            "--log-level" => {
                self.log_levels.push(value("a level")?);
                Ok(())
            }
            "-e" | "--enclave" => {
                let enclave = value("an enclave")?;
                self.warnings.push(format!(
                    "--enclave {enclave} ignored: DDS security is not enabled"
                ));
                Ok(())
            }
            "--log-config-file" => {
                let file = value("a file")?;
                self.warnings
                    .push(format!("--log-config-file {file} ignored"));
                Ok(())
            }
            "--enable-rosout-logs"
            | "--disable-rosout-logs"
            | "--enable-stdout-logs"
            | "--disable-stdout-logs"
            | "--enable-external-lib-logs"
            | "--disable-external-lib-logs" => {
                self.warnings.push(format!("{flag} ignored"));
                Ok(())
            }
            other => Err(ArgsError(format!("unknown argument '{other}'"))),
        }
    }

    fn add_remap(&mut self, rule: &str) -> Result<(), ArgsError> {
        let bad = || ArgsError(format!("-r {rule}: expected from:=to or node:from:=to"));
        let (lhs, to) = rule.split_once(":=").ok_or_else(bad)?;
        // A node prefix is `name:` before the rule; `~` and `/` never start one.
        let (node, from) = match lhs.split_once(':') {
            Some((node, from)) if !node.is_empty() => (Some(node.to_string()), from),
            Some(_) => return Err(bad()),
            None => (None, lhs),
        };
        if from.is_empty() || to.is_empty() {
            return Err(bad());
        }
        match from {
            "__ns" => {
                self.namespace = Some(normalize_namespace(to));
                Ok(())
            }
            "__node" | "__name" => {
                self.node_name = Some(to.to_string());
                Ok(())
            }
            _ => {
                self.remaps.push(Remap {
                    node,
                    from: from.to_string(),
                    to: to.to_string(),
                });
                Ok(())
            }
        }
    }
}

/// `ns`, `/ns/` → `/ns`; empty → `/`.
pub(crate) fn normalize_namespace(namespace: &str) -> String {
    let trimmed = namespace.trim_matches('/');
    if trimmed.is_empty() {
        "/".to_string()
    } else {
        format!("/{trimmed}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn split(args: &[&str]) -> (Vec<String>, RosArgs) {
        RosArgs::split(args.iter().copied()).unwrap()
    }

    #[test]
    fn everything_outside_ros_args_is_left_for_clap() {
        let (own, ros) = split(&[
            "node",
            "--rate",
            "100",
            "--ros-args",
            "-r",
            "imu:=/robot/imu",
            "-p",
            "gain:=2.5",
            "--",
            "--verbose",
        ]);
        assert_eq!(own, ["node", "--rate", "100", "--verbose"]);
        assert_eq!(
            ros.remaps,
            [Remap {
                node: None,
                from: "imu".into(),
                to: "/robot/imu".into()
            }]
        );
        assert_eq!(
            ros.params,
            [ParamOverride {
                name: "gain".into(),
                value: "2.5".into()
            }]
        );
    }

    #[test]
    fn special_remaps_set_namespace_and_node_name() {
        let (_, ros) = split(&[
            "n",
            "--ros-args",
            "-r",
            "__ns:=robot/",
            "--remap",
            "__node:=ctl",
        ]);
        assert_eq!(ros.namespace.as_deref(), Some("/robot"));
        assert_eq!(ros.node_name.as_deref(), Some("ctl"));
        assert!(ros.remaps.is_empty());
    }

    #[test]
    fn node_prefixed_remaps_and_several_sections() {
        let (own, ros) = split(&[
            "n",
            "--ros-args",
            "-r",
            "ctl:state:=est",
            "--",
            "x",
            "--ros-args",
            "--params-file",
            "a.yaml",
            "--log-level",
            "debug",
            "-e",
            "/enc",
        ]);
        assert_eq!(own, ["n", "x"]);
        assert_eq!(ros.remaps[0].node.as_deref(), Some("ctl"));
        assert_eq!(ros.params_files, [PathBuf::from("a.yaml")]);
        assert_eq!(ros.log_levels, ["debug"]);
        assert_eq!(ros.warnings.len(), 1);
    }

    #[test]
    fn malformed_sections_are_errors() {
        for bad in [
            &["n", "--ros-args", "-r"][..],
            &["n", "--ros-args", "-r", "nothing"],
            &["n", "--ros-args", "-r", ":=x"],
            &["n", "--ros-args", "-p", "novalue"],
            &["n", "--ros-args", "--frobnicate"],
        ] {
            assert!(RosArgs::split(bad.iter().copied()).is_err(), "{bad:?}");
        }
    }
}

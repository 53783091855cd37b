//! balancebot's built-in parameter files, as text: the files of this folder, compiled into the
//! binaries (the CLI, the controller node, the hardware bridge) so that they run from any
//! directory with the same defaults. A leaf crate, so each of them reads the files from one
//! place instead of reaching into the repository's layout.

/// A parameter file of this folder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BuiltinFile {
    /// The name a user gives on the command line (`--preset paper`, `--scenario quiet`).
    pub name: &'static str,
    /// Its path in the repository, for messages.
    pub path: &'static str,
    pub text: &'static str,
}

macro_rules! builtin {
    ($name:literal, $path:literal) => {
        BuiltinFile {
            name: $name,
            path: concat!("config/", $path),
            text: include_str!(concat!("../", $path)),
        }
    };
}

/// Table 1 and the plant defaults; loaded first.
pub const ROBOT: BuiltinFile = builtin!("robot", "robot.yaml");

/// Controller (and plant) presets: `paper` is Table 3 on the paper's eq. 5 plant,
/// `nonlinear-12v` is tuned by hand for the Table-1 nonlinear plant with a 12 V motor limit,
/// `tuned-itae` is `nonlinear-12v` with every controller tuned by `balancebot tune` under the
/// same ITAE cost (the command that wrote it is at its top).
pub const PRESETS: &[BuiltinFile] = &[
    builtin!("paper", "presets/paper.yaml"),
    builtin!("nonlinear-12v", "presets/nonlinear-12v.yaml"),
    builtin!("tuned-itae", "presets/tuned-itae.yaml"),
];

/// The preset of `balancebot compare --tuned`.
pub const TUNED_PRESET: BuiltinFile = PRESETS[2];

/// Scenarios: initial condition, disturbance and duration.
pub const SCENARIOS: &[BuiltinFile] = &[
    builtin!("paper-impulse", "scenarios/paper-impulse.yaml"),
    builtin!("initial-tilt", "scenarios/initial-tilt.yaml"),
    builtin!("quiet", "scenarios/quiet.yaml"),
];

/// The hardware bridge's parameters with their defaults.
pub const HW_BRIDGE: BuiltinFile = builtin!("hw_bridge", "hw_bridge.yaml");

/// The uncertainty of `balancebot montecarlo` and `robustness` (a mapping of parameter-file
/// keys to distributions, not a parameter file).
pub const UNCERTAINTY: BuiltinFile = builtin!("default", "uncertainty/default.yaml");

/// The preset the controller node starts from (the Table-1 plant's, `nonlinear-12v`).
pub const NODE_PRESET: BuiltinFile = PRESETS[1];

/// The built-in preset called `name`.
pub fn preset(name: &str) -> Option<BuiltinFile> {
    PRESETS.iter().copied().find(|f| f.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_file_is_a_parameter_file() {
        let all = PRESETS.iter().chain(SCENARIOS).chain([&ROBOT, &HW_BRIDGE]);
        for file in all {
            assert!(file.text.contains("ros__parameters:"), "{}", file.path);
        }
        assert_eq!(NODE_PRESET.name, "nonlinear-12v");
        assert_eq!(TUNED_PRESET.name, "tuned-itae");
        assert!(
            TUNED_PRESET
                .text
                .contains("produced by\n#   balancebot tune ")
        );
        assert_eq!(
            preset("paper").map(|f| f.path),
            Some("config/presets/paper.yaml")
        );
    }
}

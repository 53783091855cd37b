//! Helpers the end-to-end tests share: where the release binaries are, and node commands that
//! keep DDS on loopback. The tests themselves live in `tests/tests/*.rs`; the Python interop
//! checks in `tests/python/`.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The folder of the release binaries the tests start as processes: `BALANCEBOT_BIN_DIR`, else
/// `$CARGO_TARGET_DIR/release`, else the workspace's `target/release`.
pub fn bin_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("BALANCEBOT_BIN_DIR") {
        return PathBuf::from(dir);
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace");
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target"))
        .join("release")
}

/// The path of release binary `name`; panics with the build command when it is missing
/// (`cargo test` does not build other packages' binaries).
pub fn binary(name: &str) -> PathBuf {
    let path = bin_dir().join(name);
    assert!(
        path.exists(),
        "{} missing: run `cargo build --release --workspace --bins` first",
        path.display()
    );
    path
}

/// A command of binary `name` whose DDS stays on loopback, in ROS domain `domain`.
pub fn loopback_command(name: &str, domain: u16) -> Command {
    let mut command = Command::new(binary(name));
    command
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("ROS_DOMAIN_ID", domain.to_string());
    command
}

"""Shared fixtures: the balancebot binary under test and the repository paths."""
import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


def balancebot_path() -> pathlib.Path:
    explicit = os.environ.get("BALANCEBOT_BIN")
    if explicit:
        return pathlib.Path(explicit)
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    return target / "release" / "balancebot"


@pytest.fixture(scope="session")
def balancebot():
    """Runs `balancebot ARGS...` from the repository root and returns the CompletedProcess."""
    path = balancebot_path()
    if not path.exists():
        pytest.fail(f"{path} not built: run `cargo build --release -p balancebot` (tests/run.sh does)")

    def run(*args, check=True):
        proc = subprocess.run([str(path), *map(str, args)], cwd=REPO, capture_output=True, text=True)
        if check and proc.returncode != 0:
            raise AssertionError(f"balancebot {' '.join(map(str, args))} failed ({proc.returncode}):\n{proc.stderr}")
        return proc

    return run

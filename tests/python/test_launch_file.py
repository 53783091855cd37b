"""launch/balancebot.launch.xml, read as ros2 launch reads it (ROS 2 itself cannot be installed
here): every <executable> names a node binary that exists, every parameter file it passes
exists, and each node accepts its command line (it starts and is still running after its
parameters were read, rather than exiting with a parameter error). Both variants: plant_sim
(default) and hw:=true (hw_bridge on a port nobody serves, so it keeps reconnecting)."""
import os
import pathlib
import re
import signal
import subprocess
import time
import xml.etree.ElementTree as ET

import pytest

from conftest import REPO

LAUNCH = REPO / "launch" / "balancebot.launch.xml"


def bin_dir() -> pathlib.Path:
    explicit = os.environ.get("ROSNODE_BIN_DIR")
    if explicit:
        return pathlib.Path(explicit)
    return pathlib.Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target")) / "release"


def substitute(text: str, values: dict) -> str:
    """$(var NAME) and $(dirname), the only substitutions the file uses; others are an error."""
    def one(match):
        kind, _, name = match.group(1).partition(" ")
        if kind == "dirname":
            return str(LAUNCH.parent)
        if kind == "var" and name in values:
            return values[name]
        raise AssertionError(f"unknown substitution $({match.group(1)}) in {LAUNCH}")
    previous = None
    while previous != text:
        previous, text = text, re.sub(r"\$\(([^()]*)\)", one, text)
    return text


def commands(overrides: dict) -> dict:
    """The executables ros2 launch would start with `overrides` as launch arguments."""
    root = ET.parse(LAUNCH).getroot()
    values = {}
    for arg in root.findall("arg"):
        values[arg.get("name")] = overrides.get(arg.get("name"), arg.get("default"))
    values["bin_dir"] = str(bin_dir()) + "/"
    for let in root.findall("let"):
        values[let.get("name")] = substitute(let.get("value"), values)
    started = {}
    for executable in root.findall("executable"):
        condition_if, condition_unless = executable.get("if"), executable.get("unless")
        if condition_if is not None and substitute(condition_if, values) != "true":
            continue
        if condition_unless is not None and substitute(condition_unless, values) == "true":
            continue
        started[executable.get("name")] = substitute(executable.get("cmd"), values).split()
    return started


@pytest.mark.parametrize(
    "overrides, expected",
    [
        ({}, {"plant_sim", "controller", "disturbance"}),
        ({"hw": "true", "port": "/nonexistent/balancebot-tty", "scenario": "quiet"},
         {"hw_bridge", "controller", "disturbance"}),
    ],
)
def test_launch_file_starts_nodes_that_accept_their_arguments(overrides, expected, tmp_path):
    started = commands(overrides)
    assert set(started) == expected
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="OFF", ROS_DOMAIN_ID="231")
    processes = {}
    try:
        for name, argv in started.items():
            assert pathlib.Path(argv[0]).exists(), f"{argv[0]} not built (cargo build --release --workspace --bins)"
            files = [argv[i + 1] for i, a in enumerate(argv) if a == "--params-file"]
            for f in files:
                assert pathlib.Path(f).is_file(), f"{name}: parameter file {f} does not exist"
            log = open(tmp_path / f"{name}.log", "w")
            processes[name] = (subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT), log)
        # long enough to have read and validated its parameters and created its endpoints
        time.sleep(3.0)
        for name, (process, _) in processes.items():
            log_text = (tmp_path / f"{name}.log").read_text()
            assert process.poll() is None, f"{name} exited ({process.returncode}) on the launch file's arguments:\n{log_text}"
    finally:
        for process, log in processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process, log in processes.values():
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
            log.close()

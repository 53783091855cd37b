"""Interop with an independent DDS: Eclipse Cyclone DDS (Python binding) against balancebot's
Rust nodes (ros2-client / RustDDS), all on loopback.

Cyclone refuses to match on a wrong type name, topic name or encoding, which Rust-to-Rust tests
cannot notice. The Rust side is `rosnode_imu_publisher` and `rosnode_echo`, built by
`cargo build --release -p rosnode --bins` (tests/run.sh); ROSNODE_BIN_DIR overrides the folder.
"""
import math
import os
import pathlib
import queue
import subprocess
import threading
import time

import pytest

from conftest import REPO

DISCOVERY_TIMEOUT_S = 45.0  # generous: a loaded 2-core machine builds while tests run

# Loopback only, unicast discovery: `lo` has no MULTICAST flag. ParticipantIndex=auto gives
# Cyclone a well-known SPDP port (7410 + 250·domain + 2·index), where RustDDS's localhost
# announcements land; Peer 127.0.0.1 without a port makes Cyclone announce to the well-known
# ports of indices 0..MaxAutoParticipantIndex, where RustDDS listens.
CYCLONE_CONFIG = """<?xml version="1.0" encoding="UTF-8"?>
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain id="any">
    <General>
      <Interfaces><NetworkInterface name="lo"/></Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>11</MaxAutoParticipantIndex>
      <Peers><Peer address="127.0.0.1"/></Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
"""


def rosnode_bin(name: str) -> pathlib.Path:
    folder = os.environ.get("ROSNODE_BIN_DIR")
    if folder:
        return pathlib.Path(folder) / name
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    return target / "release" / name


class RustNode:
    """A Rust node process; its stdout lines are collected on a thread."""

    def __init__(self, domain: int, name: str, *args: str):
        path = rosnode_bin(name)
        if not path.exists():
            pytest.fail(f"{path} not built: run `cargo build --release -p rosnode --bins`")
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        self.proc = subprocess.Popen(
            [str(path), *args], cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self.lines: "queue.Queue[str]" = queue.Queue()
        self.stderr: list[str] = []
        threading.Thread(target=self._pump, args=(self.proc.stdout, self.lines.put), daemon=True).start()
        threading.Thread(target=self._pump, args=(self.proc.stderr, self.stderr.append), daemon=True).start()

    @staticmethod
    def _pump(stream, sink):
        for line in stream:
            sink(line.rstrip("\n"))

    def line(self, timeout: float):
        try:
            return self.lines.get(timeout=timeout)
        except queue.Empty:
            return None

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture(scope="module")
def dds(tmp_path_factory):
    """Cyclone on loopback: returns (module namespace, domain id) for the tests."""
    config = tmp_path_factory.mktemp("cyclone") / "cyclone.xml"
    config.write_text(CYCLONE_CONFIG)
    os.environ["CYCLONEDDS_URI"] = config.as_uri()  # read when the first participant is created
    import cyclonedds.core
    import cyclonedds.domain
    import cyclonedds.pub
    import cyclonedds.sub
    import cyclonedds.topic
    from cyclonedds.util import duration

    class Namespace:
        pass

    ns = Namespace()
    ns.core, ns.pub, ns.sub, ns.topic, ns.duration = cyclonedds.core, cyclonedds.pub, cyclonedds.sub, cyclonedds.topic, duration
    # A domain of its own, away from 0 and from the Rust tests' 100..220 range.
    ns.domain = 221 + os.getpid() % 10
    ns.participant = cyclonedds.domain.DomainParticipant(ns.domain)
    return ns


@pytest.fixture
def nodes():
    started: list[RustNode] = []
    yield started
    for node in started:
        node.stop()


def qos(dds, reliable: bool, depth: int, transient_local: bool = False):
    Policy = dds.core.Policy
    policies = [
        Policy.Reliability.Reliable(dds.duration(seconds=1)) if reliable else Policy.Reliability.BestEffort,
        Policy.History.KeepLast(depth),
        Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile,
        Policy.DataRepresentation(use_cdrv0_representation=True),  # XCDR1, as every ROS 2 RMW
    ]
    return dds.core.Qos(*policies)


def take_until(reader, predicate, timeout: float):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for sample in reader.take(N=32):
            if predicate(sample):
                return sample
        time.sleep(0.02)
    return None


def test_cyclone_receives_rust_imu(dds, nodes):
    from dds_types import Imu

    topic = dds.topic.Topic(dds.participant, "rt/imu", Imu)
    reader = dds.sub.DataReader(dds.participant, topic, qos=qos(dds, reliable=False, depth=5))
    node = RustNode(dds.domain, "rosnode_imu_publisher", "--rate", "20", "--tilt", "0.3")
    nodes.append(node)
    sample = take_until(reader, lambda s: True, DISCOVERY_TIMEOUT_S)
    assert sample is not None, f"no Imu on rt/imu; Rust stderr: {node.stderr}"
    assert sample.header.frame_id == "imu_link"
    assert sample.header.stamp.sec >= 1 and sample.header.stamp.nanosec == 0
    assert math.isclose(sample.orientation.y, math.sin(0.15), abs_tol=1e-12)
    assert math.isclose(sample.orientation.w, math.cos(0.15), abs_tol=1e-12)
    assert sample.angular_velocity.y == float(sample.header.stamp.sec)
    assert sample.linear_acceleration.z == 9.81
    assert list(sample.orientation_covariance) == [0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.01]
    assert list(sample.linear_acceleration_covariance) == [-1.0] + [0.0] * 8


def test_rust_receives_cyclone_imu(dds, nodes):
    import json

    from dds_types import Header, Imu, Quaternion, Time, Vector3

    topic = dds.topic.Topic(dds.participant, "rt/cyclone_imu", Imu)
    writer = dds.pub.DataWriter(dds.participant, topic, qos=qos(dds, reliable=False, depth=5))
    node = RustNode(
        dds.domain, "rosnode_echo", "--type", "imu", "--input", "cyclone_imu", "--qos", "sensor-data",
        "--count", "1", "--timeout", str(DISCOVERY_TIMEOUT_S),
    )
    nodes.append(node)
    sent = Imu(
        header=Header(stamp=Time(sec=7, nanosec=250), frame_id="cyclone"),
        orientation=Quaternion(x=0.0, y=0.5, z=0.0, w=math.sqrt(0.75)),
        orientation_covariance=[float(i) for i in range(9)],
        angular_velocity=Vector3(x=1.0, y=2.0, z=3.0),
        linear_acceleration=Vector3(x=-1.0, y=0.0, z=9.8),
    )
    deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
    line = None
    while line is None and time.monotonic() < deadline and node.proc.poll() is None:
        writer.write(sent)  # best-effort and volatile: keep sending until the reader matched
        line = node.line(timeout=0.2)
    line = line or node.line(timeout=1.0)
    assert line is not None, f"Rust echo got nothing; stderr: {node.stderr}"
    got = json.loads(line)
    assert got["header"] == {"stamp": {"sec": 7, "nanosec": 250}, "frame_id": "cyclone"}
    assert got["orientation"] == {"x": 0.0, "y": 0.5, "z": 0.0, "w": math.sqrt(0.75)}
    assert got["orientation_covariance"] == [float(i) for i in range(9)]
    assert got["angular_velocity"] == {"x": 1.0, "y": 2.0, "z": 3.0}
    assert got["linear_acceleration"]["z"] == 9.8


def test_cyclone_finds_rust_node_in_ros_discovery_info(dds, nodes):
    from dds_types import ParticipantEntitiesInfo

    topic = dds.topic.Topic(dds.participant, "ros_discovery_info", ParticipantEntitiesInfo)
    reader = dds.sub.DataReader(dds.participant, topic, qos=qos(dds, reliable=True, depth=100, transient_local=True))
    node = RustNode(
        dds.domain, "rosnode_imu_publisher", "--rate", "5", "--ros-args", "-r", "__node:=discovery_probe",
        "-r", "__ns:=/interop",
    )
    nodes.append(node)

    def names_probe(info):
        return any(n.node_name == "discovery_probe" and n.node_namespace == "/interop" for n in info.node_entities_info_seq)

    info = take_until(reader, names_probe, DISCOVERY_TIMEOUT_S)
    assert info is not None, f"/interop/discovery_probe not in ros_discovery_info; stderr: {node.stderr}"
    entry = next(n for n in info.node_entities_info_seq if n.node_name == "discovery_probe")
    assert entry.writer_gid_seq, "the node lists no writers (it publishes /imu and /rosout)"
    assert any(bytes(g.data) != bytes(16) for g in entry.writer_gid_seq)


def _custom_samples():
    from dds_types import (
        AppliedDisturbance, Clock, ControllerStatus, Header, JointState, StateEstimate, Time,
        VoltageCommand,
    )

    header = Header(stamp=Time(sec=3, nanosec=141_592_653), frame_id="base_link")
    return {
        "state-estimate": StateEstimate(header=header, position=0.25, velocity=-0.5, tilt=0.05, tilt_rate=-1.25),
        "voltage-command": VoltageCommand(header=header, voltage=-6.5, saturated=True),
        "applied-disturbance": AppliedDisturbance(
            header=header, profile="paper-impulse", injection="body-force", value=1.05, body_force=1.05,
            pitch_torque=0.0, voltage=0.0, position_offset=0.0,
        ),
        "controller-status": ControllerStatus(
            header=header, strategy="flc", active=False, cutoff_reason="tilt beyond 0.6 rad", saturated=True,
            voltage=12.0, sliding_surface=0.125, fuzzy_activations=[0.0, 0.25, 0.75, 1.0], tilt_reference=-0.01,
            loop_period=0.001, compute_time=3.5e-6, rejected_inputs=4, last_rejection="non-finite tilt",
            diagnostic_names=["mpc_solves", "mpc_fallbacks"], diagnostic_values=[12.0, 1.0],
        ),
        "clock": Clock(clock=Time(sec=12, nanosec=500)),
        "joint-state": JointState(
            header=header, name=["left_wheel", "right_wheel"], position=[1.0, 2.0], velocity=[0.5, 0.25], effort=[],
        ),
    }


@pytest.mark.parametrize("type_flag", list(_custom_samples()))
def test_message_round_trips_through_rust_echo(dds, nodes, type_flag):
    """Cyclone writes a sample, the Rust echo decodes and republishes it, Cyclone reads it back."""
    sample = _custom_samples()[type_flag]
    cls = type(sample)
    suffix = type_flag.replace("-", "_")
    ping = dds.topic.Topic(dds.participant, f"rt/ping_{suffix}", cls)
    pong = dds.topic.Topic(dds.participant, f"rt/pong_{suffix}", cls)
    writer = dds.pub.DataWriter(dds.participant, ping, qos=qos(dds, reliable=True, depth=10))
    reader = dds.sub.DataReader(dds.participant, pong, qos=qos(dds, reliable=True, depth=10))
    node = RustNode(
        dds.domain, "rosnode_echo", "--type", type_flag, "--input", f"ping_{suffix}", "--output", f"pong_{suffix}",
        "--qos", "reliable", "--timeout", str(DISCOVERY_TIMEOUT_S),
    )
    nodes.append(node)
    deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
    echoed = None
    while echoed is None and time.monotonic() < deadline and node.proc.poll() is None:
        writer.write(sample)  # resent until echoed: the first may precede matching
        echoed = take_until(reader, lambda s: True, 0.5)
    assert echoed is not None, f"{cls.__name__} not echoed; Rust stderr: {node.stderr}"
    assert echoed == sample

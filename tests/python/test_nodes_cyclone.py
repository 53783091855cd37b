"""balancebot's real node binaries (plant_sim, controller, disturbance) against an independent
DDS: Eclipse Cyclone DDS (Python binding), all on loopback.

Cyclone plays the other nodes' parts: the controller of a lockstep plant_sim, the clock of a
lockstep disturbance node, a rmw_cyclonedds-framed service client of the controller, a
`ros2 node list`-style reader of `ros_discovery_info`, and a misbehaving foreign peer.

Binaries: `cargo build --release --workspace --bins`; ROSNODE_BIN_DIR overrides the folder.
Each test has a ROS_DOMAIN_ID of its own (BALANCEBOT_CYCLONE_DOMAIN_BASE, default 60, + a
counter), so tests never hear each other.
"""
import csv
import itertools
import math
import os
import time

import pytest

from conftest import REPO
from test_dds_cyclone import CYCLONE_CONFIG, RustNode, qos, rosnode_bin

TIMEOUT_S = 45.0  # discovery and start-up on a loaded 2-core machine
G = 9.81  # PlantConfig's default gravity_m_s2

_domains = itertools.count(int(os.environ.get("BALANCEBOT_CYCLONE_DOMAIN_BASE", "60")))


# --------------------------------------------------------------------------------------------
# fixtures and helpers


@pytest.fixture(scope="module")
def cdds(tmp_path_factory):
    """The Cyclone modules, with the loopback-only configuration in force."""
    for name in ("plant_sim", "controller", "disturbance"):
        if not rosnode_bin(name).exists():
            pytest.fail(f"{rosnode_bin(name)} not built: run `cargo build --release --workspace --bins`")
    config = tmp_path_factory.mktemp("cyclone-nodes") / "cyclone.xml"
    config.write_text(CYCLONE_CONFIG)
    os.environ["CYCLONEDDS_URI"] = config.as_uri()  # read when a domain is first created
    import cyclonedds.core
    import cyclonedds.domain
    import cyclonedds.pub
    import cyclonedds.sub
    import cyclonedds.topic
    from cyclonedds.util import duration

    class Namespace:
        pass

    ns = Namespace()
    ns.core, ns.domain_mod, ns.pub, ns.sub, ns.topic = (
        cyclonedds.core, cyclonedds.domain, cyclonedds.pub, cyclonedds.sub, cyclonedds.topic,
    )
    ns.duration = duration
    return ns


class Bus:
    """One test's DDS domain: Cyclone participants on it and the Rust nodes started on it."""

    def __init__(self, cdds, tmp_path):
        self.cdds = cdds
        self.domain = next(_domains)
        self.tmp_path = tmp_path
        self.participants = []
        self.nodes: list[RustNode] = []
        self.participant = self.new_participant()

    def new_participant(self):
        participant = self.cdds.domain_mod.DomainParticipant(self.domain)
        self.participants.append(participant)
        return participant

    def reader(self, name, cls, reliable=True, depth=100, transient_local=False, participant=None):
        participant = participant or self.participant
        topic = self.cdds.topic.Topic(participant, name, cls)
        return self.cdds.sub.DataReader(participant, topic, qos=qos(self.cdds, reliable, depth, transient_local))

    def writer(self, name, cls, reliable=True, depth=10, participant=None):
        participant = participant or self.participant
        topic = self.cdds.topic.Topic(participant, name, cls)
        return self.cdds.pub.DataWriter(participant, topic, qos=qos(self.cdds, reliable, depth))

    def start(self, binary, params: dict, *overrides: str) -> RustNode:
        """Starts `binary --ros-args --params-file FILE -p k:=v ...` on this domain."""
        params_file = self.tmp_path / f"{binary}-params.yaml"
        params_file.write_text(yaml_params(params))
        args = ["--ros-args", "--params-file", str(params_file)]
        for override in overrides:
            args += ["-p", override]
        node = RustNode(self.domain, binary, *args)
        self.nodes.append(node)
        return node

    def close(self):
        for node in self.nodes:
            node.stop()


def yaml_params(params: dict) -> str:
    """`{node: {key: value}}` as a ROS 2 parameter file (flow-style values are valid YAML)."""
    lines = []
    for node, values in params.items():
        lines += [f"{node}:", "  ros__parameters:"]
        for key, value in values.items():
            lines.append(f"    {key}: {yaml_value(value)}")
        if not values:
            lines[-1] += " {}"
    return "\n".join(lines) + "\n"


def yaml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {yaml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (int, float)):
        return repr(value)
    return f'"{value}"'


@pytest.fixture
def bus(cdds, tmp_path):
    b = Bus(cdds, tmp_path)
    yield b
    b.close()


def stamp_of(seconds: float):
    from dds_types import Time

    nanos = round(seconds * 1e9)
    return Time(sec=nanos // 1_000_000_000, nanosec=nanos % 1_000_000_000)


def key(stamp) -> tuple[int, int]:
    return (stamp.sec, stamp.nanosec)


def wait_for(predicate, timeout: float, step: float = 0.02):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    return predicate()


def wait_matched(entity, timeout: float = TIMEOUT_S) -> bool:
    """True once a writer has a matched reader (or a reader a matched writer)."""
    if hasattr(entity, "get_matched_subscriptions"):
        return bool(wait_for(lambda: entity.get_matched_subscriptions(), timeout, 0.05))
    return bool(wait_for(lambda: entity.get_matched_publications(), timeout, 0.05))


def take(reader, n: int) -> list:
    """Samples waiting on `reader`, without the invalid ones (a writer's disposal or exit)."""
    return [s for s in reader.take(N=n) if type(s).__name__ != "InvalidSample"]


def stderr_has(node: RustNode, text: str) -> bool:
    return any(text in line for line in list(node.stderr))


def stdout_lines(node: RustNode, timeout: float = 0.0) -> list[str]:
    lines = []
    while True:
        line = node.line(timeout)
        if line is None:
            return lines
        lines.append(line)


def read_csv(path) -> list[dict[str, float]]:
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def play_controller(bus, plant: RustNode, voltage_at, periods: int, imu_reader=None):
    """Cyclone as the lockstep controller: answers each new `state` stamp with
    `voltage_at(k)` stamped alike (a re-sent state gets the same answer again), until the state
    of row `periods` is answered or the plant exits. Returns (states by stamp key in arrival
    order, commands sent by stamp key, imus by stamp key)."""
    from dds_types import Header, StateEstimate, VoltageCommand

    states_reader = bus.reader("rt/state", StateEstimate, reliable=True, depth=100)
    commands = bus.writer("rt/voltage_command", VoltageCommand, reliable=True, depth=10)
    states, sent, imus = {}, {}, {}
    order = []
    deadline = time.monotonic() + TIMEOUT_S + 15
    while len(sent) <= periods and time.monotonic() < deadline and plant.proc.poll() is None:
        got_any = False
        for state in take(states_reader, 64):
            got_any = True
            k_stamp = key(state.header.stamp)
            if k_stamp not in sent:
                states[k_stamp] = state
                order.append(k_stamp)
                sent[k_stamp] = VoltageCommand(
                    header=Header(stamp=state.header.stamp, frame_id=""), voltage=voltage_at(len(order) - 1),
                )
            commands.write(sent[k_stamp])
        if imu_reader is not None:
            for imu in take(imu_reader, 64):
                imus.setdefault(key(imu.header.stamp), imu)
        if not got_any:
            time.sleep(0.0005)
    if imu_reader is not None:
        time.sleep(0.05)
        for imu in take(imu_reader, 64):
            imus.setdefault(key(imu.header.stamp), imu)
    return [states[k] for k in order], sent, imus


# --------------------------------------------------------------------------------------------
# 1. /imu from plant_sim


def test_cyclone_receives_plant_imu_and_state(bus):
    """plant_sim (lockstep, initial tilt 0.1 rad) → Cyclone: `rt/imu` (sensor_msgs Imu_,
    best-effort) matches the REP-103 pitch of the state with the same stamp, and the
    accelerometer is R(θ)ᵀ·(ẍ, 0, g) with ẍ the axle acceleration the states show."""
    from dds_types import Imu

    period_s, periods, tilt0 = 0.001, 30, 0.1
    imu_reader = bus.reader("rt/imu", Imu, reliable=False, depth=64)
    plant = bus.start(
        "plant_sim",
        {"plant_sim": {"initial_state": {"tilt_rad": tilt0}}},
        "run.time_mode:=lockstep", f"run.control_period_s:={period_s}", f"run.duration_s:={periods * period_s}",
    )
    states, _sent, imus = play_controller(bus, plant, lambda k: 0.0, periods, imu_reader)
    assert len(states) == periods + 1, f"{len(states)} states; plant stderr: {plant.stderr}"

    # The t_0 state is the initial condition, on the wire as StateEstimate_.
    first = states[0]
    assert key(first.header.stamp) == (0, 0) and first.header.frame_id == "base_link"
    assert (first.position, first.velocity, first.tilt, first.tilt_rate) == (0.0, 0.0, tilt0, 0.0)
    for k, state in enumerate(states):
        assert key(state.header.stamp) == key(stamp_of(k * period_s))

    # The IMU at t_0 is published once, best-effort, before discovery can have completed, so
    # it is usually lost; the later ones (one per period) must arrive.
    assert len(imus) >= periods // 2, f"only {len(imus)} IMU samples; plant stderr: {plant.stderr}"
    by_stamp = {key(s.header.stamp): (k, s) for k, s in enumerate(states)}
    earliest = min(imus)
    k0, _ = by_stamp[earliest]
    imu0 = imus[earliest]
    # The earliest IMU still shows (within a few ms of free fall) the 0.1 rad start.
    assert math.isclose(imu0.orientation.y, math.sin(tilt0 / 2), abs_tol=2e-3), (k0, imu0.orientation)
    assert math.isclose(imu0.orientation.w, math.cos(tilt0 / 2), abs_tol=2e-4)
    assert math.isclose(imu0.linear_acceleration.x, -G * math.sin(tilt0), abs_tol=0.6 * G), imu0.linear_acceleration
    assert math.isclose(imu0.linear_acceleration.z, G * math.cos(tilt0), abs_tol=0.1 * G)

    checked = 0
    for stamp_key, imu in imus.items():
        k, state = by_stamp[stamp_key]
        theta = state.tilt
        assert imu.header.frame_id == "imu_link"
        q = imu.orientation
        assert (q.x, q.z) == (0.0, 0.0)
        assert math.isclose(q.y, math.sin(theta / 2), abs_tol=1e-12)
        assert math.isclose(q.w, math.cos(theta / 2), abs_tol=1e-12)
        w = imu.angular_velocity
        assert (w.x, w.y, w.z) == (0.0, state.tilt_rate, 0.0)
        a = imu.linear_acceleration
        assert a.y == 0.0
        # Back into the world frame: R(θ)·a = (ẍ, 0, g).
        assert math.isclose(-a.x * math.sin(theta) + a.z * math.cos(theta), G, abs_tol=1e-9)
        x_ddot = a.x * math.cos(theta) + a.z * math.sin(theta)
        if k + 1 < len(states):
            # ẍ held over the period ≈ the velocity difference of the next state (0 V held).
            finite_difference = (states[k + 1].velocity - state.velocity) / period_s
            assert math.isclose(x_ddot, finite_difference, rel_tol=0.02, abs_tol=1e-3), (k, x_ddot, finite_difference)
            checked += 1
        for cov in (imu.orientation_covariance, imu.angular_velocity_covariance, imu.linear_acceleration_covariance):
            assert list(cov) == [-1.0] + [0.0] * 8
    assert checked >= periods // 3
    plant.proc.wait(timeout=15)
    assert plant.proc.returncode == 0, plant.stderr


# --------------------------------------------------------------------------------------------
# 2. Cyclone as the controller (VoltageCommand → plant_sim) and as the clock (→ disturbance)


def test_cyclone_controller_drives_lockstep_plant(bus):
    """Cyclone answers every `state` of a lockstep plant_sim with a VoltageCommand_ stamped
    alike: the plant runs all periods, its trajectory CSV has one row per period (t_k, the
    state Cyclone received at t_k, the voltage Cyclone sent for t_k)."""
    period_s, periods = 0.002, 100
    csv_path = bus.tmp_path / "trajectory.csv"

    def voltage_at(k):
        return 1.5 * math.sin(0.37 * k)

    plant = bus.start(
        "plant_sim",
        {"plant_sim": {"initial_state": {"tilt_rad": 0.05}, "run": {"trajectory_csv": str(csv_path)}}},
        "run.time_mode:=lockstep", f"run.control_period_s:={period_s}", f"run.duration_s:={periods * period_s}",
    )
    states, sent, _ = play_controller(bus, plant, voltage_at, periods)
    plant.proc.wait(timeout=20)
    assert plant.proc.returncode == 0, f"plant_sim failed: {plant.stderr}"
    out = stdout_lines(plant, timeout=0.5)
    assert "balancebot-ready plant_sim" in out, out
    summary = [line for line in out if line.startswith("plant_sim lockstep:")]
    assert summary and f"{periods} periods" in summary[0] and "stopped early" not in summary[0], out

    assert len(states) == periods + 1
    rows = read_csv(csv_path)
    assert len(rows) == periods + 1
    for k, (row, state) in enumerate(zip(rows, states)):
        assert math.isclose(row["t"], k * period_s, abs_tol=1e-12)
        # The CSV's shortest round-trip decimals give back the very doubles DDS carried.
        assert (row["x"], row["x_dot"], row["theta"], row["theta_dot"]) == (
            state.position, state.velocity, state.tilt, state.tilt_rate,
        ), k
        assert row["voltage"] == sent[key(state.header.stamp)].voltage == voltage_at(k), k
    # It moved: the commands were integrated.
    assert rows[-1]["x"] != 0.0 and rows[-1]["theta"] != rows[0]["theta"]


def test_cyclone_clock_drives_lockstep_disturbance(bus):
    """Cyclone publishes `rt/clock` (rosgraph_msgs Clock_); the lockstep disturbance node
    answers each tick with an AppliedDisturbance_ stamped with it: the paper impulse, 1.05 N
    body force for t in [1.0, 1.2) s, zero elsewhere."""
    from dds_types import AppliedDisturbance, Clock

    answers = bus.reader("rt/disturbance", AppliedDisturbance, reliable=True, depth=100)
    clock = bus.writer("rt/clock", Clock, reliable=True, depth=10)
    node = RustNode(
        bus.domain, "disturbance", "--ros-args", "--params-file", str(REPO / "config/scenarios/paper-impulse.yaml"),
        "-p", "run.time_mode:=lockstep",
    )
    bus.nodes.append(node)
    ticks = [0.0, 0.5, 0.999, 1.0, 1.001, 1.1, 1.199, 1.2, 1.5, 3.0]
    got = {}
    deadline = time.monotonic() + TIMEOUT_S
    for tick in ticks:
        want = key(stamp_of(tick))
        while want not in got and time.monotonic() < deadline and node.proc.poll() is None:
            clock.write(Clock(clock=stamp_of(tick)))  # re-sent: the first ones precede matching
            wait_for(lambda: [got.setdefault(key(a.header.stamp), a) for a in take(answers, 64)] and want in got, 0.3)
        assert want in got, f"no disturbance for tick {tick}; stderr: {node.stderr}"
    for tick in ticks:
        d = got[key(stamp_of(tick))]
        on = 1.0 <= tick < 1.2
        assert d.header.frame_id == "base_link"
        assert (d.profile, d.injection) == ("pulse", "body-force")
        assert d.value == d.body_force
        assert math.isclose(d.body_force, 1.05 if on else 0.0, abs_tol=1e-12), (tick, d)
        assert (d.pitch_torque, d.voltage, d.position_offset) == (0.0, 0.0, 0.0)
    assert node.proc.poll() is None, "the node must keep serving"


# --------------------------------------------------------------------------------------------
# 3. ros_discovery_info


def test_cyclone_finds_all_three_nodes_in_ros_discovery_info(bus):
    """The three nodes (realtime) each announce themselves in `ros_discovery_info`
    (rmw_dds_common ParticipantEntitiesInfo_), which is what `ros2 node list` reads."""
    from dds_types import ParticipantEntitiesInfo

    reader = bus.reader("ros_discovery_info", ParticipantEntitiesInfo, reliable=True, depth=100, transient_local=True)
    bus.start("plant_sim", {"plant_sim": {}}, "run.control_period_s:=0.01", "run.command_timeout_s:=0.1")
    bus.start("controller", {"controller": {}}, "control_period_s:=0.002", "run.status_period_s:=0.1")
    bus.start("disturbance", {"disturbance": {"profile": "none"}}, "run.publish_period_s:=0.05")
    wanted = {"plant_sim", "controller", "disturbance"}
    found: dict[str, object] = {}

    def collect():
        for info in take(reader, 64):
            for entry in info.node_entities_info_seq:
                if entry.node_namespace == "/" and entry.node_name in wanted:
                    found.setdefault(entry.node_name, (info, entry))
        return wanted <= found.keys()

    ok = wait_for(collect, TIMEOUT_S, 0.1)
    assert ok, f"found only {sorted(found)}; stderr: {[n.stderr for n in bus.nodes]}"
    gids = set()
    for name, (info, entry) in found.items():
        assert bytes(info.gid.data) != bytes(16), name
        assert entry.writer_gid_seq, f"{name} lists no writers"
        gids.add(bytes(info.gid.data))
    assert len(gids) == 3, "each node runs its own participant"
    for node in bus.nodes:
        assert node.proc.poll() is None, node.stderr


# --------------------------------------------------------------------------------------------
# 4. SetStrategy framed as rmw_cyclonedds frames it


def test_cyclone_framed_set_strategy_switches_the_controller(bus):
    """A rmw_cyclonedds-style client (request header {guid, seq} before the payload, on
    `rq/controller/set_strategyRequest`) switches a `run.service_framing: cyclone` controller:
    the reply on `rr/controller/set_strategyReply` echoes the header, and the strategy shows in
    `controller/status` (ControllerStatus_). An unknown strategy gets success=false. The
    controller also answers a Cyclone StateEstimate_ with a VoltageCommand_ of that stamp."""
    from dds_types import (
        ControllerStatus, Header, SetStrategyReplyCyclone, SetStrategyRequestCyclone, StateEstimate,
        VoltageCommand,
    )

    status = bus.reader("rt/controller/status", ControllerStatus, reliable=True, depth=50)
    replies = bus.reader("rr/controller/set_strategyReply", SetStrategyReplyCyclone, reliable=True, depth=10)
    requests = bus.writer("rq/controller/set_strategyRequest", SetStrategyRequestCyclone, reliable=True, depth=10)
    controller = bus.start(
        "controller", {"controller": {}},
        "run.service_framing:=cyclone", "control_period_s:=0.002", "run.status_period_s:=0.02",
        # a state comes every 10 ms below: fresh for 50 periods = 100 ms, so no stale holds
        "run.stale_state_periods:=50",
    )

    def latest_status(timeout=TIMEOUT_S, predicate=lambda s: True):
        box = []

        def poll():
            box.extend(s for s in take(status, 64) if predicate(s))
            return bool(box)

        wait_for(poll, timeout)
        return box[-1] if box else None

    first = latest_status()
    assert first is not None, f"no controller/status; stderr: {controller.stderr}"
    assert first.strategy == "lqr"  # the built-in preset's
    assert wait_matched(requests) and wait_matched(replies), "service endpoints did not match"

    guid = int.from_bytes(bytes.fromhex(str(requests.guid).replace("-", ""))[8:16], "little")
    sequence = itertools.count(1)

    def call(strategy: str):
        """One request; re-sent with a new sequence number if no reply comes (lost in discovery)."""
        sent = []
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            seq = next(sequence)
            sent.append(seq)
            requests.write(SetStrategyRequestCyclone(client_guid=guid, sequence_number=seq, strategy=strategy))
            reply = wait_for(lambda: next(
                (r for r in take(replies, 16) if r.client_guid == guid and r.sequence_number in sent), None), 3.0)
            if reply:
                return reply
        return None

    reply = call("smc")
    assert reply is not None, f"no SetStrategy reply; stderr: {controller.stderr}"
    assert reply.success, reply.message
    assert "smc" in reply.message
    switched = latest_status(10, lambda s: s.strategy == "smc")
    assert switched is not None, f"status never showed smc; stderr: {controller.stderr}"

    rejections_before = latest_status(5).rejected_inputs
    reply = call("warp-drive")
    assert reply is not None and reply.success is False, reply
    assert "unknown strategy" in reply.message and "warp-drive" in reply.message
    after = latest_status(5, lambda s: s.rejected_inputs > rejections_before)
    assert after is not None and after.strategy == "smc"
    assert "warp-drive" in after.last_rejection

    # StateEstimate in, VoltageCommand out (realtime: each state answered on arrival, with its stamp).
    states = bus.writer("rt/state", StateEstimate, reliable=True, depth=10)
    commands = bus.reader("rt/voltage_command", VoltageCommand, reliable=True, depth=100)
    sent = set()
    answers = []

    def answered():
        # a new stamp each time, as a sensor's: the controller answers each state once
        stamp = stamp_of(time.time())
        sent.add(key(stamp))
        states.write(StateEstimate(header=Header(stamp=stamp, frame_id="base_link"), tilt=0.05))
        answers.extend(c for c in take(commands, 100) if key(c.header.stamp) in sent)
        return answers

    assert wait_for(answered, 20, 0.01), f"no voltage_command for the Cyclone state; stderr: {controller.stderr}"
    t_end = time.monotonic() + 0.5
    while time.monotonic() < t_end:  # a new state every 10 ms, each answered on arrival
        answered()
        time.sleep(0.01)
    voltages = [c.voltage for c in answers]
    assert all(math.isfinite(v) for v in voltages)
    # B₄ > 0 in this project's convention (plant_sim/src/conventions.rs): a forward lean is
    # caught with a negative voltage (after the bumpless hand-over from 0 V).
    assert min(voltages) < 0.0, voltages[:20]
    active = latest_status(5, lambda s: s.active and s.strategy == "smc")
    assert active is not None


# --------------------------------------------------------------------------------------------
# 6. bad input from a foreign peer


def test_realtime_plant_survives_malformed_and_nan_commands(bus):
    """A realtime plant_sim gets VoltageCommands it cannot decode (a header-only struct and a
    different layout under the same topic and type name), then a NaN voltage: it logs each
    rejection on stderr, keeps publishing `state`, never integrates the NaN (applied voltage 0,
    state finite), and still applies a good command afterwards."""
    from dds_types import (
        Header, StateEstimate, Time, VoltageCommand, VoltageCommandHeaderOnly, VoltageCommandInt32,
    )

    csv_path = bus.tmp_path / "realtime.csv"
    states = bus.reader("rt/state", StateEstimate, reliable=True, depth=200)
    plant = bus.start(
        "plant_sim",
        {"plant_sim": {"initial_state": {"tilt_rad": 0.02}, "run": {"trajectory_csv": str(csv_path)}}},
        "run.control_period_s:=0.01", "run.command_timeout_s:=0.05",
    )

    def fresh_states(after, timeout=10.0):
        box = []
        wait_for(lambda: box.extend(s for s in take(states, 200) if key(s.header.stamp) > after) or len(box) >= 3, timeout)
        return box

    running = fresh_states((0, 0), TIMEOUT_S)
    assert running, f"plant publishes no state; stderr: {plant.stderr}"
    last = key(running[-1].header.stamp)

    # Two other participants: a topic can have one type per participant.
    short_writer = bus.writer("rt/voltage_command", VoltageCommandHeaderOnly, participant=bus.new_participant())
    int_writer = bus.writer("rt/voltage_command", VoltageCommandInt32, participant=bus.new_participant())
    good_writer = bus.writer("rt/voltage_command", VoltageCommand)
    for writer in (short_writer, int_writer, good_writer):
        assert wait_matched(writer), f"plant's voltage_command reader not matched; stderr: {plant.stderr}"
    now = Time(sec=int(time.time()), nanosec=0)
    for _ in range(3):
        short_writer.write(VoltageCommandHeaderOnly(header=Header(stamp=now, frame_id="")))
        int_writer.write(VoltageCommandInt32(header=Header(stamp=now, frame_id=""), code=12))
    # logged, and (the same kind of sample again and again) throttled to one line per 2 s
    assert wait_for(lambda: sum("does not decode" in line for line in list(plant.stderr)) >= 1, 10), plant.stderr
    after_bad = fresh_states(last)
    assert after_bad, f"plant stopped publishing after malformed input; stderr: {plant.stderr}"
    last = key(after_bad[-1].header.stamp)
    assert "balancebot-ready plant_sim" not in stdout_lines(plant), "an undecodable sample counted as a command"

    for _ in range(5):
        good_writer.write(VoltageCommand(header=Header(stamp=now, frame_id=""), voltage=math.nan))
        time.sleep(0.01)
    assert wait_for(lambda: stderr_has(plant, "non-finite input"), 10), plant.stderr
    after_nan = fresh_states(last)
    assert after_nan, f"plant stopped publishing after a NaN command; stderr: {plant.stderr}"
    for s in after_nan:
        assert all(math.isfinite(v) for v in (s.position, s.velocity, s.tilt, s.tilt_rate)), s

    # A good command still gets through (held 0.2 s, refreshed before the 50 ms watchdog).
    t_end = time.monotonic() + 0.2
    while time.monotonic() < t_end:
        good_writer.write(VoltageCommand(header=Header(stamp=now, frame_id=""), voltage=0.75))
        time.sleep(0.01)
    plant.stop()
    assert plant.proc.returncode == 0, plant.stderr
    rows = read_csv(csv_path)
    assert rows, "no trajectory written"
    for row in rows:
        assert all(math.isfinite(v) for v in row.values()), row
    voltages = {row["voltage"] for row in rows}
    assert 0.75 in voltages, "the good command after the bad ones was not applied"
    assert voltages <= {0.0, 0.75}, voltages

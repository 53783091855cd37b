"""balancebot's node binaries against real ROS 2 Jazzy: rclpy 7.1.6 on rmw_fastrtps_cpp (Fast DDS
2.14, Jazzy's default RMW) from the PyPI wheels, with balancebot_msgs built by the real rosidl
pipeline (tests/jazzy/build_msgs.sh). All on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST),
one ROS_DOMAIN_ID per test (from BALANCEBOT_JAZZY_DOMAIN_BASE, default 1 or 14), one rclpy process (RMW
context) per peer: jazzy_peer.py does the rclpy part, this file computes what to expect
independently (the topic contract in msgs/src/topics.rs, the config files,
`balancebot sim`) and compares. Every peer run also fails on any warning or error that rclpy,
rcl, rmw_fastrtps or Fast DDS printed (jazzy_harness.Peer.check_output).

Known gaps against Jazzy are marked xfail(strict=True), with the reason: they fail today, and
the suite fails once they are fixed until the marker goes.
"""
import csv
import json
import math
import pathlib
import re
import subprocess
import sys

import pytest
import yaml

from conftest import REPO
import jazzy_harness as jh
from jazzy_harness import Bus

TOPICS_RS = REPO / "msgs" / "src" / "topics.rs"
PERIOD_S = 0.001


@pytest.fixture(scope="module", autouse=True)
def jazzy():
    jh.require_jazzy()


@pytest.fixture
def bus(tmp_path):
    b = Bus(tmp_path)
    yield b
    b.close()


# ----------------------------------------------------------------------------------------------
# what to expect, from the sources rather than from the nodes


# QoS class of msgs/src/topics.rs → the rosnode::qos profiles it stands for (publisher first)
QOS_CLASS_PROFILES = {
    "Reliable": ["reliable"], "SensorData": ["sensor_data"], "Status": ["status"],
    "Disturbance": ["disturbance"], "Clock": ["clock_publisher", "clock_subscription"],
}


def topic_table():
    """(topics, services) of the contract in msgs/src/topics.rs: absolute name → (type, [qos
    profile names]). Types come from its table, QoS classes from its `TOPICS` array (the code
    the nodes use), names through its `pub const` definitions."""
    text = TOPICS_RS.read_text()
    consts = dict(re.findall(r'pub const ([A-Z_]+): &str = "([^"]+)";', text))
    qos_of = {consts[name]: QOS_CLASS_PROFILES[cls] for name, cls in
              re.findall(r"name: ([A-Z_]+),\s*type_name: [^,]+,\s*qos: QosClass::(\w+)", text)}
    assert qos_of, "no Topic entries found in " + str(TOPICS_RS)
    topics, services = {}, {}
    for line in text.splitlines():
        if not line.startswith("//! |") or line.startswith("//! |---"):
            continue
        cells = [c.strip() for c in line[len("//! |"):].rstrip("|").split("|")]
        names = re.findall(r"`([^`]+)`", cells[0])
        types = re.findall(r"`([^`]+)`", cells[1])
        if not names or not types:
            continue  # the header row
        if cells[0].startswith("service"):
            for name in names:
                services["/" + name] = (types[0], [])
        else:
            for name in names:
                topics["/" + name] = (types[0], qos_of[name])
    assert set(qos_of) == {t[1:] for t in topics}, (sorted(qos_of), sorted(topics))
    return topics, services


TOPICS, SERVICES = topic_table()

# Who publishes and subscribes what (the table's last column and each node's --help).
ROLES = {
    "plant_sim": {"publishers": ["/state", "/imu", "/joint_states", "/clock"],
                  "subscriptions": ["/voltage_command", "/disturbance"], "services": []},
    "controller": {"publishers": ["/voltage_command", "/controller/status"],
                   "subscriptions": ["/state", "/disturbance"], "services": ["/controller/set_strategy"]},
    "disturbance": {"publishers": ["/disturbance"], "subscriptions": ["/clock"],
                    "services": ["/disturbance/trigger"]},
    "recorder": {"publishers": [], "subscriptions": sorted(TOPICS), "services": []},
    "hw_bridge": {"publishers": ["/state", "/imu", "/joint_states", "/hw_bridge/status"],
                  "subscriptions": ["/voltage_command", "/disturbance"],
                  "services": ["/hw_bridge/arm", "/hw_bridge/disarm"]},
}
# ros2-client gives every node these publishers, and the nodes with a spinner (controller,
# disturbance) rcl's six parameter services under ~/.
EVERY_NODE_PUBLISHES = {"/rosout": "rcl_interfaces/msg/Log", "/parameter_events": "rcl_interfaces/msg/ParameterEvent"}
PARAMETER_SERVICES = {
    "describe_parameters": "rcl_interfaces/srv/DescribeParameters",
    "get_parameter_types": "rcl_interfaces/srv/GetParameterTypes",
    "get_parameters": "rcl_interfaces/srv/GetParameters",
    "list_parameters": "rcl_interfaces/srv/ListParameters",
    "set_parameters": "rcl_interfaces/srv/SetParameters",
    "set_parameters_atomically": "rcl_interfaces/srv/SetParametersAtomically",
}
NODES_WITH_PARAMETER_SERVICES = {"controller", "disturbance"}

# qos.rs: what each profile promises on the wire.
QOS_PROFILES = {
    "sensor_data": ("BEST_EFFORT", "VOLATILE"), "reliable": ("RELIABLE", "VOLATILE"),
    "status": ("RELIABLE", "VOLATILE"), "disturbance": ("RELIABLE", "VOLATILE"),
    "clock_publisher": ("RELIABLE", "VOLATILE"), "clock_subscription": ("BEST_EFFORT", "VOLATILE"),
}


def expected_endpoints(role, namespace="/", remaps=None):
    """A node's publishers, subscriptions and services as rcl shows them: relative names under
    the node's namespace, then `-r from:=to` remaps."""
    remaps = remaps or {}

    def resolve(name):
        relative = name.lstrip("/")
        relative = remaps.get(relative, relative)
        return (namespace.rstrip("/") + "/" + relative) if namespace != "/" else "/" + relative

    kinds = ROLES[role]
    out = {
        "publishers": {resolve(t): [TOPICS[t][0]] for t in kinds["publishers"]},
        "subscriptions": {resolve(t): [TOPICS[t][0]] for t in kinds["subscriptions"]},
        "services": {resolve(s): [SERVICES[s][0]] for s in kinds["services"]},
        "clients": {},
    }
    out["publishers"].update({t: [ty] for t, ty in EVERY_NODE_PUBLISHES.items()})
    return out


def flatten(section, prefix=""):
    out = {}
    for key, value in section.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def config(path):
    return yaml.safe_load((REPO / "config" / path).read_text())


def read_csv(path):
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def ns_of(seconds: float) -> int:
    return round(seconds * 1e9)


def stamp(message) -> int:
    s = message["header"]["stamp"]
    return s["sec"] * 1_000_000_000 + s["nanosec"]


def generated_hash(type_name: str) -> str:
    """The RIHS01 hash the rosidl pipeline wrote for `pkg/msg/Type` (balancebot_msgs from our
    build, the others from the Jazzy wheels)."""
    package, kind, name = type_name.split("/")
    if package == "balancebot_msgs":
        share = jh.msgs_package() / "share"
    else:
        share = pathlib.Path(sys.prefix) / "share"
    description = json.loads((share / package / kind / f"{name}.json").read_text())
    return next(h["hash_string"] for h in description["type_hashes"] if h["type_name"] == type_name)


def balancebot_sim(tmp_path, name, *args):
    """`balancebot sim ARGS --output-csv FILE`: the in-process runner's trajectory rows."""
    out = tmp_path / f"{name}.csv"
    subprocess.run([str(jh.bin_dir() / "balancebot"), "sim", *map(str, args), "--output-csv", str(out)],
                   cwd=REPO, check=True, capture_output=True, text=True)
    return read_csv(out)


# ----------------------------------------------------------------------------------------------
# 1. the interface package, built by colcon + ament_cmake + rosidl


def test_interface_package_sourced_as_the_readme_says_gives_every_type(tmp_path):
    """`source target/ros2_msgs/install/setup.bash` (README) makes every message and the
    service of msgs/balancebot_msgs importable in the venv's Python, with working C type support
    (a publisher per message, a client for the service)."""
    setup = jh.msgs_prefix() / "setup.bash"
    assert setup.exists(), f"{setup} missing: tests/jazzy/build_msgs.sh builds it"
    messages = sorted(p.stem for p in (REPO / "msgs/balancebot_msgs/msg").glob("*.msg"))
    services = sorted(p.stem for p in (REPO / "msgs/balancebot_msgs/srv").glob("*.srv"))
    program = (
        "import json, rclpy, balancebot_msgs.msg as m, balancebot_msgs.srv as s\n"
        "rclpy.init(); n = rclpy.create_node('typesupport_probe')\n"
        f"for t in {messages!r}: n.create_publisher(getattr(m, t), 'probe_' + t.lower(), 1)\n"
        f"for t in {services!r}: n.create_client(getattr(s, t), 'probe_' + t.lower())\n"
        f"print(json.dumps({{t: getattr(m, t).get_fields_and_field_types() for t in {messages!r}}}))\n"
        "n.destroy_node(); rclpy.shutdown()\n"
    )
    env = {k: v for k, v in jh.dds_env(jh.next_domain()).items() if k not in ("PYTHONPATH", "LD_LIBRARY_PATH", "_ROS_WHEELS_BOOTSTRAP_COMPLETE")}
    env["ROS_LOG_DIR"] = str(tmp_path)
    proc = subprocess.run(["bash", "-c", f'source "{setup}" && exec "$0" -c "$1"', sys.executable, program],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert not jh.complaints(proc.stderr.splitlines()), proc.stderr
    fields = json.loads(proc.stdout.splitlines()[-1])
    assert sorted(fields) == messages
    # the generated layout is the one of our .msg files (field names and types, in order)
    for name, generated in fields.items():
        declared = [line.split("#")[0].split() for line in (REPO / f"msgs/balancebot_msgs/msg/{name}.msg").read_text().splitlines()]
        declared = [parts for parts in declared if parts]
        assert list(generated) == [parts[1] for parts in declared], name


def test_generated_type_hashes_equal_the_ones_balancebot_writes_into_bags(tmp_path):
    """The RIHS01 hashes rosidl generated for our messages equal the `type_description_hash`es
    balancebot's own (Rust) writer puts into a bag's metadata.yaml: two independent computations."""
    bag = tmp_path / "bag"
    subprocess.run([str(jh.bin_dir() / "balancebot"), "sim", "-p", "balancebot.duration_s:=0.01", "--bag", str(bag)],
                   cwd=REPO, check=True, capture_output=True, text=True)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    checked = 0
    for entry in info["topics_with_message_count"]:
        topic = entry["topic_metadata"]
        assert topic["type_description_hash"] == generated_hash(topic["type"]), topic["name"]
        checked += 1
    assert checked >= 3


# ----------------------------------------------------------------------------------------------
# 2a. the graph


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    """All five nodes: plant_sim (lockstep, waiting for a controller that is elsewhere),
    disturbance (lockstep), recorder, hw_bridge renamed by -r __node:=bridge1 (on the emulated
    robot), and the controller under -r __ns:=/robot1 with -r state:=estimate."""
    tmp_path = tmp_path_factory.mktemp("jazzy-graph")
    bus = Bus(tmp_path)
    try:
        link = tmp_path / "tty"
        bus.start("mcu_emulator", "--link", link).wait_for_line("mcu_emulator-ready", 20)
        bus.start("plant_sim", "--ros-args", "-p", "run.time_mode:=lockstep", "-p", "run.duration_s:=60.0",
                  "-p", "run.startup_timeout_s:=120.0")
        bus.start("disturbance", "--ros-args", "-p", "run.time_mode:=lockstep")
        bus.start("recorder", "--ros-args", "-p", f"run.bag_path:={tmp_path / 'bag'}")
        bus.start("hw_bridge", "--ros-args", "--params-file", "config/hw_bridge.yaml", "-p", f"port:={link}",
                  "-r", "__node:=bridge1")
        bus.start("controller", "--ros-args", "-p", "run.time_mode:=lockstep", "-r", "__ns:=/robot1",
                  "-r", "state:=estimate")
        nodes = [["plant_sim", "/"], ["disturbance", "/"], ["recorder", "/"], ["bridge1", "/"], ["controller", "/robot1"]]
        return bus.run("graph", {"nodes": nodes, "minimum_endpoints": [[n, 4] for n in nodes], "settle_s": 1.5})
    finally:
        bus.close()


def test_graph_shows_every_node_with_the_topic_tables_endpoints(graph):
    assert sorted(map(tuple, graph["nodes"])) == sorted(
        [("plant_sim", "/"), ("disturbance", "/"), ("recorder", "/"), ("bridge1", "/"), ("controller", "/robot1"),
         ("graph_probe", "/")])
    expected = {
        "/plant_sim": expected_endpoints("plant_sim"),
        "/disturbance": expected_endpoints("disturbance"),
        "/recorder": expected_endpoints("recorder"),
        "/bridge1": expected_endpoints("hw_bridge"),
        "/robot1/controller": expected_endpoints("controller", "/robot1", {"state": "estimate"}),
    }
    for fqn, node_name in (("/disturbance", "disturbance"), ("/robot1/controller", "controller")):
        expected[fqn]["services"].update({f"{fqn}/{s}": [t] for s, t in PARAMETER_SERVICES.items()})
    for fqn, want in expected.items():
        got = {kind: dict((name, types) for name, types in graph["per_node"][fqn][kind]) for kind in want}
        for kind in want:
            assert got[kind] == want[kind], f"{fqn} {kind}: rclpy sees {got[kind]}, the table says {want[kind]}"


def test_graph_topic_types_and_qos_are_the_tables(graph):
    """Every endpoint of our nodes on a topic of the table has the table's type and the QoS its
    profile promises (qos.rs), as rclpy's get_*_info_by_topic reports them."""
    known_nodes = {"plant_sim", "disturbance", "recorder", "bridge1", "controller"}
    checked = 0
    for topic, (type_name, profiles) in TOPICS.items():
        for endpoint in graph["endpoints"].get(topic, []):
            if endpoint["node"] not in known_nodes:
                continue
            assert endpoint["type"] == type_name, (topic, endpoint)
            if topic == "/clock":
                # publisher profile first, subscription profile second (the table's order)
                profile = profiles[0] if endpoint["kind"] == "publisher" else profiles[1]
                if endpoint["node"] == "disturbance":
                    # known deviation (disturbance_node/src/main.rs): the lockstep disturbance
                    # node reads the clock reliable, so that no tick of plant_sim goes
                    # unanswered; a best-effort clock (rclcpp's ClockQoS, `ros2 bag play
                    # --clock`) does not reach it
                    profile = "reliable"
            else:
                profile = profiles[0]
            assert (endpoint["reliability"], endpoint["durability"]) == QOS_PROFILES[profile], (topic, endpoint)
            checked += 1
    assert checked >= 20, graph["endpoints"]
    for topic in ("/rosout", "/parameter_events"):  # rcl's: reliable; /rosout transient local
        for endpoint in graph["endpoints"][topic]:
            if endpoint["node"] in known_nodes:
                assert endpoint["reliability"] == "RELIABLE", endpoint
                assert endpoint["type"] == EVERY_NODE_PUBLISHES[topic]
                if topic == "/rosout":
                    assert endpoint["durability"] == "TRANSIENT_LOCAL", endpoint


@pytest.mark.xfail(strict=True, reason=(
    "ros2-client 0.12.1's Node::spinner() creates a /clock reader of type builtin_interfaces/msg/Time on "
    "the participant (not in any node's ros_discovery_info), so `ros2 topic list -t` shows /clock with two "
    "types and a node-less subscription; needs an upstream change (a Clock-typed, optional sim-time reader)"))
def test_graph_clock_has_only_the_tables_type_and_every_endpoint_a_node(graph):
    types = dict((t, ty) for t, ty in graph["topics"])
    assert types["/clock"] == [TOPICS["/clock"][0]]
    orphans = [(t, e["type"]) for t, eps in graph["endpoints"].items() for e in eps if e["node"] == "_NODE_NAME_UNKNOWN_"]
    assert not orphans


@pytest.mark.xfail(strict=True, reason=(
    "RustDDS 0.15.1 sends no USER_DATA in its SEDP endpoint announcements (DiscoveredWriterData/"
    "DiscoveredReaderData::to_pl_cdr_bytes skip user_data, local endpoints are built with an empty one), so "
    "Jazzy sees no `typehash=RIHS01_…;` and reports an INVALID (zero) type hash for every endpoint of our nodes"))
def test_every_endpoint_of_our_nodes_announces_its_rihs01_type_hash(graph):
    wrong = []
    for topic, endpoints in graph["endpoints"].items():
        for e in endpoints:
            if e["node"] in {"graph_probe"}:
                continue
            want = generated_hash(e["type"])
            got = f"RIHS01_{e['type_hash']}" if e["type_hash_version"] == 1 else "INVALID"
            if got != want:
                wrong.append(f"{e['node']} {e['kind']} {topic}: {got} (want {want})")
    assert not wrong, "\n".join(wrong)


# ----------------------------------------------------------------------------------------------
# 2b. an rclpy LQR controller closes the lockstep loop with plant_sim and the disturbance node


LOCKSTEP_DURATION_S = 2.0
INITIAL_TILT = 0.05


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("jazzy-lockstep")
    lqr = config("presets/paper.yaml")["controller"]["ros__parameters"]
    assert lqr["lqr"]["mode"] == "gain"
    reference = balancebot_sim(
        tmp_path, "reference", "--controller", "lqr", "--plant", "paper-linear", "--scenario", "paper-impulse",
        "-p", f"balancebot.duration_s:={LOCKSTEP_DURATION_S}", "-p", f"plant_sim.initial_state.tilt_rad:={INITIAL_TILT}")
    plant_csv = tmp_path / "plant.csv"
    bus = Bus(tmp_path)
    try:
        peer = bus.peer("lqr_controller", {"gain": lqr["lqr"]["gain"], "voltage_limit_v": lqr["voltage_limit_v"]})
        peer.wait_ready()
        run = [f"run.time_mode:=lockstep", f"run.control_period_s:={PERIOD_S}", f"run.duration_s:={LOCKSTEP_DURATION_S}"]
        disturbance = bus.start("disturbance", "--ros-args", "--params-file", "config/scenarios/paper-impulse.yaml",
                                *[a for p in run for a in ("-p", p)])
        peer.wait_ready(stage="matched")  # rclpy hears /disturbance before the clock starts
        plant = bus.start(
            "plant_sim", "--ros-args", "--params-file", "config/robot.yaml", "--params-file", "config/presets/paper.yaml",
            "--params-file", "config/scenarios/paper-impulse.yaml", "-p", f"initial_state.tilt_rad:={INITIAL_TILT}",
            *[a for p in run for a in ("-p", p)], "-p", "run.wait_for_disturbance:=true",
            "-p", "run.startup_timeout_s:=120.0",  # discovery of the rclpy peer on a loaded machine
            "-p", f"run.trajectory_csv:={plant_csv}")
        assert plant.wait(timeout=240) == 0, plant.describe()
        peer.request_stop()
        observed = bus.run_peer(peer)
        assert disturbance.proc.poll() is None, disturbance.describe()
    finally:
        bus.close()
    return {"reference": reference, "plant_csv": read_csv(plant_csv), **observed}


def test_rclpy_lqr_controller_reproduces_balancebot_sim(lockstep_run):
    """The states rclpy received (StateEstimate decoded with the generated type) are the
    in-process runner's trajectory with the same gain, to 1e-9 rad; plant_sim applied exactly
    the voltages rclpy sent."""
    reference, states = lockstep_run["reference"], lockstep_run["states"]
    periods = round(LOCKSTEP_DURATION_S / PERIOD_S)
    assert len(states) == periods + 1 == len(reference)
    worst = 0.0
    for k, (state, row) in enumerate(zip(states, reference)):
        assert stamp(state) == ns_of(k * PERIOD_S) and state["header"]["frame_id"] == "base_link", state["header"]
        for field, column in (("tilt", "theta"), ("tilt_rate", "theta_dot"), ("position", "x"), ("velocity", "x_dot")):
            assert abs(state[field] - row[column]) <= 1e-9, (k, field, state[field], row[column])
        worst = max(worst, abs(state["tilt"] - row["theta"]))
    # the impulse moved it: the comparison is not of two resting robots
    assert max(abs(r["theta"]) for r in reference[1100:1300]) > 1e-3
    commands = lockstep_run["commands"]
    for row in lockstep_run["plant_csv"]:
        sent = commands[str(ns_of(row["t"]))]
        assert row["voltage"] == sent["voltage"], row
    for row, state in zip(reference, states):
        assert abs(commands[str(stamp(state))]["voltage"] - row["voltage"]) <= 1e-9


def test_lockstep_clock_is_each_period_in_order(lockstep_run):
    """/clock (rosgraph_msgs/Clock, reliable) carries every t_k, never going back."""
    clock = lockstep_run["clock"]
    grid = [ns_of(k * PERIOD_S) for k in range(round(LOCKSTEP_DURATION_S / PERIOD_S) + 1)]
    assert set(grid) <= set(clock), sorted(set(grid) - set(clock))[:10]
    assert set(clock) <= set(grid)
    assert all(a <= b for a, b in zip(clock, clock[1:]))


def test_disturbance_node_publishes_the_paper_impulse_per_tick(lockstep_run):
    """/disturbance (AppliedDisturbance) for every t_k: the scenario's 1.05 N body force for
    t in [1.0, 1.2) s (config/scenarios/paper-impulse.yaml), zero elsewhere."""
    scenario = config("scenarios/paper-impulse.yaml")["disturbance"]["ros__parameters"]
    start, end, amplitude = scenario["start_s"], scenario["start_s"] + scenario["duration_s"], scenario["amplitude"]
    seen = {}
    for d in lockstep_run["disturbance"]:
        seen.setdefault(stamp(d), d)
    grid = [ns_of(k * PERIOD_S) for k in range(round(LOCKSTEP_DURATION_S / PERIOD_S) + 1)]
    assert set(grid) <= set(seen)
    for t_ns in grid:
        d = seen[t_ns]
        on = ns_of(start) <= t_ns < ns_of(end)
        assert (d["profile"], d["injection"], d["header"]["frame_id"]) == (scenario["profile"], scenario["injection"], "base_link")
        assert math.isclose(d["body_force"], amplitude if on else 0.0, abs_tol=1e-12), (t_ns, d)
        assert d["value"] == d["body_force"]
        assert (d["pitch_torque"], d["voltage"], d["position_offset"]) == (0.0, 0.0, 0.0)


def test_imu_and_joint_states_follow_the_state(lockstep_run):
    """/imu (sensor_msgs/Imu, best-effort) is the REP-103 pitch of the state with its stamp and
    R(θ)·a = (ẍ, 0, g); /joint_states turns both wheels by x/r (r from config/robot.yaml)."""
    robot = config("robot.yaml")["plant_sim"]["ros__parameters"]
    g, r = robot["robot"]["gravity_m_s2"], robot["robot"]["wheel_radius_m"]
    states = {stamp(s): s for s in lockstep_run["states"]}
    periods = round(LOCKSTEP_DURATION_S / PERIOD_S)
    imus, joints = lockstep_run["imu"], lockstep_run["joint_states"]
    assert len(imus) >= periods // 2 and len(joints) >= periods // 2, (len(imus), len(joints))
    for imu in imus:
        s = states[stamp(imu)]
        q, w, a = imu["orientation"], imu["angular_velocity"], imu["linear_acceleration"]
        assert imu["header"]["frame_id"] == "imu_link"
        assert (q["x"], q["z"]) == (0.0, 0.0)
        assert math.isclose(q["y"], math.sin(s["tilt"] / 2), abs_tol=1e-12)
        assert math.isclose(q["w"], math.cos(s["tilt"] / 2), abs_tol=1e-12)
        assert (w["x"], w["y"], w["z"]) == (0.0, s["tilt_rate"], 0.0)
        assert a["y"] == 0.0
        assert math.isclose(-a["x"] * math.sin(s["tilt"]) + a["z"] * math.cos(s["tilt"]), g, abs_tol=1e-9)
        for cov in ("orientation_covariance", "angular_velocity_covariance", "linear_acceleration_covariance"):
            assert imu[cov] == [-1.0] + [0.0] * 8
    for joint in joints:
        s = states[stamp(joint)]
        assert joint["name"] == ["left_wheel_joint", "right_wheel_joint"]
        assert joint["position"] == [s["position"] / r] * 2 and joint["velocity"] == [s["velocity"] / r] * 2
        assert joint["effort"] == []


def test_use_sim_time_node_follows_our_clock(lockstep_run):
    """An rclpy node with use_sim_time:=true: its clock only ever reads a /clock value, ends at
    the run's last period, and a 0.1 s timer on it fired once per 0.1 s of sim time (the run took
    far longer than that in wall time on the first try, far shorter later: sim time decides)."""
    clock = set(lockstep_run["clock"]) | {0}
    assert lockstep_run["follower_use_sim_time"] is True
    readings = [now for _stamp, now in lockstep_run["follower_now_at_state"]]
    assert all(now in clock for now in readings), [n for n in readings if n not in clock][:5]
    assert all(a <= b for a, b in zip(readings, readings[1:]))
    assert readings[-1] > ns_of(LOCKSTEP_DURATION_S / 2)
    assert lockstep_run["follower_now_at_end"] == ns_of(LOCKSTEP_DURATION_S)
    ticks = lockstep_run["timer_ticks"]
    expected = round(LOCKSTEP_DURATION_S / 0.1)
    assert expected - 2 <= len(ticks) <= expected, ticks
    for i, tick in enumerate(ticks):
        assert tick in clock and tick >= ns_of((i + 1) * 0.1) - 1, (i, tick)


# ----------------------------------------------------------------------------------------------
# 2c. our controller answers an rclpy plant; parameters; services


def test_controller_answers_rclpy_states_as_balancebot_sim(bus, tmp_path):
    """rclpy plays the in-process run's states to a lockstep controller (paper preset, LQR by
    gain): each /voltage_command carries the state's stamp and the in-process voltage, and
    /controller/status reports it."""
    reference = balancebot_sim(tmp_path, "reference", "--controller", "lqr", "--plant", "paper-linear",
                               "--scenario", "quiet", "-p", "balancebot.duration_s:=0.3",
                               "-p", f"plant_sim.initial_state.tilt_rad:={INITIAL_TILT}")
    bus.start("controller", "--ros-args", "--params-file", "config/presets/paper.yaml",
              "-p", "run.time_mode:=lockstep", "-p", "run.status_period_s:=0.01")
    observed = bus.run("play_states", {"rows": reference})
    commands = observed["commands"]
    for row in reference:
        command = commands[str(ns_of(row["t"]))]
        assert command["voltage"] == pytest.approx(row["voltage"], abs=1e-12), row
        assert command["saturated"] is False
    statuses = observed["status"]
    assert len(statuses) >= 20
    for s in statuses:
        assert s["strategy"] == "lqr" and s["active"] is True and s["cutoff_reason"] == ""
        assert s["voltage"] == commands[str(stamp(s))]["voltage"]
        assert s["saturated"] is False and math.isnan(s["sliding_surface"]) and s["fuzzy_activations"] == []
        assert s["rejected_inputs"] == 0 and s["last_rejection"] == ""
        assert s["compute_time"] >= 0.0 and s["loop_period"] >= 0.0


PARAMETER_TYPES = {bool: 1, int: 2, float: 3, str: 4}  # rcl_interfaces/ParameterType


def parameter_type(value) -> int:
    if isinstance(value, list):
        return {bool: 6, int: 7, float: 8, str: 9}[type(value[0])] if value else 0
    return PARAMETER_TYPES[type(value)]


def test_parameters_as_ros2_param_does_them(bus):
    """rcl's AsyncParameterClient (`ros2 param list/get/describe/set`) on the controller: the
    declared parameters are the built-in preset's, a set of `strategy` switches bumplessly and the
    status confirms it, a wrong type, an unknown strategy or an undeclared name is refused with a
    reason and changes nothing, set_parameters_atomically is all or nothing; the refusal is
    logged to /rosout as a warning and the accepted sets show on /parameter_events."""
    preset = flatten(config("presets/nonlinear-12v.yaml")["controller"]["ros__parameters"])
    bus.start("controller", "--ros-args", "-p", "run.time_mode:=lockstep", "-p", "run.status_period_s:=0.002")
    names = ["strategy", "voltage_limit_v", "control_period_s", "lqr.q_diagonal"]
    out = bus.run("parameters", {"target": "/controller", "names": names, "tilt": 0.05,
                                 "steps_before": 20, "steps_after": 20})

    declared = set(out["list"])
    assert set(preset) <= declared, sorted(set(preset) - declared)
    assert declared - set(preset) <= {"use_sim_time"} | {n for n in declared if n.startswith("run.")}, declared
    for name, (ptype, value) in zip(names, out["get"]):
        assert ptype == parameter_type(preset[name]) and value == preset[name], name
    for name, descriptor, ptype in zip(names, out["describe"], out["types"]):
        assert descriptor["name"] == name and descriptor["type"] == parameter_type(preset[name]) == ptype, descriptor

    sets = {s["label"]: s for s in out["sets"]}
    good = sets["strategy smc"]
    assert good["results"][0]["successful"] is True, good
    assert good["after"][0] == [4, "smc"] and good["status"]["strategy"] == "smc"
    for label, words in (("strategy integer", []), ("strategy unknown", ["warp-drive"]), ("undeclared", []),
                         ("control period", ["control_period_s"]),
                         ("voltage negative", ["set_parameters: parameter 'controller.voltage_limit_v'"]),
                         ("voltage nan", ["set_parameters: parameter 'controller.voltage_limit_v'"])):
        refused = sets[label]
        assert refused["results"][0]["successful"] is False and refused["results"][0]["reason"], refused
        assert all(w in refused["results"][0]["reason"] for w in words), refused
        assert refused["after"] == [[4, "smc"], [3, preset["voltage_limit_v"]]], refused
        assert refused["status"]["strategy"] == "smc"
    assert "warp-drive" in sets["strategy unknown"]["status"]["last_rejection"]
    atomic = sets["atomically good"]
    assert atomic["results"][0]["successful"] is True and atomic["after"] == [[4, "pd"], [3, 11.0]], atomic
    assert atomic["status"]["strategy"] == "pd"
    atomic_bad = sets["atomically bad"]
    assert atomic_bad["results"][0]["successful"] is False and atomic_bad["results"][0]["reason"], atomic_bad
    assert atomic_bad["after"] == [[4, "pd"], [3, 11.0]] and atomic_bad["status"]["strategy"] == "pd"

    # bumpless: the constant state gives the LQR a constant command; across the switch the
    # command moves in small steps only (SMC alone would start elsewhere), and then away
    commands = out["commands"]
    lqr = [v for label, _k, v in commands if label == "lqr"]
    across = lqr[-1:] + [v for label, _k, v in commands if label in ("strategy smc", "smc")]
    assert max(lqr) - min(lqr) <= 1e-12
    steps = [abs(b - a) for a, b in zip(across, across[1:])]
    assert max(steps) <= 0.05 * abs(lqr[-1]), (lqr[-1], across[:8])
    assert abs(across[-1] - across[0]) >= 3 * max(steps), ("the switch changed nothing", across)

    # /rosout: rcl_interfaces/Log from node `controller`, severity by level (WARN = 30, INFO = 20)
    rosout = [m for m in out["rosout"] if m["name"] == "controller"]
    assert any(m["level"] == 30 and "warp-drive" in m["msg"] for m in rosout), rosout
    assert any(m["level"] == 20 and "lockstep mode" in m["msg"] for m in rosout) or any(
        m["level"] == 20 and "strategy" in m["msg"] for m in rosout), rosout
    assert all(m["level"] in (10, 20, 30, 40, 50) for m in rosout)
    # /parameter_events from /controller: the accepted sets, none of the refused values
    changed = [(p["name"], p["value"]["string_value"]) for e in out["parameter_events"] if e["node"] == "/controller"
               for p in e["changed_parameters"] if p["name"] == "strategy"]
    assert ("strategy", "smc") in changed and ("strategy", "pd") in changed and ("strategy", "warp-drive") not in changed


def test_set_strategy_and_trigger_services_from_rclpy(bus):
    """controller/set_strategy with the generated balancebot_msgs/srv/SetStrategy, and
    disturbance/trigger (std_srvs/Trigger), which plays the profile again from the call."""
    bus.start("controller", "--ros-args", "-p", "run.time_mode:=lockstep", "-p", "run.status_period_s:=0.002")
    start_s, duration_s, amplitude = 0.3, 0.2, 1.05
    bus.start("disturbance", "--ros-args", "-p", "profile:=pulse", "-p", f"amplitude:={amplitude}",
              "-p", f"start_s:={start_s}", "-p", f"duration_s:={duration_s}", "-p", "run.publish_period_s:=0.005")
    out = bus.run("services", {"strategies": ["flc", "lqr", "warp-drive"], "pulse_end_s": start_s + duration_s + 0.2})
    flc, lqr, unknown = out["set_strategy"]
    assert flc["response"]["success"] is True and "flc" in flc["response"]["message"], flc
    assert flc["status"]["strategy"] == "flc" and len(flc["status"]["fuzzy_activations"]) > 0
    assert lqr["response"]["success"] is True and lqr["status"]["strategy"] == "lqr"
    assert unknown["response"]["success"] is False and "unknown strategy" in unknown["response"]["message"], unknown
    assert unknown["status"]["strategy"] == "lqr"

    trigger = out["trigger"]
    assert trigger["response"]["success"] is True, trigger
    assert all(d["body_force"] == 0.0 for d in trigger["before"][-20:])
    on = [stamp(d) for d in trigger["after"] if math.isclose(d["body_force"], amplitude)]
    assert on, "the trigger played no pulse"
    slack = 0.03e9  # one publish period and the loop's scheduling
    assert min(on) >= trigger["called_ns"] + start_s * 1e9 - slack, (min(on) - trigger["called_ns"]) / 1e9
    assert max(on) <= trigger["answered_ns"] + (start_s + duration_s) * 1e9 + slack
    assert all(d["body_force"] in (0.0, amplitude) or math.isclose(d["body_force"], amplitude) for d in trigger["after"])


def test_hw_bridge_arm_and_disarm_from_rclpy(bus, tmp_path):
    """hw_bridge on the emulated robot: hw_bridge/arm and hw_bridge/disarm (std_srvs/Trigger)
    switch BridgeStatus.armed; the status and the state estimate decode with the generated types."""
    link = tmp_path / "tty"
    bus.start("mcu_emulator", "--link", link).wait_for_line("mcu_emulator-ready", 20)
    # the watchdogs relaxed as in tests/tests/hil.rs: this is about the services, and a loaded
    # 2-core machine can starve the link for more than the default 100 ms
    bus.start("hw_bridge", "--ros-args", "--params-file", "config/hw_bridge.yaml", "-p", f"port:={link}",
              "-p", "status_period_s:=0.02", "-p", "safety.link_timeout_s:=0.5", "-p", "safety.estimate_timeout_s:=0.5")
    out = bus.run("hw_bridge", {})
    assert out["arm"]["success"] is True and out["arm_attempts"] >= 1, out["arm"]
    assert out["disarm"]["success"] is True, out["disarm"]
    statuses = out["status"]
    armed = [i for i, s in enumerate(statuses) if s["armed"]]
    assert armed and not statuses[-1]["armed"] and not statuses[0]["armed"]
    assert any(not s["armed"] for s in statuses[armed[-1]:])
    for s in statuses:
        assert s["link"] in ("up", "connecting", "down") and s["estimator"] in ("calibrating", "kalman", "complementary")
        assert s["bad_frames"] == 0 and s["frames_ok"] >= 0
    ups = [s for s in statuses if s["link"] == "up"]
    assert ups and ups[-1]["estimator"] == "kalman"
    # the counters only grow (whether they grow within the test's second depends on the
    # emulator getting the CPU, which a loaded machine does not promise)
    assert ups[0]["frames_ok"] > 0 and all(a["frames_ok"] <= b["frames_ok"] for a, b in zip(ups, ups[1:]))
    for state in out["state"]:
        assert state["header"]["frame_id"] == "base_link"
        assert all(math.isfinite(state[f]) for f in ("position", "velocity", "tilt", "tilt_rate"))
        assert abs(state["tilt"]) < 0.2


# ----------------------------------------------------------------------------------------------
# 2d. QoS


def test_qos_profiles_deliver_what_the_table_promises(bus):
    """A realtime plant_sim, before any command: sensor-data (best-effort) subscriptions get
    every topic; default (reliable) ones get /state but not the best-effort /imu and
    /joint_states, and rclpy's incompatible-QoS event says so (RELIABILITY); a best-effort
    publisher of /voltage_command gets the event from plant_sim's reliable reader. rclpy's
    default handler logs that as a warning, which the harness must (and does) catch."""
    imu_best_effort = TOPICS["/imu"][1][0] == "sensor_data" and TOPICS["/joint_states"][1][0] == "sensor_data"
    assert imu_best_effort and TOPICS["/state"][1][0] == "reliable"
    bus.start("plant_sim", "--ros-args", "-p", "run.control_period_s:=0.01")
    out = bus.run("qos", {
        "expected_receiving": ["imu/sensor_data", "joint_states/sensor_data", "state/sensor_data", "state/default"],
        "expected_incompatible": ["imu/default", "joint_states/default", "voltage_command/best_effort"],
    }, expect_warnings=[r"^\[WARN\] \[qos_probe\]: New publisher discovered on topic '/?imu', offering incompatible "
                        r"QoS\. No messages will be received from it\. Last incompatible policy: RELIABILITY$"])
    received, incompatible = out["received"], out["incompatible"]
    assert received["imu/default"] == received["joint_states/default"] == received["imu/default-handler"] == 0
    assert set(incompatible) == {"imu/default", "joint_states/default", "voltage_command/best_effort"}
    for label, events in incompatible.items():
        assert events[-1]["last_policy_kind"].endswith("RELIABILITY"), (label, events)
    imu = out["imu_sensor_data"][-1]
    assert imu["header"]["frame_id"] == "imu_link" and imu["orientation"]["w"] == 1.0  # upright, at rest


# ----------------------------------------------------------------------------------------------
# 3. replay with Jazzy


REPLAY_DURATION_S = 2.0
REPLAY_PERIOD_S = 0.01  # 100 Hz: the replay's writers keep the last 10 samples (qos::reliable)


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory):
    """A bag of the in-process run at 100 Hz (/state, /voltage_command, /disturbance; sim-time
    log times) and the run's trajectory."""
    tmp = tmp_path_factory.mktemp("jazzy-bag")
    bag = tmp / "bag"
    subprocess.run([str(jh.bin_dir() / "balancebot"), "sim", "--controller", "lqr", "--plant", "paper-linear",
                    "--scenario", "paper-impulse", "-p", f"balancebot.duration_s:={REPLAY_DURATION_S}",
                    "-p", f"controller.control_period_s:={REPLAY_PERIOD_S}",
                    "--bag", str(bag), "--output-csv", str(tmp / "trajectory.csv")],
                   cwd=REPO, check=True, capture_output=True, text=True)
    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return bag, read_csv(tmp / "trajectory.csv"), metadata


def stamps_of(messages):
    return [stamp(m) for m in messages]


@pytest.mark.parametrize("rate,clock", [(1.0, True), (2.0, True), (2.0, False)])
def test_replay_reaches_rclpy_with_types_timing_and_clock(bus, sim_bag, rate, clock):
    """`balancebot replay BAG --rate R [--clock]` (as `ros2 bag play BAG --rate R --clock`): an
    rclpy subscriber gets the bag's /state, /voltage_command and /disturbance, decoded with the
    generated types and equal to the run's trajectory, spaced as recorded divided by R, and
    /clock following the log times.

    Without --clock, --wait-for-subscribers-s holds playback until every topic is matched, so
    one pass delivers every message. With --clock that option is ignored (bag_play.rs:
    ros2-client's spinner would claim /clock) and balancebot replay has no --delay, so the start
    of a pass is lost while Fast DDS still matches: the replay loops (--loop) until rclpy has
    one whole pass of every topic, and that pass is checked."""
    bag, trajectory, metadata = sim_bag
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in metadata["topics_with_message_count"]}
    types = {t["topic_metadata"]["name"]: t["topic_metadata"]["type"] for t in metadata["topics_with_message_count"]}
    assert set(types) == {"/state", "/voltage_command", "/disturbance"}
    grid = [ns_of(row["t"]) for row in trajectory]
    assert grid[1] - grid[0] == ns_of(REPLAY_PERIOD_S) and all(c == len(grid) for c in counts.values())
    topics = [[name, types[name], True] for name in sorted(types)] + [["/clock", "rosgraph_msgs/msg/Clock", True]]
    args = {"topics": topics}
    if clock:
        args["complete"] = {"topics": sorted(types), "first_ns": grid[0], "last_ns": grid[-1],
                            "step_ns": grid[1] - grid[0]}
    peer = bus.peer("receive", args)
    peer.wait_ready()
    replay = bus.start("balancebot", "replay", bag, "--rate", rate, "--wait-for-subscribers-s", 60,
                       *(["--clock", "--loop"] if clock else []))
    if clock:
        out = bus.run_peer(peer)  # ends by itself after a whole pass
        replay.stop()
    else:
        assert replay.wait(timeout=120) == 0, replay.describe()
        peer.request_stop()
        out = bus.run_peer(peer)

    import jazzy_peer
    passes = {}
    for name in counts:
        got = stamps_of(out[name]["messages"])
        if clock:
            start = jazzy_peer.complete_pass(got, grid[0], grid[-1], grid[1] - grid[0])
            assert start is not None, (name, got[:5], len(got))
        else:
            start = 0
            assert got == grid, (name, len(got), len(grid))
        passes[name] = start
    start = passes["/state"]
    states = out["/state"]["messages"][start:start + len(grid)]
    for s, row in zip(states, trajectory):
        assert s["header"]["frame_id"] == "base_link"
        assert (s["position"], s["velocity"], s["tilt"], s["tilt_rate"]) == (row["x"], row["x_dot"], row["theta"], row["theta_dot"])
    begin = passes["/voltage_command"]
    for c, row in zip(out["/voltage_command"]["messages"][begin:begin + len(grid)], trajectory):
        assert c["voltage"] == row["voltage"]
    begin = passes["/disturbance"]
    pushes = [d["body_force"] for d in out["/disturbance"]["messages"][begin:begin + len(grid)]]
    assert max(pushes) > 1.0 and pushes[0] == 0.0  # the paper impulse, 1.0 s to 1.2 s

    # timing: arrival times follow the log times (the sim time t_k) divided by the rate: the
    # least-squares slope of arrival over log time is 1/R, and 90 % of the messages arrive
    # within 0.15 s of that schedule (slack for a loaded 2-core machine: a slow reader also
    # slows the reliable writers down)
    arrivals = out["/state"]["arrivals"][start:start + len(grid)]
    times = [(t - grid[0]) / 1e9 for t in grid]
    mean_t, mean_a = sum(times) / len(times), sum(arrivals) / len(arrivals)
    slope = sum((t - mean_t) * (a - mean_a) for t, a in zip(times, arrivals)) / sum((t - mean_t) ** 2 for t in times)
    assert 0.85 / rate <= slope <= 1.3 / rate, (slope, rate)
    lags = sorted(abs(a - (mean_a + slope * (t - mean_t))) for t, a in zip(times, arrivals))
    assert lags[int(0.9 * len(lags))] <= 0.15, lags[-10:]

    clock_arrivals = out["/clock"]["arrivals"]
    ticks = [m["clock"]["sec"] * 1_000_000_000 + m["clock"]["nanosec"] for m in out["/clock"]["messages"]]
    if not clock:
        assert ticks == []
        return
    # /clock during that pass: the log times, in order, up to the bag's end
    during = [t for t, a in zip(ticks, clock_arrivals) if arrivals[0] <= a <= arrivals[-1]]
    assert len(during) >= 10, (len(during), len(ticks))
    assert all(a <= b for a, b in zip(during, during[1:])), [(a, b) for a, b in zip(during, during[1:]) if a > b]
    assert set(during) <= set(grid)
    assert max(during) >= grid[-1] - ns_of(0.1)

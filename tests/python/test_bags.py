"""Bags written by balancebot read by independent readers (`mcap` + `mcap-ros2-support`,
`rosbags`), and bags written by `rosbags` read by `balancebot analyze`."""
import json
import pathlib

import numpy as np
import pytest

mcap_reader = pytest.importorskip("mcap.reader")
mcap_ros2_decoder = pytest.importorskip("mcap_ros2.decoder")
rosbags_rosbag2 = pytest.importorskip("rosbags.rosbag2")
rosbags_highlevel = pytest.importorskip("rosbags.highlevel")
from ruamel.yaml import YAML  # noqa: E402  (a dependency of rosbags)

import rosbag2_jazzy  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[2]
FIXTURES = REPO / "tests" / "fixtures" / "rosbag2-jazzy"


def metadata_counts(bag: pathlib.Path) -> dict:
    info = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    return {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}


@pytest.fixture(scope="module")
def sim_bag(balancebot, tmp_path_factory):
    bag = tmp_path_factory.mktemp("bags") / "sim-run"
    balancebot("sim", "--controller", "lqr", "--bag", bag)
    return bag


def rosbag2_records(mcap_file: pathlib.Path):
    """The `rosbag2` record's serialized_metadata and the channels' offered_qos_profiles texts."""
    with open(mcap_file, "rb") as f:
        reader = mcap_reader.make_reader(f)
        records = [m.metadata["serialized_metadata"] for m in reader.iter_metadata() if m.name == "rosbag2"]
        channels = {c.topic: c.metadata.get("offered_qos_profiles", "") for c in reader.get_summary().channels.values()}
    return records, channels


def assert_jazzy_reads(bag: pathlib.Path):
    """metadata.yaml, every file's `rosbag2` record and every channel's QoS text decode as
    Jazzy's rosbag2 decodes them (`ros2 bag info/play/reindex`)."""
    meta = rosbag2_jazzy.read_metadata_file((bag / "metadata.yaml").read_text())
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap" and meta["ros_distro"] == "jazzy"
    assert [f["path"] for f in meta["files"]] == meta["relative_file_paths"]
    assert sum(f["message_count"] for f in meta["files"]) == meta["message_count"]
    assert sum(t["message_count"] for t in meta["topics"]) == meta["message_count"]
    for relative in meta["relative_file_paths"]:
        records, channels = rosbag2_records(bag / relative)
        assert len(records) == 1, f"{relative}: {len(records)} rosbag2 records"
        rosbag2_jazzy.read_serialized_metadata(records[0])
        for topic in meta["topics"]:
            assert topic["offered_qos_profiles"], f"{topic['name']}: no QoS profile"
            # the channel's text (a string, as MCAP metadata is) holds the same profiles
            from_channel = rosbag2_jazzy.decode_qos_text(channels[topic["name"]], 9, topic["name"])
            assert from_channel == topic["offered_qos_profiles"], topic["name"]
    return meta


def test_sim_bag_metadata_reads_as_jazzy_rosbag2_reads_it(sim_bag):
    meta = assert_jazzy_reads(sim_bag)
    assert meta["topics"][0]["type_description_hash"].startswith("RIHS01_")


def test_recovered_bag_metadata_reads_as_jazzy_rosbag2_reads_it(balancebot, sim_bag, tmp_path):
    out = tmp_path / "recovered"
    balancebot("bag", "recover", sim_bag, "--output", out)
    assert_jazzy_reads(out)


@pytest.mark.parametrize("name", ["talker", "bag_with_topics_and_service_events"])
def test_the_walk_reads_what_rosbag2_itself_wrote(name):
    """The walk against rosbag2's own files (v4 and v8): it accepts what rosbag2 writes ..."""
    meta = rosbag2_jazzy.read_metadata_file((FIXTURES / name / "metadata.yaml").read_text())
    assert meta["topics"] and meta["message_count"] > 0


def test_the_walk_refuses_what_jazzy_refuses():
    """... and refuses what Jazzy's decoder throws on: a v9 QoS given as a string, a missing key."""
    good = (FIXTURES / "talker" / "metadata.yaml").read_text()
    as_v9 = good.replace("version: 4", "version: 9")
    with pytest.raises(rosbag2_jazzy.Rosbag2DecodeError, match="offered_qos_profiles: expected a YAML sequence"):
        rosbag2_jazzy.read_metadata_file(as_v9)
    with pytest.raises(rosbag2_jazzy.Rosbag2DecodeError, match="storage_identifier: missing"):
        rosbag2_jazzy.read_metadata_file(good.replace("storage_identifier: mcap", "storage: mcap"))


def test_mcap_reader_decodes_every_message(sim_bag):
    expected = metadata_counts(sim_bag)
    counts = {}
    with open(sim_bag / "sim-run_0.mcap", "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_ros2_decoder.DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/state":
                assert np.isfinite(decoded.tilt)
        names = {m.name for m in reader.iter_metadata()}
    assert counts == expected
    assert {"rosbag2", "balancebot"} <= names


def test_rosbags_reader_and_anyreader(sim_bag):
    expected = metadata_counts(sim_bag)
    with rosbags_rosbag2.Reader(sim_bag) as reader:
        counts = {}
        for connection, _t, _raw in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    assert counts == expected
    with rosbags_highlevel.AnyReader([sim_bag]) as reader:
        counts = {}
        for connection, _t, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == "/voltage_command":
                assert np.isfinite(message.voltage)
    assert counts == expected


@pytest.mark.parametrize("path", sorted(p.name for p in FIXTURES.iterdir() if p.name != "README.md"))
def test_info_lists_every_fixture(balancebot, path):
    out = balancebot("bag", "info", FIXTURES / path).stdout
    assert "| topic | type | messages |" in out


STATE_MSG = """std_msgs/Header header
float64 position
float64 velocity
float64 tilt
float64 tilt_rate
"""
VOLTAGE_MSG = """std_msgs/Header header
float64 voltage
bool saturated
"""


def test_rosbags_written_trajectory_gives_independent_metrics(balancebot, tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(STATE_MSG, "balancebot_msgs/msg/StateEstimate"))
    store.register(get_types_from_msg(VOLTAGE_MSG, "balancebot_msgs/msg/VoltageCommand"))
    State = store.types["balancebot_msgs/msg/StateEstimate"]
    Voltage = store.types["balancebot_msgs/msg/VoltageCommand"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]

    dt = 0.01
    t = np.arange(0, 12 + dt / 2, dt)
    theta = 0.1 * np.exp(-t) * np.sin(4 * t)
    x = 0.05 * np.exp(-0.5 * t) * np.sin(2 * t)
    v = 3.0 * np.exp(-2 * t) * np.cos(6 * t)
    bag = tmp_path / "rosbags-bag"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        state = writer.add_connection("/state", State.__msgtype__, typestore=store)
        volt = writer.add_connection("/voltage_command", Voltage.__msgtype__, typestore=store)
        for i, ti in enumerate(t):
            ns = int(round(ti * 1e9))
            header = Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="base_link")
            msg = State(header=header, position=x[i], velocity=0.0, tilt=theta[i], tilt_rate=0.0)
            writer.write(state, ns, store.serialize_cdr(msg, State.__msgtype__))
            writer.write(volt, ns, store.serialize_cdr(Voltage(header=header, voltage=v[i], saturated=False), Voltage.__msgtype__))

    rows = json.loads(balancebot("analyze", "--format", "json", bag).stdout)
    by_signal = {r["signal"]: r for r in rows}
    stamps = np.array([int(round(ti * 1e9)) for ti in t]) * 1e-9

    def trapz(y):
        return float(np.sum((y[1:] + y[:-1]) / 2 * np.diff(stamps)))

    for name, y in (("theta", theta), ("x", x)):
        row = by_signal[name]
        p = int(np.argmax(np.abs(y)))
        assert row["peak_deviation"] == pytest.approx(y[p], rel=1e-12)
        assert row["peak_time_s"] == pytest.approx(stamps[p], abs=1e-9)
        assert row["upper_limit"] == pytest.approx(y.max(), rel=1e-12)
        assert row["lower_limit"] == pytest.approx(y.min(), rel=1e-12)
        assert row["iae"] == pytest.approx(trapz(np.abs(y)), rel=1e-9)
        assert row["ise"] == pytest.approx(trapz(y**2), rel=1e-9)
        band = 0.02 * abs(y[p])
        outside = np.nonzero(np.abs(y) > band)[0]
        if outside[-1] == len(y) - 1:
            assert row["settling_time_s"] is None  # not settled by the end
        else:
            assert row["settling_time_s"] == pytest.approx(stamps[outside[-1]], abs=1e-9)
    volt_row = by_signal["voltage"]
    assert volt_row["peak_abs_voltage_v"] == pytest.approx(np.abs(v).max(), rel=1e-12)


def write_imu_bag(path, topics, t, pitch):
    """A bag as `ros2 bag record /imu` writes it on a robot: sensor_msgs/msg/Imu and nothing else."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    Imu = store.types["sensor_msgs/msg/Imu"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Quaternion = store.types["geometry_msgs/msg/Quaternion"]
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    zero = Vector3(x=0.0, y=0.0, z=0.0)
    cov = np.zeros(9)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = [writer.add_connection(topic, Imu.__msgtype__, typestore=store) for topic in topics]
        for ti, p in zip(t, pitch):
            ns = int(round(ti * 1e9))
            header = Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="imu_link")
            # a rotation of p about the body y axis (REP-103 pitch)
            q = Quaternion(x=0.0, y=float(np.sin(p / 2)), z=0.0, w=float(np.cos(p / 2)))
            msg = Imu(header=header, orientation=q, orientation_covariance=cov, angular_velocity=zero,
                      angular_velocity_covariance=cov, linear_acceleration=zero,
                      linear_acceleration_covariance=cov)
            for connection in connections:
                writer.write(connection, ns, store.serialize_cdr(msg, Imu.__msgtype__))


def test_analyze_takes_the_pitch_of_the_one_imu_of_a_hardware_bag(balancebot, tmp_path):
    t = np.arange(0, 5 + 0.0025, 0.005)
    pitch = 0.08 * np.exp(-1.5 * t) * np.sin(5 * t)
    bag = tmp_path / "robot-bag"
    write_imu_bag(bag, ["/imu"], t, pitch)
    proc = balancebot("analyze", "--format", "json", bag)
    assert "--theta /imu:pitch" in proc.stderr, proc.stderr
    rows = json.loads(proc.stdout)
    assert [r["signal"] for r in rows] == ["theta"]
    p = int(np.argmax(np.abs(pitch)))
    assert rows[0]["peak_deviation"] == pytest.approx(pitch[p], rel=1e-9)
    assert rows[0]["upper_limit"] == pytest.approx(pitch.max(), rel=1e-9)
    assert rows[0]["lower_limit"] == pytest.approx(pitch.min(), rel=1e-9)
    # Two IMUs: no guess, but the error names the flag that chooses one.
    two = tmp_path / "two-imus"
    write_imu_bag(two, ["/imu", "/imu_raw"], t, pitch)
    proc = balancebot("analyze", two, check=False)
    assert proc.returncode == 1
    assert "--theta /imu:pitch" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr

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

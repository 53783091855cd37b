"""A bag recorded by `balancebot run` (the recorder node over DDS) read by independent readers:
`mcap` + `mcap-ros2-support` decode every message, `rosbags` reads the folder (Reader) and
builds every type from the bag's own definitions (AnyReader); per-topic counts match
metadata.yaml."""
import os
import pathlib

import numpy as np
import pytest

from test_bags import assert_jazzy_reads, metadata_counts

mcap_reader = pytest.importorskip("mcap.reader")
mcap_ros2_decoder = pytest.importorskip("mcap_ros2.decoder")
rosbags_rosbag2 = pytest.importorskip("rosbags.rosbag2")
rosbags_highlevel = pytest.importorskip("rosbags.highlevel")

RECORDED_TOPICS = {
    "/clock", "/state", "/imu", "/joint_states", "/voltage_command", "/disturbance", "/controller/status",
}


@pytest.fixture(scope="module")
def run_bag(balancebot, tmp_path_factory):
    root = tmp_path_factory.mktemp("run-bags")
    bag = root / "lockstep"
    env_before = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    # DDS of this test on loopback, in a domain of its own
    os.environ["ROS_DOMAIN_ID"] = "61"
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    try:
        balancebot("run", "--time", "lockstep", "--param", "balancebot.duration_s:=1",
                   "--run-dir", root / "run", "--bag", bag, "--discovery-timeout-s", "60")
    finally:
        for key, value in env_before.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    return bag


def test_run_bag_metadata_reads_as_jazzy_rosbag2_reads_it(run_bag):
    """The recorder's bag (the one `balancebot run` writes) passes Jazzy's metadata decoder."""
    assert_jazzy_reads(run_bag)


def test_run_bag_records_every_topic(run_bag):
    counts = metadata_counts(run_bag)
    assert set(counts) == RECORDED_TOPICS
    assert counts["/state"] >= 1000 and counts["/voltage_command"] >= 1000


def test_mcap_reader_decodes_every_message_of_a_run(run_bag):
    expected = metadata_counts(run_bag)
    counts = {}
    with open(run_bag / f"{run_bag.name}_0.mcap", "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_ros2_decoder.DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/state":
                assert np.isfinite(decoded.tilt)
            elif channel.topic == "/imu":
                assert np.isfinite(decoded.angular_velocity.y)
        names = {m.name for m in reader.iter_metadata()}
        attachments = [a.name for a in reader.iter_attachments()]
    assert counts == expected
    assert {"rosbag2", "balancebot"} <= names
    assert any(name.endswith("controller.params.yaml") for name in attachments)


def test_rosbags_reader_and_anyreader_on_a_run(run_bag):
    expected = metadata_counts(run_bag)
    with rosbags_rosbag2.Reader(run_bag) as reader:
        counts = {}
        for connection, _t, _raw in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    assert counts == expected
    with rosbags_highlevel.AnyReader([run_bag]) as reader:
        counts = {}
        for connection, _t, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == "/voltage_command":
                assert np.isfinite(message.voltage)
            elif connection.topic == "/controller/status":
                assert message.strategy == "lqr"
    assert counts == expected

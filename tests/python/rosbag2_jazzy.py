"""rosbag2's own reading of a bag's metadata, as ROS 2 Jazzy's C++ does it, for bags we write.

`ros2 bag info`, `ros2 bag play` and `ros2 bag reindex` read `metadata.yaml` (and the `rosbag2`
metadata record inside each MCAP file) with yaml-cpp converters in rosbag2_storage
(`include/rosbag2_storage/yaml.hpp`, `src/rosbag2_storage/qos.cpp`, jazzy branch). rosbag2 itself
is not installable here, so this module walks a document exactly as those converters do:
which keys each bag format version requires, which YAML node kinds they accept (`IsSequence`,
scalars only for `as<std::string>`), how yaml-cpp converts scalars to integers and booleans,
and the QoS auto-detection of integer (<= v8) against string (v9) enums. Anything those
converters would throw on raises `Rosbag2DecodeError` naming the path of the node.

The independent readers (`rosbags`, `mcap`) accept both the string and the sequence forms of
`offered_qos_profiles`, which is why this check exists: it is the only one that holds a v9
bag to what Jazzy's rosbag2 needs.
"""
from __future__ import annotations

import re

import yaml
from yaml.nodes import MappingNode, ScalarNode, SequenceNode


class Rosbag2DecodeError(Exception):
    """What yaml-cpp/rosbag2 would throw (TypedBadConversion, InvalidNode, BadConversion)."""


# --- yaml-cpp node semantics ------------------------------------------------------------------

_NULLS = {"", "~", "null", "Null", "NULL"}


def _is_null(node) -> bool:
    return isinstance(node, ScalarNode) and node.style is None and node.value in _NULLS


def _get(node, key: str, path: str):
    """`node[key]`: an undefined node (None) when `node` is no map or has no such key."""
    if not isinstance(node, MappingNode):
        return None
    for k, v in node.value:
        if isinstance(k, ScalarNode) and k.value == key:
            return v
    return None


def _defined(node, path: str):
    if node is None:
        raise Rosbag2DecodeError(f"{path}: missing (yaml-cpp InvalidNode)")
    return node


def as_string(node, path: str) -> str:
    """`as<std::string>()`: any non-null scalar, its text."""
    node = _defined(node, path)
    if not isinstance(node, ScalarNode) or _is_null(node):
        raise Rosbag2DecodeError(f"{path}: expected a string scalar, got {_kind(node)}")
    return node.value


_INT = re.compile(r"^[+-]?(0x[0-9a-fA-F]+|0o[0-7]+|[0-9]+)$")


def as_int(node, path: str, unsigned: bool, bits: int) -> int:
    """`as<intN_t>()` / `as<uintN_t>()`: yaml-cpp reads the scalar with a stream, whole text."""
    text = as_string(node, path).strip()
    if not _INT.match(text) or (unsigned and text.startswith("-")):
        raise Rosbag2DecodeError(f"{path}: '{text}' is not a{'n unsigned' if unsigned else 'n'} integer")
    value = int(text, 0)
    low, high = (0, 2**bits - 1) if unsigned else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)
    if not low <= value <= high:
        raise Rosbag2DecodeError(f"{path}: {value} is out of range of a {bits}-bit integer")
    return value


_TRUE = {"y", "Y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"}
_FALSE = {"n", "N", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"}


def as_bool(node, path: str) -> bool:
    text = as_string(node, path)
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    raise Rosbag2DecodeError(f"{path}: '{text}' is not a boolean")


def _sequence(node, path: str) -> list:
    node = _defined(node, path)
    if not isinstance(node, SequenceNode):
        # convert<std::vector<…>>::decode: `if (!node.IsSequence()) return false;`
        raise Rosbag2DecodeError(f"{path}: expected a YAML sequence, got {_kind(node)}")
    return node.value


def _kind(node) -> str:
    if isinstance(node, MappingNode):
        return "a map"
    if isinstance(node, SequenceNode):
        return "a sequence"
    if _is_null(node):
        return "null"
    return f"the scalar {node.value!r}" if len(node.value) < 40 else "a string scalar"


# --- rosbag2_storage converters -----------------------------------------------------------------

HISTORY = ["system_default", "keep_last", "keep_all", "unknown"]


def decode_qos(node, path: str) -> dict:
    """convert<rclcpp::QoS>::decode: integer enums mean <= v8, anything else is v9 strings."""
    history_node = _defined(_get(node, "history", path), f"{path}.history")
    text = as_string(history_node, f"{path}.history")
    try:
        number = as_int(history_node, f"{path}.history", unsigned=False, bits=32)
    except Rosbag2DecodeError:
        number = None
    if number is not None and 0 <= number <= 3:
        history = HISTORY[number]
        enum = lambda key: str(as_int(_get(node, key, path), f"{path}.{key}", False, 32))  # noqa: E731
    else:
        history = text  # rmw_qos_history_policy_from_str: an unknown name is UNKNOWN, no throw
        enum = lambda key: as_string(_get(node, key, path), f"{path}.{key}")  # noqa: E731
    qos = {
        "history": history,
        "reliability": enum("reliability"),
        "durability": enum("durability"),
        "liveliness": enum("liveliness"),
    }
    if history == "keep_last":
        qos["depth"] = as_int(_get(node, "depth", path), f"{path}.depth", False, 31)
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        duration = _defined(_get(node, key, path), f"{path}.{key}")
        qos[key] = (
            as_int(_get(duration, "sec", path), f"{path}.{key}.sec", True, 64),
            as_int(_get(duration, "nsec", path), f"{path}.{key}.nsec", True, 64),
        )
    qos["avoid_ros_namespace_conventions"] = as_bool(
        _get(node, "avoid_ros_namespace_conventions", path), f"{path}.avoid_ros_namespace_conventions"
    )
    return qos


def decode_qos_list(node, version: int, path: str) -> list:
    return [decode_qos(entry, f"{path}[{i}]") for i, entry in enumerate(_sequence(node, path))]


def decode_qos_text(text: str, version: int, path: str) -> list:
    """rosbag2_storage::to_rclcpp_qos_vector: the string form (<= v8 files, MCAP channels)."""
    if text == "":
        return []
    return decode_qos_list(yaml.compose(text), version, path)


def decode_topic_metadata(node, version: int, path: str) -> dict:
    topic = {
        "name": as_string(_get(node, "name", path), f"{path}.name"),
        "type": as_string(_get(node, "type", path), f"{path}.type"),
        "serialization_format": as_string(
            _get(node, "serialization_format", path), f"{path}.serialization_format"
        ),
    }
    qos_path = f"{path}.offered_qos_profiles"
    if version >= 9:
        topic["offered_qos_profiles"] = decode_qos_list(
            _defined(_get(node, "offered_qos_profiles", path), qos_path), version, qos_path
        )
    elif version >= 4:
        text = as_string(_get(node, "offered_qos_profiles", path), qos_path)
        topic["offered_qos_profiles"] = decode_qos_text(text, version, qos_path)
    if version >= 7:
        topic["type_description_hash"] = as_string(
            _get(node, "type_description_hash", path), f"{path}.type_description_hash"
        )
    return topic


def decode_bag_metadata(node, path: str = "rosbag2_bagfile_information") -> dict:
    """convert<rosbag2_storage::BagMetadata>::decode, key by key and version by version."""
    _defined(node, path)
    version = as_int(_get(node, "version", path), f"{path}.version", False, 32)
    meta = {
        "version": version,
        "storage_identifier": as_string(_get(node, "storage_identifier", path), f"{path}.storage_identifier"),
        "duration_ns": as_int(
            _get(_defined(_get(node, "duration", path), f"{path}.duration"), "nanoseconds", path),
            f"{path}.duration.nanoseconds", True, 64,
        ),
        "starting_time_ns": as_int(
            _get(_defined(_get(node, "starting_time", path), f"{path}.starting_time"), "nanoseconds_since_epoch", path),
            f"{path}.starting_time.nanoseconds_since_epoch", True, 64,
        ),
        "message_count": as_int(_get(node, "message_count", path), f"{path}.message_count", True, 64),
    }
    topics_path = f"{path}.topics_with_message_count"
    meta["topics"] = []
    for i, entry in enumerate(_sequence(_get(node, "topics_with_message_count", path), topics_path)):
        entry_path = f"{topics_path}[{i}]"
        topic = decode_topic_metadata(
            _defined(_get(entry, "topic_metadata", entry_path), f"{entry_path}.topic_metadata"),
            version, f"{entry_path}.topic_metadata",
        )
        topic["message_count"] = as_int(_get(entry, "message_count", entry_path), f"{entry_path}.message_count", True, 64)
        meta["topics"].append(topic)
    files_path = f"{path}.relative_file_paths"
    meta["relative_file_paths"] = [
        as_string(p, f"{files_path}[{i}]") for i, p in enumerate(_sequence(_get(node, "relative_file_paths", path), files_path))
    ]
    if version >= 3:
        meta["compression_format"] = as_string(_get(node, "compression_format", path), f"{path}.compression_format")
        meta["compression_mode"] = as_string(_get(node, "compression_mode", path), f"{path}.compression_mode")
    if version >= 5:
        meta["files"] = []
        files_path = f"{path}.files"
        for i, entry in enumerate(_sequence(_get(node, "files", path), files_path)):
            p = f"{files_path}[{i}]"
            meta["files"].append({
                "path": as_string(_get(entry, "path", p), f"{p}.path"),
                "starting_time_ns": as_int(
                    _get(_defined(_get(entry, "starting_time", p), f"{p}.starting_time"), "nanoseconds_since_epoch", p),
                    f"{p}.starting_time.nanoseconds_since_epoch", True, 64,
                ),
                "duration_ns": as_int(
                    _get(_defined(_get(entry, "duration", p), f"{p}.duration"), "nanoseconds", p),
                    f"{p}.duration.nanoseconds", True, 64,
                ),
                "message_count": as_int(_get(entry, "message_count", p), f"{p}.message_count", True, 64),
            })
    if version >= 6:
        custom = _defined(_get(node, "custom_data", path), f"{path}.custom_data")
        meta["custom_data"] = {}
        if isinstance(custom, MappingNode):
            for k, v in custom.value:
                key = as_string(k, f"{path}.custom_data")
                meta["custom_data"][key] = as_string(v, f"{path}.custom_data.{key}")
        elif isinstance(custom, SequenceNode):
            # yaml-cpp iterates a sequence's elements, whose `first` is an invalid node
            raise Rosbag2DecodeError(f"{path}.custom_data: expected a map, got a sequence")
        elif not _is_null(custom):
            raise Rosbag2DecodeError(f"{path}.custom_data: expected a map, got {_kind(custom)}")
    if version >= 8:
        meta["ros_distro"] = as_string(_get(node, "ros_distro", path), f"{path}.ros_distro")
    return meta


def read_metadata_file(text: str) -> dict:
    """MetadataIo::read_metadata: `rosbag2_bagfile_information` of metadata.yaml."""
    root = yaml.compose(text)
    return decode_bag_metadata(_get(root, "rosbag2_bagfile_information", ""), "rosbag2_bagfile_information")


def read_serialized_metadata(text: str) -> dict:
    """The `rosbag2` MCAP metadata record's `serialized_metadata` (MCAPStorage::open)."""
    return decode_bag_metadata(yaml.compose(text), "serialized_metadata")

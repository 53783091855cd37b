"""IDL-equivalent Cyclone DDS types of the ROS 2 messages balancebot exchanges (Jazzy layouts).

Each class carries the DDS type name ROS 2 RMWs use (`<pkg>::msg::dds_::<Type>_`); all are
final structs, encoded as plain CDR (XCDR1) like rmw does.
"""
from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, int64, sequence, uint8, uint32, uint64


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


def _zeros9():
    return [0.0] * 9


@dataclass
class Imu(IdlStruct, typename="sensor_msgs::msg::dds_::Imu_"):
    header: Header = field(default_factory=Header)
    orientation: Quaternion = field(default_factory=Quaternion)
    orientation_covariance: array[float64, 9] = field(default_factory=_zeros9)
    angular_velocity: Vector3 = field(default_factory=Vector3)
    angular_velocity_covariance: array[float64, 9] = field(default_factory=_zeros9)
    linear_acceleration: Vector3 = field(default_factory=Vector3)
    linear_acceleration_covariance: array[float64, 9] = field(default_factory=_zeros9)


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)


@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time = field(default_factory=Time)


@dataclass
class StateEstimate(IdlStruct, typename="balancebot_msgs::msg::dds_::StateEstimate_"):
    header: Header = field(default_factory=Header)
    position: float64 = 0.0
    velocity: float64 = 0.0
    tilt: float64 = 0.0
    tilt_rate: float64 = 0.0


@dataclass
class VoltageCommand(IdlStruct, typename="balancebot_msgs::msg::dds_::VoltageCommand_"):
    header: Header = field(default_factory=Header)
    voltage: float64 = 0.0
    saturated: bool = False


@dataclass
class AppliedDisturbance(IdlStruct, typename="balancebot_msgs::msg::dds_::AppliedDisturbance_"):
    header: Header = field(default_factory=Header)
    profile: str = ""
    injection: str = ""
    value: float64 = 0.0
    body_force: float64 = 0.0
    pitch_torque: float64 = 0.0
    voltage: float64 = 0.0
    position_offset: float64 = 0.0


@dataclass
class ControllerStatus(IdlStruct, typename="balancebot_msgs::msg::dds_::ControllerStatus_"):
    header: Header = field(default_factory=Header)
    strategy: str = ""
    active: bool = False
    cutoff_reason: str = ""
    saturated: bool = False
    voltage: float64 = 0.0
    sliding_surface: float64 = 0.0
    fuzzy_activations: sequence[float64] = field(default_factory=list)
    tilt_reference: float64 = 0.0
    loop_period: float64 = 0.0
    compute_time: float64 = 0.0
    rejected_inputs: uint32 = 0
    last_rejection: str = ""
    diagnostic_names: sequence[str] = field(default_factory=list)
    diagnostic_values: sequence[float64] = field(default_factory=list)


@dataclass
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: array[uint8, 16] = field(default_factory=lambda: [0] * 16)


@dataclass
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: str = ""
    node_name: str = ""
    reader_gid_seq: sequence[Gid] = field(default_factory=list)
    writer_gid_seq: sequence[Gid] = field(default_factory=list)


@dataclass
class ParticipantEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
    gid: Gid = field(default_factory=Gid)
    node_entities_info_seq: sequence[NodeEntitiesInfo] = field(default_factory=list)


# --- SetStrategy as rmw_cyclonedds puts it on the wire ------------------------------------
# rmw_cyclonedds prefixes every request and reply payload with `cdds_request_header_t`
# {uint64 guid; int64 seq} (the client's request-writer id and the request's sequence number;
# the reply echoes both). Written as leading struct members, CDR places them exactly where the
# framing puts them: 16 bytes, so the payload keeps its 8-byte alignment.

@dataclass
class SetStrategyRequestCyclone(IdlStruct, typename="balancebot_msgs::srv::dds_::SetStrategy_Request_"):
    client_guid: uint64 = 0
    sequence_number: int64 = 0
    strategy: str = ""


@dataclass
class SetStrategyReplyCyclone(IdlStruct, typename="balancebot_msgs::srv::dds_::SetStrategy_Response_"):
    client_guid: uint64 = 0
    sequence_number: int64 = 0
    success: bool = False
    message: str = ""


# --- Wrong layouts under the VoltageCommand type name (bad-input tests) ----------------------

@dataclass
class VoltageCommandHeaderOnly(IdlStruct, typename="balancebot_msgs::msg::dds_::VoltageCommand_"):
    """A VoltageCommand cut short after its header: too short to decode."""
    header: Header = field(default_factory=Header)


@dataclass
class VoltageCommandInt32(IdlStruct, typename="balancebot_msgs::msg::dds_::VoltageCommand_"):
    """A different type under VoltageCommand's name: an int32 where the float64 voltage goes."""
    header: Header = field(default_factory=Header)
    code: int32 = 0

"""ROS 2 message types as Cyclone DDS IDL structs, with ROS 2's DDS type names.

Each class is the DDS side of one ROS 2 message: the field order is the wire order
of the ``.msg`` definition, the type name is ``pkg::msg::dds_::Type_`` as rmw
writes it, and the payload is classic (XCDR1) little-endian CDR with the 4-byte
encapsulation header (:func:`to_cdr`). ``tests/test_bridge_messages.py`` checks
every type byte for byte against ``rosbags.serialize_cdr``, an independent
ROS 2 serializer.

Only the messages the bridge speaks are here: ``builtin_interfaces/Time``,
``std_msgs/Header``, ``sensor_msgs/JointState``, ``geometry_msgs/Point``,
``PointStamped``, ``Quaternion``, ``Pose``, ``PoseStamped``,
``std_msgs/MultiArrayDimension``, ``MultiArrayLayout``, ``Float64MultiArray``,
``diagnostic_msgs/KeyValue``, ``DiagnosticStatus``, ``DiagnosticArray``.
"""

# no `from __future__ import annotations`: cyclonedds reads the field types at run time

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from cyclonedds.idl import IdlStruct
from cyclonedds.idl._support import Endianness
from cyclonedds.idl.types import float64, int32, uint8, uint32

if TYPE_CHECKING:  # to the type checker a sequence field is the list it holds
    sequence = list
else:
    from cyclonedds.idl.types import sequence

__all__ = [
    "DIAGNOSTIC_LEVELS",
    "MESSAGE_TYPES",
    "DiagnosticArray",
    "DiagnosticStatus",
    "Float64MultiArray",
    "Header",
    "JointState",
    "KeyValue",
    "MultiArrayDimension",
    "MultiArrayLayout",
    "Point",
    "PointStamped",
    "Pose",
    "PoseStamped",
    "Quaternion",
    "Time",
    "float64_multi_array",
    "from_cdr",
    "header",
    "stamp_label",
    "stamp_seconds",
    "to_cdr",
]


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    """``builtin_interfaces/msg/Time``: seconds and nanoseconds since the epoch."""

    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    """``std_msgs/msg/Header``: stamp and frame."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    """``sensor_msgs/msg/JointState``: joints by name, angles [rad], speeds [rad/s], efforts."""

    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    """``geometry_msgs/msg/Point`` [m]."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class PointStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PointStamped_"):
    """``geometry_msgs/msg/PointStamped``."""

    header: Header = field(default_factory=Header)
    point: Point = field(default_factory=Point)


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    """``geometry_msgs/msg/Quaternion`` (x, y, z, w)."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    """``geometry_msgs/msg/Pose``."""

    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    """``geometry_msgs/msg/PoseStamped``."""

    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    """``std_msgs/msg/MultiArrayDimension``."""

    label: str = ""
    size: uint32 = 0
    stride: uint32 = 0


@dataclass
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    """``std_msgs/msg/MultiArrayLayout``."""

    dim: sequence[MultiArrayDimension] = field(default_factory=list)
    data_offset: uint32 = 0


@dataclass
class Float64MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    """``std_msgs/msg/Float64MultiArray`` (ros2_control reads ``data`` only)."""

    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: sequence[float64] = field(default_factory=list)


@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    """``diagnostic_msgs/msg/KeyValue``."""

    key: str = ""
    value: str = ""


@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    """``diagnostic_msgs/msg/DiagnosticStatus`` (level: OK 0, WARN 1, ERROR 2, STALE 3)."""

    level: uint8 = 0
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: sequence[KeyValue] = field(default_factory=list)


@dataclass
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    """``diagnostic_msgs/msg/DiagnosticArray``."""

    header: Header = field(default_factory=Header)
    status: sequence[DiagnosticStatus] = field(default_factory=list)


#: DiagnosticStatus levels by name.
DIAGNOSTIC_LEVELS = {"ok": 0, "warn": 1, "error": 2, "stale": 3}

#: ROS 2 type name (``pkg/msg/Type``) → IDL class.
MESSAGE_TYPES: dict[str, type[IdlStruct]] = {
    "builtin_interfaces/msg/Time": Time,
    "std_msgs/msg/Header": Header,
    "sensor_msgs/msg/JointState": JointState,
    "geometry_msgs/msg/Point": Point,
    "geometry_msgs/msg/PointStamped": PointStamped,
    "geometry_msgs/msg/Quaternion": Quaternion,
    "geometry_msgs/msg/Pose": Pose,
    "geometry_msgs/msg/PoseStamped": PoseStamped,
    "std_msgs/msg/MultiArrayDimension": MultiArrayDimension,
    "std_msgs/msg/MultiArrayLayout": MultiArrayLayout,
    "std_msgs/msg/Float64MultiArray": Float64MultiArray,
    "diagnostic_msgs/msg/KeyValue": KeyValue,
    "diagnostic_msgs/msg/DiagnosticStatus": DiagnosticStatus,
    "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
}


def to_cdr(msg: IdlStruct) -> bytes:
    """Classic (XCDR1) little-endian CDR with its encapsulation header, as rmw writes it."""
    return bytes(msg.serialize(endianness=Endianness.Little, use_version_2=False))


def from_cdr(cls: type[IdlStruct], data: bytes) -> Any:
    """Decode a CDR payload (with header) into an instance of ``cls``."""
    return cls.deserialize(data)


def stamp(t: float) -> Time:
    """``Time`` of ``t`` seconds (non-negative) [s]."""
    sec = math.floor(t)
    nanosec = min(round((t - sec) * 1e9), 999_999_999)
    return Time(sec=int(sec), nanosec=int(nanosec))


def stamp_seconds(time: Time) -> float:
    """Seconds [s] of a ``Time``."""
    return time.sec + time.nanosec * 1e-9


def stamp_label(time: Time) -> str:
    """``"sec.nanosec"`` of a stamp: the label that pairs a command with its sample."""
    return f"{time.sec}.{time.nanosec:09d}"


def header(t: float, frame_id: str = "") -> Header:
    """A ``Header`` stamped ``t`` [s]."""
    return Header(stamp=stamp(t), frame_id=frame_id)


def float64_multi_array(values: np.ndarray | list[float], label: str = "") -> Float64MultiArray:
    """A one-dimensional ``Float64MultiArray`` of ``values`` (one labelled dimension)."""
    data = [float(v) for v in np.asarray(values, dtype=float).ravel()]
    dims = [MultiArrayDimension(label=label, size=len(data), stride=len(data))] if label else []
    return Float64MultiArray(layout=MultiArrayLayout(dim=dims, data_offset=0), data=data)

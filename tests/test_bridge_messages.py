"""The bridge's ROS 2 messages, byte for byte against rosbags (an independent serializer)."""

from __future__ import annotations

import math
from typing import Any

import pytest

pytest.importorskip("cyclonedds")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

from dmfftc.bridge import messages as m  # noqa: E402
from dmfftc.bridge.wire import LOOPBACK_XML, dds_topic, domain_id, use_loopback  # noqa: E402
from dmfftc.errors import ConfigError  # noqa: E402

STORE = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_HUMBLE)
T = STORE.types


def _ros(msg: Any) -> Any:
    """The same message as a rosbags object, built field by field from the IDL one."""
    name = next(k for k, v in m.MESSAGE_TYPES.items() if isinstance(msg, v))
    cls = T[name]
    kwargs = {}
    for key in msg.__dataclass_fields__:
        value = getattr(msg, key)
        if isinstance(value, list):
            if value and hasattr(value[0], "__dataclass_fields__"):
                value = [_ros(v) for v in value]
            elif key in ("position", "velocity", "effort", "data"):
                import numpy as np

                value = np.array(value, dtype=np.float64)
        elif hasattr(value, "__dataclass_fields__"):
            value = _ros(value)
        kwargs[key] = value
    return cls(**kwargs)


def _samples() -> list[Any]:
    h = m.header(12.25, "base_link")
    return [
        m.Time(sec=3, nanosec=999_999_999),
        h,
        m.Header(),
        m.JointState(
            header=h,
            name=["joint_2", "joint_1", "jöint_ünicode"],
            position=[0.1, -2.5, math.pi],
            velocity=[],
            effort=[1.0, 2.0, 3.0],
        ),
        m.JointState(),
        m.Point(x=1.0, y=-2.0, z=1e-300),
        m.PointStamped(header=h, point=m.Point(0.3, 0.2, 0.1)),
        m.Quaternion(0.0, 0.0, 0.7071067811865476, 0.7071067811865476),
        m.Pose(),
        m.PoseStamped(header=h, pose=m.Pose(m.Point(1, 2, 3), m.Quaternion(0.5, 0.5, 0.5, 0.5))),
        m.MultiArrayDimension("joints", 6, 6),
        m.MultiArrayLayout(
            dim=[m.MultiArrayDimension("a", 2, 6), m.MultiArrayDimension("b", 3, 3)]
        ),
        m.float64_multi_array([0.1, -0.2, 0.0, 1e9, -0.0, 7.0]),
        m.float64_multi_array([1.0, 2.0], label="joints"),
        m.Float64MultiArray(),
        m.KeyValue("state", "tracking"),
        m.DiagnosticStatus(level=2, name="dmfftc", message="m", hardware_id="hw", values=[]),
        m.DiagnosticArray(
            header=h,
            status=[
                m.DiagnosticStatus(
                    level=1,
                    name="a",
                    message="x",
                    values=[m.KeyValue("k", "v"), m.KeyValue("", "")],
                ),
                m.DiagnosticStatus(level=3, name="b"),
            ],
        ),
    ]


def test_every_bridge_type_is_sampled() -> None:
    assert {type(s) for s in _samples()} == set(m.MESSAGE_TYPES.values())


@pytest.mark.parametrize("msg", _samples(), ids=lambda s: type(s).__name__)
def test_cdr_matches_rosbags_byte_for_byte(msg: Any) -> None:
    name = next(k for k, v in m.MESSAGE_TYPES.items() if isinstance(msg, v))
    ours = m.to_cdr(msg)
    theirs = bytes(STORE.serialize_cdr(_ros(msg), name))
    assert ours == theirs
    assert ours[:4] == b"\x00\x01\x00\x00"  # CDR_LE encapsulation
    # and both read each other's bytes back
    assert m.from_cdr(type(msg), theirs) == msg
    assert bytes(STORE.serialize_cdr(STORE.deserialize_cdr(ours, name), name)) == ours


@pytest.mark.parametrize("name", sorted(m.MESSAGE_TYPES))
def test_dds_type_names_follow_rmw(name: str) -> None:
    pkg, _, typ = name.split("/")
    assert m.MESSAGE_TYPES[name].__idl_typename__ == f"{pkg}::msg::dds_::{typ}_"


def test_stamps_round_trip_within_a_nanosecond() -> None:
    for t in (0.0, 1.5, 12345.999999999, 1.0 - 1e-12):
        assert abs(m.stamp_seconds(m.stamp(t)) - t) <= 1e-9


def test_topic_names_and_domain(monkeypatch: pytest.MonkeyPatch) -> None:
    assert dds_topic("/joint_states") == "rt/joint_states"
    assert dds_topic("/arm_controller/commands") == "rt/arm_controller/commands"
    for bad in ("", "/", "a b", "/a//b", "/a/"):
        with pytest.raises(ConfigError, match="topic"):
            dds_topic(bad)
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    assert domain_id() == 0
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert domain_id() == 42
    monkeypatch.setenv("ROS_DOMAIN_ID", "300")
    with pytest.raises(ConfigError, match="ROS_DOMAIN_ID"):
        domain_id()


def test_loopback_config_is_the_checked_one_and_is_kept_if_user_set() -> None:
    text = LOOPBACK_XML.read_text()
    assert '<NetworkInterface address="127.0.0.1"/>' in text
    assert "<AllowMulticast>false</AllowMulticast>" in text
    assert '<Peer address="127.0.0.1"/>' in text
    env: dict[str, str] = {}
    assert use_loopback(env) == LOOPBACK_XML.resolve().as_uri()
    env = {"CYCLONEDDS_URI": "file:///mine.xml"}
    assert use_loopback(env) == "file:///mine.xml"

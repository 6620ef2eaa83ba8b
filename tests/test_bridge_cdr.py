"""The bridge's pre-built CDR codecs against two independent ROS 2 serializers.

Encoders: byte for byte equal to ``rosbags.serialize_cdr`` (and to the IDL classes);
their bytes decoded by ``mcap-ros2-support`` give the values back. Decoders: read what
rosbags and mcap-ros2-support write, for any names order, frame id and array lengths.
One round trip over DDS (loopback) checks the raw take and write.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np
import pytest

pytest.importorskip("cyclonedds")
rosbags_typesys = pytest.importorskip("rosbags.typesys")
mcap_dynamic = pytest.importorskip("mcap_ros2._dynamic")

from dmfftc.bridge import cdr  # noqa: E402
from dmfftc.bridge import messages as m  # noqa: E402
from dmfftc.recording import MSGDEFS  # noqa: E402

STORE = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_HUMBLE)
T = STORE.types

_ALPHABET = [chr(c) for c in range(33, 127)] + list("äöüßéñøåçıłŋ_ ")


def _text(rng: np.random.Generator, lo: int, hi: int) -> str:
    """A random string of lo … hi characters (ASCII and a few non-ASCII ones, no NUL)."""
    return "".join(rng.choice(_ALPHABET, size=int(rng.integers(lo, hi + 1))))


def _floats(rng: np.random.Generator, n: int) -> list[float]:
    """n finite float64 of every magnitude and sign (and zeros)."""
    x = rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, size=n)
    x[rng.random(n) < 0.1] = 0.0
    return x.tolist()


SEEDS = range(40)


def _time(sec: int, nanosec: int) -> Any:
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def _header(sec: int, nanosec: int, frame: str) -> Any:
    return T["std_msgs/msg/Header"](stamp=_time(sec, nanosec), frame_id=frame)


def _ros_command(values: np.ndarray, label: str) -> bytes:
    dim = T["std_msgs/msg/MultiArrayDimension"]
    dims = [dim(label=label, size=len(values), stride=len(values))] if label else []
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0)
    msg = T["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.asarray(values, float))
    return bytes(STORE.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))


def _mcap(name: str) -> Any:
    return mcap_dynamic.generate_dynamic(name, MSGDEFS[name])[name]


@pytest.mark.parametrize("seed", SEEDS)
def test_command_encoder_matches_rosbags_byte_for_byte(seed: int) -> None:
    rng = np.random.default_rng(seed)
    values = _floats(rng, int(rng.integers(0, 10)))
    label = "" if seed % 4 == 0 else _text(rng, 1, 25)
    v = np.array(values, dtype=float)
    enc = cdr.CommandEncoder(len(v))
    ours = bytes(enc.encode(v, label))
    assert ours == _ros_command(v, label)
    assert ours == m.to_cdr(m.float64_multi_array(v, label=label))
    assert len(ours) % 4 == 0  # what the DDS writer wants
    decoded = _mcap("std_msgs/msg/Float64MultiArray")(ours)
    assert list(decoded.data) == values
    assert [d.label for d in decoded.layout.dim] == ([label] if label else [])
    got_label, got = cdr.decode_command(ours)
    assert got_label == label and got.tolist() == values


def test_command_encoder_reuses_its_buffer_per_label_length() -> None:
    enc = cdr.CommandEncoder(6)
    a = enc.encode(np.arange(6.0), "1797441656.000000001")
    b = enc.encode(np.ones(6), "1797441656.000000002")
    assert a.obj is b.obj  # the same buffer: no allocation per command
    assert bytes(b) == _ros_command(np.ones(6), "1797441656.000000002")
    assert bytes(enc.encode(np.ones(6), "")) == _ros_command(np.ones(6), "")


@pytest.mark.parametrize("seed", SEEDS)
def test_point_encoder_and_decoder_match_rosbags(seed: int) -> None:
    rng = np.random.default_rng(seed)
    frame = _text(rng, 0, 20)
    sec, nanosec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 999_999_999))
    xyz = _floats(rng, 3)
    point = T["geometry_msgs/msg/Point"](x=xyz[0], y=xyz[1], z=xyz[2])
    ros = T["geometry_msgs/msg/PointStamped"](header=_header(sec, nanosec, frame), point=point)
    theirs = bytes(STORE.serialize_cdr(ros, "geometry_msgs/msg/PointStamped"))
    assert bytes(cdr.PointEncoder(frame).encode(sec, nanosec, np.array(xyz))) == theirs
    s, ns, p = cdr.decode_point(theirs)
    assert (s, ns) == (sec, nanosec) and p.tolist() == xyz
    # a PoseStamped: its position is read the same way
    quat = T["geometry_msgs/msg/Quaternion"](x=0.5, y=-0.5, z=0.5, w=0.5)
    pose = T["geometry_msgs/msg/Pose"](position=point, orientation=quat)
    ros_pose = T["geometry_msgs/msg/PoseStamped"](header=_header(sec, nanosec, frame), pose=pose)
    pose_bytes = bytes(STORE.serialize_cdr(ros_pose, "geometry_msgs/msg/PoseStamped"))
    s, ns, p = cdr.decode_point(pose_bytes)
    assert (s, ns) == (sec, nanosec) and p.tolist() == xyz


@pytest.mark.parametrize("seed", SEEDS)
def test_joint_state_decoder_reads_rosbags_and_mcap_bytes_by_name(seed: int) -> None:
    rng = np.random.default_rng(seed)
    names = list(dict.fromkeys(_text(rng, 1, 12) for _ in range(int(rng.integers(1, 9)))))
    n = len(names)
    frame = _text(rng, 0, 15)
    position = _floats(rng, n)
    velocity = _floats(rng, int(rng.integers(0, n + 1)))
    wanted = [names[i] for i in rng.permutation(n)[: int(rng.integers(1, n + 1))]]
    ros = T["sensor_msgs/msg/JointState"](
        header=_header(7, 123, frame),
        name=names,
        position=np.array(position),
        velocity=np.array(velocity),
        effort=np.array([]),
    )
    theirs = bytes(STORE.serialize_cdr(ros, "sensor_msgs/msg/JointState"))
    dec = cdr.JointStateDecoder(wanted)
    expected = [position[names.index(j)] for j in wanted]
    for _ in range(2):  # parsed, then from the cache of the names
        sec, nanosec, theta = dec.decode(theirs)
        assert (sec, nanosec) == (7, 123)
        assert theta is not None and theta.tolist() == expected
    via_mcap = mcap_dynamic.serialize_dynamic(
        "sensor_msgs/msg/JointState", MSGDEFS["sensor_msgs/msg/JointState"]
    )["sensor_msgs/msg/JointState"](
        {
            "header": {"stamp": {"sec": 7, "nanosec": 123}, "frame_id": frame},
            "name": names,
            "position": position,
            "velocity": velocity,
            "effort": [],
        }
    )
    assert dec.decode(bytes(via_mcap))[2].tolist() == expected  # type: ignore[union-attr]


def test_joint_state_decoder_refuses_missing_joints_and_short_positions() -> None:
    dec = cdr.JointStateDecoder(["a", "b"])
    ok = m.to_cdr(m.JointState(m.header(1.0), ["b", "a"], [2.0, 1.0]))
    missing = m.to_cdr(m.JointState(m.header(1.0), ["b", "c"], [2.0, 1.0]))
    short = m.to_cdr(m.JointState(m.header(1.0), ["b", "a"], [2.0]))
    assert dec.decode(ok)[2].tolist() == [1.0, 2.0]  # type: ignore[union-attr]
    assert dec.decode(missing)[2] is None
    assert dec.decode(short)[2] is None
    assert dec.decode(ok)[2].tolist() == [1.0, 2.0]  # type: ignore[union-attr]
    with pytest.raises((ValueError, Exception)):
        dec.decode(ok[:20])  # truncated: an error the node turns into a refusal


def test_the_take_mask_is_every_sample_state() -> None:
    from cyclonedds.core import InstanceState, SampleState, ViewState

    expected = SampleState.Any | ViewState.Any | InstanceState.Any
    assert expected == cdr._ANY


def test_raw_write_and_take_over_loopback_dds(monkeypatch: pytest.MonkeyPatch) -> None:
    """A raw command is read by an IDL reader; an IDL sample is taken raw (loopback)."""
    from dmfftc.bridge.wire import LOOPBACK_XML, Endpoints

    monkeypatch.setenv("CYCLONEDDS_URI", LOOPBACK_XML.resolve().as_uri())
    monkeypatch.setenv("ROS_DOMAIN_ID", str(220 + os.getpid() % 12))
    ep = Endpoints()
    w = ep.writer("/cdr_test/commands", m.Float64MultiArray)
    r_idl = ep.reader("/cdr_test/commands", m.Float64MultiArray, reliable=True, depth=10)
    r_raw = ep.reader("/cdr_test/commands", m.Float64MultiArray, reliable=True, depth=10)
    end = time.monotonic() + 10
    while len(w.get_matched_subscriptions()) < 2 and time.monotonic() < end:
        time.sleep(0.01)
    values = np.array([0.5, -1.0, math.pi])
    cdr.write_raw(w, cdr.CommandEncoder(3).encode(values, "12.000000034"))
    w.write(m.float64_multi_array(values * 2, label="13.000000000"))
    got_idl: list[Any] = []
    got_raw: list[tuple[bytes, Any]] = []
    while (len(got_idl) < 2 or len(got_raw) < 2) and time.monotonic() < end:
        got_idl += [s for s in r_idl.take(N=8) if hasattr(s, "data")]
        got_raw += cdr.take(r_raw, 8)
        time.sleep(0.005)
    assert [list(s.data) for s in got_idl] == [values.tolist(), (2 * values).tolist()]
    assert got_idl[0].layout.dim[0].label == "12.000000034"
    assert [cdr.decode_command(b)[1].tolist() for b, _ in got_raw] == [
        values.tolist(),
        (2 * values).tolist(),
    ]
    assert all(info.source_timestamp > 0 for _, info in got_raw)

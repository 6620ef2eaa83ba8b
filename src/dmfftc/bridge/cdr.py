"""Pre-built CDR codecs for the bridge's hot path: no IDL objects per message.

The cyclonedds IDL classes (:mod:`dmfftc.bridge.messages`) build a Python object tree
for every sample read and serialise one for every sample written: tens of microseconds
per message in Python. The node's loop instead takes the raw payload of the newest
sample (:func:`take_newest`), reads the few fields it needs with ``struct`` and
``numpy.frombuffer`` at offsets computed once per layout, and writes each command
with ``struct.pack_into`` into a buffer built once per label length
(:class:`CommandEncoder`, :class:`PointEncoder`), handed to the DDS as it is
(:func:`write_raw`).

The wire format is ROS 2's: classic (XCDR1) little-endian CDR after the 4-byte
encapsulation header ``00 01 00 00``; alignment counts from the end of that header.
A payload in any other encapsulation (big endian, XCDR2) is decoded by the IDL class
instead (:func:`decode_slow`), so nothing valid is refused. ``tests/test_bridge_cdr.py``
checks every encoder byte for byte and every decoder against ``rosbags`` (an
independent ROS 2 serializer) and ``mcap-ros2-support``.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

__all__ = [
    "CDR_LE",
    "CommandEncoder",
    "JointStateDecoder",
    "PointEncoder",
    "decode_command",
    "decode_point",
    "decode_slow",
    "stamp_label_of",
    "take",
    "take_newest",
    "write_raw",
]

#: The encapsulation header of little-endian classic CDR (what rmw writes on x86/ARM).
CDR_LE = b"\x00\x01\x00\x00"

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time: int32 sec, uint32 nanosec
_XYZ = struct.Struct("<3d")
_ANY = 127  # SampleState.Any | ViewState.Any | InstanceState.Any (checked in the tests)


def _align(off: int, n: int) -> int:
    """``off`` (an offset in the buffer, header included) aligned to ``n`` in the payload."""
    return 4 + ((off - 4 + n - 1) & ~(n - 1))


def _header_end(buf: bytes) -> int:
    """Offset just past ``std_msgs/Header`` (stamp and frame_id) at the payload's start."""
    (length,) = _U32.unpack_from(buf, 12)
    return 16 + length


def stamp_label_of(sec: int, nanosec: int) -> str:
    """``"sec.nanosec"`` (see :func:`dmfftc.bridge.messages.stamp_label`)."""
    return f"{sec}.{nanosec:09d}"


# --------------------------------------------------------------------------- reading
def take(reader: Any, n: int = 16) -> list[tuple[bytes, Any]]:
    """Take up to ``n`` queued samples of ``reader`` raw: ``[(CDR payload, SampleInfo)]``.

    Oldest first; invalid samples (a writer going away) are dropped.
    """
    from cyclonedds._clayer import ddspy_take

    ret = ddspy_take(reader._ref, _ANY, n)
    if isinstance(ret, int):  # a DDS error code
        from cyclonedds.core import DDSException

        raise DDSException(ret, f"Occurred while taking data in {reader!r}")
    return [(data, info) for data, info in ret if info.valid_data]


def take_newest(reader: Any) -> tuple[bytes | None, Any, int]:
    """Take every queued sample of ``reader`` (raw CDR); return the newest valid one.

    Returns:
        ``(payload or None, its SampleInfo or None, how many valid samples were
        taken)``. With a keep-last-1 reader this is one take of one sample.
    """
    got = take(reader)
    if not got:
        return None, None, 0
    data, info = got[-1]
    return data, info, len(got)


def decode_slow(cls: Any, buf: bytes) -> Any:
    """Decode ``buf`` with the IDL class (any encapsulation)."""
    return cls.deserialize(buf)


class JointStateDecoder:
    """``sensor_msgs/JointState`` → (stamp, the configured joints' angles) without objects.

    Joints are matched by name: the index of each configured joint in the message is
    computed once per distinct name list (the names' raw bytes are the cache key).

    Args:
        joints: the configured joint names, in the command order.
    """

    def __init__(self, joints: tuple[str, ...] | list[str]) -> None:
        self.joints = tuple(joints)
        self._index: dict[bytes, tuple[np.ndarray, int] | None] = {}
        self._last_key = b"\xff"  # never a names section (those start with a count)
        self._last_entry: tuple[np.ndarray, int] | None = None

    def _names(self, buf: bytes, off: int) -> tuple[list[str], int]:
        (count,) = _U32.unpack_from(buf, off)
        off += 4
        names = []
        for _ in range(count):
            off = _align(off, 4)
            (length,) = _U32.unpack_from(buf, off)
            names.append(bytes(buf[off + 4 : off + 3 + length]).decode("utf-8"))
            off += 4 + length
        return names, off

    def decode(self, buf: bytes) -> tuple[int, int, np.ndarray | None]:
        """``(sec, nanosec, θ or None)``: ``None`` when a configured joint is missing or
        ``position`` does not have one value per name.

        Raises:
            struct.error, ValueError: a truncated or malformed payload (or not LE CDR:
                check ``buf[:4] == CDR_LE`` first).
        """
        sec, nanosec = _STAMP.unpack_from(buf, 4)
        start = _align(_header_end(buf), 4)
        last = self._last_key
        end = start + len(last)
        if buf[start:end] == last:  # the same names as the last message: no parsing
            entry = self._last_entry
        else:
            names, end = self._names(buf, start)
            key = bytes(buf[start:end])
            if key not in self._index:
                where = {name: i for i, name in enumerate(names)}
                missing = [j for j in self.joints if j not in where]
                self._index[key] = (
                    None
                    if missing
                    else (np.array([where[j] for j in self.joints], dtype=np.intp), len(names))
                )
            entry = self._index[key]
            self._last_key, self._last_entry = key, entry
        if entry is None:
            return sec, nanosec, None
        idx, n_names = entry
        off = _align(end, 4)
        (count,) = _U32.unpack_from(buf, off)
        if count != n_names:
            return sec, nanosec, None
        off = _align(off + 4, 8)
        position = np.frombuffer(buf, dtype="<f8", count=count, offset=off)
        return sec, nanosec, position.take(idx)


def decode_point(buf: bytes) -> tuple[int, int, np.ndarray]:
    """``geometry_msgs/PointStamped`` or ``PoseStamped`` → ``(sec, nanosec, xyz [m])``.

    Both start with the header and three float64 (the point, the pose's position).
    """
    sec, nanosec = _STAMP.unpack_from(buf, 4)
    off = _align(_header_end(buf), 8)
    return sec, nanosec, np.array(_XYZ.unpack_from(buf, off))


def decode_command(buf: bytes) -> tuple[str, np.ndarray]:
    """``std_msgs/Float64MultiArray`` → ``(the first dimension's label or "", data)``."""
    (dims,) = _U32.unpack_from(buf, 4)
    off = 8
    label = ""
    for d in range(dims):
        off = _align(off, 4)
        (length,) = _U32.unpack_from(buf, off)
        if d == 0:
            label = bytes(buf[off + 4 : off + 3 + length]).decode("utf-8")
        off = _align(off + 4 + length, 4) + 8  # size, stride
    off += 4  # data_offset
    (count,) = _U32.unpack_from(buf, off)
    if count == 0:  # no values and no padding
        return label, np.zeros(0)
    off = _align(off + 4, 8)
    return label, np.frombuffer(buf, dtype="<f8", count=count, offset=off).copy()


# --------------------------------------------------------------------------- writing
def write_raw(writer: Any, payload: bytes | bytearray | memoryview) -> None:
    """Hand a CDR payload (header included, length a multiple of 4) to ``writer``."""
    from cyclonedds._clayer import ddspy_write

    ret = ddspy_write(writer._ref, payload)
    if ret < 0:
        from cyclonedds.core import DDSException

        raise DDSException(ret, f"Occurred while writing sample in {writer!r}")


class CommandEncoder:
    """``std_msgs/Float64MultiArray`` of n values with one labelled dimension (or none).

    One buffer and one ``struct.Struct`` per label length, built on first use; each
    :meth:`encode` packs into it (the returned view is valid until the next call).

    Args:
        n: values per command.
    """

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self._layouts: dict[int, tuple[struct.Struct, bytearray, memoryview]] = {}

    def _layout(self, label_len: int) -> tuple[struct.Struct, bytearray, memoryview]:
        n = self.n
        # an empty float64 sequence has no alignment padding (as rosbags and rmw write it)
        if label_len == 0:  # no dimension: dim count 0, data_offset, data count, values
            fmt = f"<4sIII{_pad(16, 8) if n else 0}x{n}d"
        else:
            body = 4 + 4 + label_len + 1  # dim count, string length, bytes + NUL
            pad4 = (-body) % 4
            head = 4 + body + pad4 + 8 + 4 + 4  # + size, stride, data_offset, data count
            fmt = f"<4sII{label_len + 1}s{pad4}xIIII{_pad(head, 8) if n else 0}x{n}d"
        s = struct.Struct(fmt)
        buf = bytearray(s.size)
        layout = (s, buf, memoryview(buf))
        self._layouts[label_len] = layout
        return layout

    def encode(self, values: np.ndarray, label: str = "") -> memoryview:
        """The payload of ``values`` (n floats) labelled ``label`` (ASCII)."""
        raw = label.encode("utf-8")
        layout = self._layouts.get(len(raw)) or self._layout(len(raw))
        s, buf, view = layout
        n = self.n
        if raw:
            s.pack_into(buf, 0, CDR_LE, 1, len(raw) + 1, raw, n, n, 0, n, *values.tolist())
        else:
            s.pack_into(buf, 0, CDR_LE, 0, 0, n, *values.tolist())
        return view


def _pad(offset: int, n: int) -> int:
    """Padding after ``offset`` bytes (header included) to align the payload to ``n``."""
    return (-(offset - 4)) % n


class PointEncoder:
    """``geometry_msgs/PointStamped`` with a fixed ``frame_id`` into one reused buffer.

    Args:
        frame_id: the header's frame.
    """

    def __init__(self, frame_id: str = "") -> None:
        raw = frame_id.encode("utf-8")
        head = 4 + 8 + 4 + len(raw) + 1
        self._struct = struct.Struct(f"<4siII{len(raw) + 1}s{_pad(head, 8)}x3d")
        self._frame = raw
        self._buf = bytearray(self._struct.size)
        self._view = memoryview(self._buf)

    def encode(self, sec: int, nanosec: int, xyz: np.ndarray) -> memoryview:
        """The payload stamped ``sec.nanosec`` at ``xyz`` [m] (valid until the next call)."""
        x, y, z = xyz.tolist()
        self._struct.pack_into(
            self._buf, 0, CDR_LE, sec, nanosec, len(self._frame) + 1, self._frame, x, y, z
        )
        return self._view

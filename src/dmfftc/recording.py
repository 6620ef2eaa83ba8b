"""MCAP recordings of ROS 2 messages (``--record FILE.mcap`` on ``run`` and ``ros2``).

The file has the ``ros2`` profile: each channel's schema is the ROS 2 message
definition (``ros2msg``, dependencies appended as ``MSG:`` sections, as rosbag2
writes them) and each message is its classic CDR payload, the very bytes the bridge
sends on the wire (:func:`dmfftc.bridge.messages.to_cdr`). Foxglove and ``ros2 bag``
open it; ``mcap-ros2-support`` decodes it (the tests do, independently).

Topics: ``/joint_states`` (``sensor_msgs/JointState``: what the controller saw),
``/end_effector`` and ``/dmfftc/desired`` (``geometry_msgs/PointStamped``),
``/<controller>/commands`` (``std_msgs/Float64MultiArray``), ``/diagnostics``
(``diagnostic_msgs/DiagnosticArray``). Log times are the message stamps [ns].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dmfftc.errors import ConfigError

__all__ = ["MSGDEFS", "Recorder", "record_result"]

_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_POINT = "float64 x\nfloat64 y\nfloat64 z\n"


def _with(main: str, *deps: tuple[str, str]) -> str:
    sep = "=" * 80
    return main + "".join(f"{sep}\nMSG: {name}\n{text}" for name, text in deps)


#: ROS 2 message definitions (``ros2msg``) of the recorded types.
MSGDEFS: dict[str, str] = {
    "sensor_msgs/msg/JointState": _with(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\n",
        ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME),
    ),
    "geometry_msgs/msg/PointStamped": _with(
        "std_msgs/Header header\ngeometry_msgs/Point point\n",
        ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME),
        ("geometry_msgs/Point", _POINT),
    ),
    "std_msgs/msg/Float64MultiArray": _with(
        "std_msgs/MultiArrayLayout layout\nfloat64[] data\n",
        ("std_msgs/MultiArrayLayout", "std_msgs/MultiArrayDimension[] dim\nuint32 data_offset\n"),
        ("std_msgs/MultiArrayDimension", "string label\nuint32 size\nuint32 stride\n"),
    ),
    "diagnostic_msgs/msg/DiagnosticArray": _with(
        "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status\n",
        ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME),
        (
            "diagnostic_msgs/DiagnosticStatus",
            "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\n"
            "string message\nstring hardware_id\ndiagnostic_msgs/KeyValue[] values\n",
        ),
        ("diagnostic_msgs/KeyValue", "string key\nstring value\n"),
    ),
}


class Recorder:
    """Writes the bridge's messages to an MCAP file.

    Args:
        path: the ``.mcap`` file (written atomically: ``path.tmp`` renamed on close).
        joints: joint names, in the command order.
        controller: commands are recorded on ``/<controller>/commands``.

    Raises:
        ConfigError: ``path`` is not a ``.mcap`` file name or its folder does not exist.
    """

    def __init__(
        self, path: str | Path, joints: Sequence[str], controller: str = "dmfftc_controller"
    ) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        if self.path.suffix != ".mcap":
            raise ConfigError(f"--record must name a .mcap file, got '{self.path}'")
        if not self.path.parent.is_dir():
            raise ConfigError(f"--record: folder '{self.path.parent}' does not exist")
        self.joints = list(joints)
        self._tmp = self.path.with_name(self.path.name + ".tmp")
        self._file = self._tmp.open("wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="dmfftc")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self.commands_topic = f"/{controller}/commands"

    def _channel(self, topic: str, typename: str) -> int:
        if topic not in self._channels:
            if typename not in self._schemas:
                self._schemas[typename] = self._writer.register_schema(
                    name=typename, encoding="ros2msg", data=MSGDEFS[typename].encode()
                )
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=self._schemas[typename]
            )
        return self._channels[topic]

    def write(self, topic: str, typename: str, message: Any, t: float) -> None:
        """Record ``message`` (a :mod:`dmfftc.bridge.messages` object) at time ``t`` [s]."""
        from dmfftc.bridge.messages import to_cdr

        ns = max(0, round(t * 1e9))
        self._writer.add_message(
            self._channel(topic, typename), log_time=ns, data=to_cdr(message), publish_time=ns
        )

    def joint_state(self, t: float, theta: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """Joint angles [rad] (and speeds [rad/s]) at ``t`` [s]."""
        from dmfftc.bridge import messages as m

        js = m.JointState(
            header=m.header(t),
            name=self.joints,
            position=[float(x) for x in theta],
            velocity=[] if velocity is None else [float(x) for x in velocity],
        )
        self.write("/joint_states", "sensor_msgs/msg/JointState", js, t)

    def point(self, topic: str, t: float, p: np.ndarray, stamp: float | None = None) -> None:
        """A point [m] at ``t`` [s] (its header stamped ``stamp``, default ``t``)."""
        from dmfftc.bridge import messages as m

        ps = m.PointStamped(m.header(t if stamp is None else stamp), m.Point(*map(float, p[:3])))
        self.write(topic, "geometry_msgs/msg/PointStamped", ps, t)

    def command(self, t: float, cmd: np.ndarray) -> None:
        """A joint-velocity command [rad/s] sent at ``t`` [s]."""
        from dmfftc.bridge.messages import float64_multi_array

        self.write(
            self.commands_topic, "std_msgs/msg/Float64MultiArray", float64_multi_array(cmd), t
        )

    def status(self, t: float, array: Any) -> None:
        """A ``DiagnosticArray`` at ``t`` [s]."""
        self.write("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", array, t)

    def close(self) -> None:
        """Finish the file and move it into place."""
        if self._file.closed:
            return
        self._writer.finish()
        self._file.close()
        self._tmp.replace(self.path)


def record_result(
    result: Any, path: str | Path, joints: Sequence[str] | None = None, status_period: float = 0.1
) -> Path:
    """Write a simulation :class:`~dmfftc.result.Result` as an MCAP recording.

    Per sample ``t_k`` (log time ``t_k`` from 0): ``/joint_states`` with the measured
    angles and the command of the gap as velocity, ``/end_effector`` (measured),
    ``/dmfftc/desired`` (r_d), ``/<controller>/commands``; ``/diagnostics`` every
    ``status_period`` [s] with the tracking error and the locked joints.
    """
    from dmfftc.bridge import messages as m

    n = result.theta.shape[1]
    rec = Recorder(path, joints or [f"joint{i + 1}" for i in range(n)])
    theta = result.theta_measured if result.theta_measured is not None else result.theta
    r_meas = result.r_measured if result.r_measured is not None else result.r_e
    next_status = 0.0
    try:
        for k, t in enumerate(result.t):
            t = float(t)
            rec.joint_state(t, theta[k], result.command[k])
            rec.point("/end_effector", t, r_meas[k])
            rec.point("/dmfftc/desired", t, result.r_d[k])
            rec.command(t, result.command[k])
            if t >= next_status - 1e-12:
                err = float(np.linalg.norm(result.r_e[k][:3] - result.r_d[k][:3]))
                locked = [int(j) + 1 for j in np.flatnonzero(result.locked[k])]
                status = m.DiagnosticStatus(
                    level=0 if math.isfinite(err) else 2,
                    name="dmfftc",
                    message="tracking",
                    values=[
                        m.KeyValue("tracking_error_mm", repr(1e3 * err)),
                        m.KeyValue("locked_joints", ",".join(map(str, locked))),
                    ],
                )
                rec.status(t, m.DiagnosticArray(header=m.header(t), status=[status]))
                next_status += status_period
    finally:
        rec.close()
    return Path(path)

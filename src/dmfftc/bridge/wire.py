"""ROS 2 conventions on the DDS wire: topic names, QoS, domain and the loopback config.

* A ROS 2 topic ``/joint_states`` is the DDS topic ``rt/joint_states``
  (:func:`dds_topic`).
* Measurements are read best effort (a best-effort reader matches best-effort and
  reliable writers alike: sensor-data QoS); commands, status and events are written
  reliable (ros2_control's command subscriber uses the reliable system default).
* The DDS domain is ``ROS_DOMAIN_ID`` (default 0).
* Every test, benchmark and demo here runs Cyclone DDS on the loopback interface
  only: :func:`use_loopback` points ``CYCLONEDDS_URI`` at the package's
  ``loopback.xml`` unless the user has set one.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from dmfftc.errors import ConfigError

__all__ = [
    "LOOPBACK_XML",
    "Endpoints",
    "dds_topic",
    "domain_id",
    "measurement_qos",
    "reliable_qos",
    "set_realtime",
    "use_loopback",
]

#: Cyclone DDS configuration: interface 127.0.0.1, no multicast, localhost as the one peer.
LOOPBACK_XML = Path(__file__).with_name("loopback.xml")


def use_loopback(environ: dict[str, str] | None = None) -> str:
    """Set ``CYCLONEDDS_URI`` to :data:`LOOPBACK_XML` unless already set; return its value.

    Call before the first DDS participant is created (Cyclone reads it then).
    """
    env = os.environ if environ is None else environ
    if not env.get("CYCLONEDDS_URI"):
        env["CYCLONEDDS_URI"] = LOOPBACK_XML.resolve().as_uri()
    return env["CYCLONEDDS_URI"]


def domain_id() -> int:
    """The DDS domain: ``ROS_DOMAIN_ID`` (0 … 232, default 0).

    Raises:
        ConfigError: ``ROS_DOMAIN_ID`` is not an integer in range.
    """
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 232:
        raise ConfigError(f"ROS_DOMAIN_ID must be an integer 0 … 232, got {text!r}; unset it for 0")
    return value


def dds_topic(ros_topic: str) -> str:
    """The DDS topic of a ROS 2 topic: ``/a/b`` → ``rt/a/b``.

    Raises:
        ConfigError: an empty name, or one with spaces or ``//``.
    """
    name = ros_topic.strip()
    if not name or name == "/" or " " in name or "//" in name or name.endswith("/"):
        raise ConfigError(f"topic names look like '/joint_states', got {ros_topic!r}")
    return "rt/" + name.lstrip("/")


def measurement_qos(depth: int = 1) -> Any:
    """Sensor-data QoS: best effort, keep last ``depth``, volatile."""
    from cyclonedds.core import Policy, Qos

    return Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(depth))


def reliable_qos(depth: int = 10) -> Any:
    """ROS 2's default QoS: reliable, keep last ``depth``, volatile."""
    from cyclonedds.core import Policy, Qos
    from cyclonedds.util import duration

    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(depth)
    )


def set_realtime(priority: int) -> None:
    """Run the calling thread, and the threads it starts later, SCHED_FIFO at ``priority``.

    What ros2_control does for its update loop: on a loaded host the loop then waits for
    no ordinary process. Call it before the DDS participant is created, so that Cyclone's
    receive threads inherit it. ``0`` does nothing.

    Raises:
        ConfigError: ``priority`` not in 0 … 99, or the host refuses (no permission).
    """
    if priority == 0:
        return
    if not 1 <= priority <= 99:
        raise ConfigError(f"realtime_priority must be 0 (off) or 1 … 99, got {priority!r}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:  # not Linux, or EPERM
        raise ConfigError(
            f"realtime_priority = {priority}: SCHED_FIFO refused ({exc}); it needs root, "
            "CAP_SYS_NICE or an rtprio limit (limits.conf): set 0 to run without"
        ) from None


class Endpoints:
    """One DDS participant and its readers and writers, by ROS 2 topic name.

    Args:
        domain: DDS domain (default: :func:`domain_id`).
    """

    def __init__(self, domain: int | None = None) -> None:
        use_loopback()
        from cyclonedds.domain import DomainParticipant

        self.participant = DomainParticipant(domain_id() if domain is None else domain)
        self._topics: dict[str, Any] = {}

    def _topic(self, name: str, cls: type) -> Any:
        from cyclonedds.topic import Topic

        key = dds_topic(name)
        if key not in self._topics:
            self._topics[key] = Topic(self.participant, key, cls)
        return self._topics[key]

    def reader(self, name: str, cls: type, *, reliable: bool = False, depth: int = 1) -> Any:
        """A reader of ``name`` (best effort unless ``reliable``)."""
        from cyclonedds.sub import DataReader

        qos = reliable_qos(depth) if reliable else measurement_qos(depth)
        return DataReader(self.participant, self._topic(name, cls), qos=qos)

    def writer(self, name: str, cls: type, *, reliable: bool = True, depth: int = 10) -> Any:
        """A writer of ``name`` (reliable unless told otherwise)."""
        from cyclonedds.pub import DataWriter

        qos = reliable_qos(depth) if reliable else measurement_qos(depth)
        return DataWriter(self.participant, self._topic(name, cls), qos=qos)

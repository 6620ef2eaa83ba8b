"""The controller node's configuration file (``dmfftc ros2 CONFIG.toml``).

Keys (every one optional except ``scenario``)::

    scenario = "paper-B"        # name or .toml: controller, estimator, observer settings,
                                # joint limits, theta0-free path; its plant is not used
    rate = 500.0                # expected measurement rate [Hz]: the controller's gap 1/rate
    detect = true               # find locks/degradations online (default: the scenario's)
    joints = ["joint1", ...]    # names in JointState, in the command order (default joint1..n)
    controller = "dmfftc_controller"   # commands go to /<controller>/commands
    measurement_timeout = 0.05  # [s] no JointState or end-effector sample for this long:
                                # command zero and report STALE
    duration = 0.0              # [s] stop this long after babbling (0: run until stopped)
    command_deadline = 0.001    # [s] a command published later than this after its
                                # JointState was written may miss its gap at the robot:
                                # the observer gathers no fault evidence from that gap
                                # (default: half the gap, 0.5/rate; 0: off)
    realtime_priority = 0       # 1 … 99: run the node SCHED_FIFO at this priority (Linux;
                                # needs root or CAP_SYS_NICE); 0: an ordinary process

    [model]                     # optional: the arm's joints and limits from its URDF/MJCF
    file = "arm.urdf"           # (relative to this file); no DH table needed
    end_effector = "tool0"      # a body or site of the model
    offset = [0.0, 0.0, 0.1]    # [m] in that frame
    velocity_limit = 1.0        # [rad/s] for joints the model gives no speed limit

    [topics]
    joint_states = "/joint_states"     # sensor_msgs/JointState (joints matched by name)
    end_effector = "/end_effector"     # geometry_msgs/PointStamped or PoseStamped
    end_effector_type = "point"        # "point" or "pose"
    target = ""                        # PointStamped targets; "" follows the scenario's path
    desired = "/dmfftc/desired"        # the desired point the controller tracks (published)
    status = "/diagnostics"            # diagnostic_msgs/DiagnosticArray, every `status_period`
    events = "/dmfftc/events"          # DiagnosticArray, one status per fault event
    status_period = 0.1                # [s]

A bad file raises :class:`~dmfftc.errors.ConfigError` with a one-line message.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dmfftc.bridge.wire import dds_topic
from dmfftc.errors import ConfigError, DmfftcError

__all__ = ["NodeConfig", "Topics", "load_node_config"]

_TOP = {
    "scenario",
    "rate",
    "detect",
    "joints",
    "controller",
    "measurement_timeout",
    "duration",
    "command_deadline",
    "realtime_priority",
    "topics",
    "model",
}
_MODEL_KEYS = {"file", "end_effector", "offset", "velocity_limit"}
_TOPIC_KEYS = {
    "joint_states",
    "end_effector",
    "end_effector_type",
    "target",
    "desired",
    "status",
    "events",
    "status_period",
}


@dataclass(frozen=True)
class Topics:
    """ROS 2 topic names (with the leading slash) the node uses."""

    joint_states: str = "/joint_states"
    end_effector: str = "/end_effector"
    end_effector_type: str = "point"
    target: str = ""
    desired: str = "/dmfftc/desired"
    status: str = "/diagnostics"
    events: str = "/dmfftc/events"
    status_period: float = 0.1


@dataclass(frozen=True)
class NodeConfig:
    """The validated node configuration (see the module docstring)."""

    scenario: Any
    joints: tuple[str, ...]
    controller: str = "dmfftc_controller"
    measurement_timeout: float = 0.05
    duration: float = 0.0
    topics: Topics = field(default_factory=Topics)
    limits: Any = None  # a dmfftc.JointLimits read from [model] (None: the scenario's robot)
    command_deadline: float | None = None  # [s]; None: half the gap (0.5 * scenario.dt)
    realtime_priority: int = 0  # SCHED_FIFO priority 1 … 99 (0: off)

    @property
    def commands_topic(self) -> str:
        """``/<controller>/commands``."""
        return f"/{self.controller}/commands"


def _number(data: dict[str, Any], key: str, default: float, *, positive: bool = True) -> float:
    value = data.get(key, default)
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or (value <= 0 if positive else value < 0):
        what = "> 0" if positive else ">= 0"
        raise ConfigError(f"{key} must be a number {what}, got {value!r}")
    return float(value)


def load_node_config(path: str | Path) -> NodeConfig:
    """Read and check a node configuration file.

    Raises:
        ConfigError: unreadable TOML, an unknown key, or a bad value (one line).
    """
    from dmfftc.scenario import load_scenario

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"ros2 config '{path}' does not exist") from None
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"ros2 config '{path}' is not valid TOML: {exc}") from None
    unknown = sorted(set(data) - _TOP)
    if unknown:
        raise ConfigError(f"ros2 config: unknown key(s) {unknown}; allowed: {sorted(_TOP)}")
    if "scenario" not in data or not isinstance(data["scenario"], str):
        raise ConfigError('ros2 config needs scenario = "<name or .toml file>"')
    source = data["scenario"]
    if source.endswith(".toml") and not Path(source).is_absolute():
        source = str(path.parent / source)
    try:
        scenario = load_scenario(source)
    except DmfftcError as exc:
        raise ConfigError(f"ros2 config: scenario: {exc}") from None
    rate = _number(data, "rate", 1.0 / scenario.dt)
    detect = data.get("detect", scenario.detect)
    if not isinstance(detect, bool):
        raise ConfigError(f"detect must be true or false, got {detect!r}")
    scenario = scenario.with_overrides(detect=detect)
    if abs(1.0 / rate - scenario.dt) > 1e-12:
        import dataclasses

        scenario = dataclasses.replace(scenario, dt=1.0 / rate)
    limits = _model_limits(data.get("model"), path.parent)
    n = scenario.robot.n if limits is None else limits.n
    default = [f"joint{i + 1}" for i in range(n)] if limits is None else list(limits.names)
    joints = data.get("joints", default)
    if (
        not isinstance(joints, list)
        or len(joints) != n
        or not all(isinstance(j, str) and j for j in joints)
        or len(set(joints)) != n
    ):
        raise ConfigError(
            f"joints must be {n} distinct joint names (the robot has {n}), got {joints!r}"
        )
    controller = data.get("controller", "dmfftc_controller")
    if not isinstance(controller, str) or not controller.strip("/"):
        raise ConfigError(f"controller must be a controller name, got {controller!r}")
    dds_topic(f"/{controller.strip('/')}/commands")
    table = data.get("topics", {})
    if not isinstance(table, dict):
        raise ConfigError("[topics] must be a table")
    unknown = sorted(set(table) - _TOPIC_KEYS)
    if unknown:
        raise ConfigError(f"topics: unknown key(s) {unknown}; allowed: {sorted(_TOPIC_KEYS)}")
    values: dict[str, Any] = {}
    for key in _TOPIC_KEYS - {"end_effector_type", "status_period"}:
        if key in table:
            name = table[key]
            if not isinstance(name, str) or (name and not name.startswith("/")):
                raise ConfigError(f"topics.{key} must be a topic name like '/x', got {name!r}")
            if name:
                dds_topic(name)
            elif key != "target":
                raise ConfigError(f"topics.{key} must not be empty")
            values[key] = name
    kind = table.get("end_effector_type", "point")
    if kind not in ("point", "pose"):
        raise ConfigError(f"topics.end_effector_type must be 'point' or 'pose', got {kind!r}")
    values["end_effector_type"] = kind
    values["status_period"] = _number(table, "status_period", 0.1)
    return NodeConfig(
        scenario=scenario,
        joints=tuple(joints),
        controller=controller.strip("/"),
        measurement_timeout=_number(data, "measurement_timeout", 0.05),
        duration=_number(data, "duration", 0.0, positive=False),
        topics=Topics(**values),
        limits=None if limits is None else _reorder(limits, joints),
        realtime_priority=_priority(data.get("realtime_priority", 0)),
        command_deadline=(
            _number(data, "command_deadline", 0.0, positive=False)
            if "command_deadline" in data
            else None
        ),
    )


def _priority(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 99:
        raise ConfigError(f"realtime_priority must be an integer 0 (off) … 99, got {value!r}")
    return value


def _reorder(limits: Any, joints: list[str]) -> Any:
    """``limits`` in the order of ``joints`` (the model's joints, any order)."""
    from dmfftc.runtime.config import JointLimits

    missing = [j for j in joints if j not in limits.names]
    if missing:
        raise ConfigError(f"joints {missing} are not arm joints of [model]: {list(limits.names)}")
    idx = [limits.names.index(j) for j in joints]
    return JointLimits(joints, limits.lower[idx], limits.upper[idx], limits.velocity[idx])


def _model_limits(table: Any, base: Path) -> Any:
    """``dmfftc.JointLimits`` of the ``[model]`` arm (see :func:`dmfftc.plant.arm.load_arm`)."""
    if table is None:
        return None
    if not isinstance(table, dict):
        raise ConfigError("[model] must be a table with file and end_effector")
    unknown = sorted(set(table) - _MODEL_KEYS)
    if unknown:
        raise ConfigError(f"model: unknown key(s) {unknown}; allowed: {sorted(_MODEL_KEYS)}")
    for key in ("file", "end_effector"):
        if not isinstance(table.get(key), str) or not table[key]:
            raise ConfigError(f'model.{key} must be a string, e.g. file = "arm.urdf"')
    from dmfftc.plant.arm import load_arm
    from dmfftc.runtime.config import JointLimits

    file = Path(table["file"])
    arm = load_arm(
        file if file.is_absolute() else base / file,
        table["end_effector"],
        offset=table.get("offset", (0.0, 0.0, 0.0)),
        velocity_limit=table.get("velocity_limit"),
    )
    return JointLimits(arm.joints, arm.lower, arm.upper, arm.velocity_limit)

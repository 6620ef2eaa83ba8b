"""``dmfftc ros2 CONFIG.toml``: the controller as a ROS 2 node over Cyclone DDS.

Event-driven, as a ros2_control update: each new ``JointState`` (joints matched by
name) and the newest end-effector sample make one ``Measurement`` (stamped with the
messages' header times); the controller turns it into a ``Float64MultiArray`` command
on ``/<controller>/commands`` in the configured joint order, published at once.
Measurement gaps, not the node, set the loop rate.

Safety: with no ``JointState`` or no end-effector sample for ``measurement_timeout``
seconds the node commands zero, says so (``DiagnosticStatus`` level STALE) and holds
until restarted. A ``JointState`` lacking a configured joint, or non-finite, is
refused (zero command, level ERROR). Every command is finite and within the speed
limits (the controller's invariants); locked joints get exactly zero.

Status (``DiagnosticArray`` on ``/diagnostics`` every ``status_period``): level, the
controller state, health reason, tracking error, steps, the median step time. Fault
events (a lock or a degradation found online) go to ``/dmfftc/events`` as they happen.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmfftc.bridge import messages as msg
from dmfftc.bridge.config import NodeConfig
from dmfftc.bridge.control import make_controller, make_target
from dmfftc.bridge.wire import Endpoints
from dmfftc.plant.base import Measurement

__all__ = ["BABBLE_TIMEOUT", "ControllerNode", "NodeStats"]

#: Longest babbling [s] before the node gives up (holding, status ERROR).
BABBLE_TIMEOUT = 10.0

#: Runtime health status → DiagnosticStatus level name.
_LEVEL = {"ok": "ok", "tracking_lost": "warn", "aborted": "error"}


@dataclass
class NodeStats:
    """What the node did."""

    steps: int = 0
    refused: int = 0
    stale: bool = False
    step_seconds: list[float] = field(default_factory=list)
    errors: list[float] = field(default_factory=list)


class ControllerNode:
    """The controller behind ROS 2 topics (see the module docstring).

    Args:
        config: the node configuration.
        recorder: an optional :class:`dmfftc.recording.Recorder` (``--record``).
        controller: the controller to drive (default: built from the scenario).
    """

    def __init__(self, config: NodeConfig, recorder: Any = None, controller: Any = None) -> None:
        self.config = config
        self.recorder = recorder
        self.ctrl = (
            controller
            if controller is not None
            else make_controller(config.scenario, config.limits)
        )
        topics = config.topics
        ep = self.ep = Endpoints()
        ee_type = msg.PointStamped if topics.end_effector_type == "point" else msg.PoseStamped
        self._js = ep.reader(topics.joint_states, msg.JointState, depth=1)
        self._ee = ep.reader(topics.end_effector, ee_type, depth=1)
        self._target = (
            ep.reader(topics.target, msg.PointStamped, depth=1) if topics.target else None
        )
        self._cmd = ep.writer(config.commands_topic, msg.Float64MultiArray)
        self._status = ep.writer(topics.status, msg.DiagnosticArray)
        self._events = ep.writer(topics.events, msg.DiagnosticArray)
        self._desired = ep.writer(topics.desired, msg.PointStamped, reliable=False)
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet

        self._waitset = WaitSet(ep.participant)
        self._waitset.attach(
            ReadCondition(self._js, SampleState.Any | ViewState.Any | InstanceState.Any)
        )
        self.stats = NodeStats()
        self._index: dict[tuple[str, ...], np.ndarray | None] = {}
        self._ee_point: np.ndarray | None = None
        self._ee_time = -math.inf
        self._ee_stamp: float | None = None
        self._goal: np.ndarray | None = None
        self._path: Any = None
        self._t_track: float | None = None
        self._events_sent = 0
        self._health = ("ok", "")

    # ------------------------------------------------------------------ inputs
    def _joint_index(self, names: list[str]) -> np.ndarray | None:
        key = tuple(names)
        if key not in self._index:
            where = {name: i for i, name in enumerate(names)}
            missing = [j for j in self.config.joints if j not in where]
            self._index[key] = None if missing else np.array([where[j] for j in self.config.joints])
        return self._index[key]

    def _read_end_effector(self) -> None:
        for sample in self._ee.take(N=16):
            if not hasattr(sample, "header"):  # an InvalidSample: the writer went away
                continue
            p = sample.point if hasattr(sample, "point") else sample.pose.position
            self._ee_point = np.array([p.x, p.y, p.z])
            self._ee_stamp = msg.stamp_seconds(sample.header.stamp)
            self._ee_time = time.monotonic()
        if self._target is not None:
            for sample in self._target.take(N=16):
                if not hasattr(sample, "point"):
                    continue
                p = sample.point
                self._goal = np.array([p.x, p.y, p.z])

    # ------------------------------------------------------------------ outputs
    def _publish_command(self, cmd: np.ndarray, stamp: float, answers: str = "") -> None:
        """Publish ``cmd``; ``answers``: the stamp of the JointState it answers.

        The stamp goes into the (one) layout dimension's label, which ros2_control ignores
        and a lockstep robot uses to pair each command with its sample.
        """
        out = msg.float64_multi_array(cmd, label=answers)
        self._cmd.write(out)
        if self.recorder is not None:
            self.recorder.command(stamp, cmd)

    def _publish_status(self, stamp: float) -> None:
        level_name, reason = self._health
        err = self.stats.errors[-1] if self.stats.errors else math.nan
        med = float(np.median(self.stats.step_seconds[-500:])) if self.stats.step_seconds else 0
        values = [
            msg.KeyValue("state", str(self.ctrl.state)),
            msg.KeyValue(
                "believed_locked",
                ",".join(str(int(j) + 1) for j in np.flatnonzero(self._believed())),
            ),
            msg.KeyValue("tracking_error_mm", f"{1e3 * err:.4f}"),
            msg.KeyValue("steps", str(self.stats.steps)),
            msg.KeyValue("refused", str(self.stats.refused)),
            msg.KeyValue("step_time_median_us", f"{1e6 * med:.1f}"),
        ]
        health = getattr(self.ctrl, "health", None)
        values += [msg.KeyValue("warning", str(w)) for w in getattr(health, "warnings", ())]
        status = msg.DiagnosticStatus(
            level=msg.DIAGNOSTIC_LEVELS[level_name],
            name="dmfftc",
            message=reason or str(self.ctrl.state),
            hardware_id=self.config.controller,
            values=values,
        )
        out = msg.DiagnosticArray(header=msg.header(stamp), status=[status])
        self._status.write(out)
        if self.recorder is not None:
            self.recorder.status(stamp, out)

    def _believed(self) -> np.ndarray:
        believed = getattr(self.ctrl, "believed_locked", None)
        return np.zeros(len(self.config.joints), bool) if believed is None else believed

    def _publish_events(self, stamp: float) -> None:
        events = list(self.ctrl.events)
        for event in events[self._events_sent :]:
            status = msg.DiagnosticStatus(
                level=1, name="dmfftc/fault", message=str(event), hardware_id=self.config.controller
            )
            self._events.write(msg.DiagnosticArray(header=msg.header(stamp), status=[status]))
        self._events_sent = len(events)

    # ------------------------------------------------------------------ the loop
    def _target_at(self, meas: Measurement) -> Any:
        t = float(meas.t or 0.0)
        if self.ctrl.state != "tracking":
            return make_target(meas.position, np.zeros_like(meas.position))
        if self._t_track is None:
            self._t_track = t
            sc = self.config.scenario
            self._path = (
                sc.trajectory.anchored(meas.position) if sc.anchor_at_start else sc.trajectory
            )
        if self._target is not None:
            goal = self._goal if self._goal is not None else meas.position
            return make_target(goal, np.zeros(3))
        r_d, rd_dot = self._path.sample(np.array([t - self._t_track]))
        return make_target(r_d[0], rd_dot[0])

    def _measure(self, sample: Any) -> Measurement | None:
        idx = self._joint_index(list(sample.name))
        if idx is None or self._ee_point is None or len(sample.position) != len(sample.name):
            return None
        theta = np.asarray(sample.position, dtype=float)[idx]
        if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(self._ee_point))):
            return None
        return Measurement(
            theta, self._ee_point.copy(), msg.stamp_seconds(sample.header.stamp), self._ee_stamp
        )

    def _hold(self, reason: str, level: str, stamp: float) -> None:
        self._health = (level, reason)
        self._publish_command(np.zeros(len(self.config.joints)), stamp)

    def run(self, stop: Callable[[], bool] | None = None) -> NodeStats:
        """Serve until ``stop()``, the configured ``duration`` of tracking, or staleness."""
        from cyclonedds.util import duration

        cfg = self.config
        timeout = cfg.measurement_timeout
        started: bool | float = False
        handshake = 5
        last_js = time.monotonic()
        next_status = 0.0
        while not (stop is not None and stop()):
            self._waitset.wait(duration(microseconds=int(min(timeout / 4, 0.01) * 1e6)))
            now = time.monotonic()
            samples = [s for s in self._js.take(N=16) if hasattr(s, "name")]
            self._read_end_effector()
            stamp = time.time()
            if samples:
                last_js = now
                sample = samples[-1]
                t0 = time.perf_counter()
                meas = self._measure(sample)
                if meas is None:
                    self.stats.refused += 1
                    self._hold(
                        f"JointState lacks joints of {list(cfg.joints)}, has no end-effector "
                        "sample yet, or is not finite",
                        "error",
                        stamp,
                    )
                    continue
                if now - self._ee_time > timeout:
                    self.stats.stale = True
                    self._hold(f"no end-effector sample for {timeout:g} s: holding", "stale", stamp)
                    break
                if not started:
                    if not self._cmd.get_matched_subscriptions():
                        # babbling needs its probes applied: wait for the robot's reader
                        self._health = ("warn", f"no subscriber on {cfg.commands_topic} yet")
                        continue
                    if handshake > 0:  # zero commands first: the robot is answering in
                        handshake -= 1  # step before the first probe of babbling
                        self._publish_command(
                            np.zeros(len(cfg.joints)), stamp, msg.stamp_label(sample.header.stamp)
                        )
                        continue
                    self.ctrl.start(meas)
                    started = True
                if started is True:
                    started = float(meas.t or 0.0)  # when babbling began [s]
                if (
                    self.ctrl.state == "babbling"
                    and float(meas.t or 0.0) - float(started) > BABBLE_TIMEOUT
                ):
                    self.ctrl.hold(f"babbling did not finish in {BABBLE_TIMEOUT:g} s")
                    self._health = ("error", f"babbling did not finish in {BABBLE_TIMEOUT:g} s")
                target = self._target_at(meas)
                cmd = np.asarray(self.ctrl.step(meas, target), dtype=float)
                self._publish_command(cmd, stamp, msg.stamp_label(sample.header.stamp))
                self.stats.step_seconds.append(time.perf_counter() - t0)
                self.stats.steps += 1
                if self.ctrl.state == "tracking":
                    self.stats.errors.append(float(np.linalg.norm(meas.position - target.position)))
                health = self.ctrl.health
                level, reason = _LEVEL.get(str(health.status), "error"), str(health.reason)
                if self.ctrl.state == "holding" and level == "ok":  # held, e.g. by the node
                    level = "error"
                    reason = next(
                        (str(w) for w in reversed(health.warnings) if "holding" in str(w)),
                        "holding",
                    )
                self._health = (level, reason)
                if self.recorder is not None:
                    t_meas = float(meas.t or stamp)
                    self.recorder.joint_state(t_meas, meas.theta)
                    self.recorder.point("/end_effector", t_meas, meas.position, meas.position_t)
                    self.recorder.point("/dmfftc/desired", t_meas, target.position)
                self._publish_events(stamp)
                self._desired.write(
                    msg.PointStamped(msg.header(stamp), msg.Point(*map(float, target.position)))
                )
                if (
                    cfg.duration > 0
                    and self._t_track is not None
                    and (meas.t or 0.0) - self._t_track >= cfg.duration
                ):
                    self._publish_status(stamp)
                    break
            elif started and now - last_js > timeout:
                self.stats.stale = True
                self._hold(f"no JointState for {timeout:g} s: holding", "stale", stamp)
                break
            if now >= next_status and (started or not samples):
                self._publish_status(stamp)
                next_status = now + cfg.topics.status_period
        if self.stats.stale:  # keep saying so until stopped: zero commands, STALE status
            while not (stop is not None and stop()):
                stamp = time.time()
                self._publish_command(np.zeros(len(cfg.joints)), stamp)
                self._publish_status(stamp)
                time.sleep(cfg.topics.status_period)
        self._publish_command(np.zeros(len(cfg.joints)), time.time())
        return self.stats

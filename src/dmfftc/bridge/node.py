"""``dmfftc ros2 CONFIG.toml``: the controller as a ROS 2 node over Cyclone DDS.

Event-driven, as a ros2_control update: each new ``JointState`` (joints matched by
name) and the newest end-effector sample make one ``Measurement`` (stamped with the
messages' header times); the controller turns it into a ``Float64MultiArray`` command
on ``/<controller>/commands`` in the configured joint order, published at once.
Measurement gaps, not the node, set the loop rate.

The hot path (wake → command) is one waitset wake-up in the node's one thread, one raw
take of the newest sample per reader, ``struct``/``numpy`` decoding at fixed offsets and
a command packed into a reused buffer (:mod:`dmfftc.bridge.cdr`); everything else (the
desired point, the recording, fault events, status) is published *after* the command,
status every ``status_period``. The loop runs with the garbage collector's startup
objects frozen and its automatic passes off; a young-generation pass runs after the
command at each status time.

Late commands (the wall-clock robot keeps its previous command for a gap whose command
missed its deadline): when a command leaves the node later than ``command_deadline``
after its ``JointState``'s stamp (less the smallest such delay of the last few hundred
samples: clock offsets cancel), or when two ``JointState`` stamps are more than 1.5
gaps apart (the robot stepped several gaps), the node tells the runtime
(:meth:`dmfftc.Controller.command_uncertain`): its observer takes no fault evidence
from that gap, so late commands cannot raise false lock alarms. Counted in
``NodeStats.uncertain_gaps``.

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

import contextlib
import gc
import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmfftc.bridge import cdr, status
from dmfftc.bridge import messages as msg
from dmfftc.bridge.config import NodeConfig
from dmfftc.bridge.control import make_controller, make_target
from dmfftc.bridge.wire import Endpoints, set_realtime
from dmfftc.plant.base import Measurement
from dmfftc.runtime.target import Target

__all__ = ["BABBLE_TIMEOUT", "ControllerNode", "NodeStats"]

#: Longest babbling [s] before the node gives up (holding, status ERROR).
BABBLE_TIMEOUT = 10.0

_REFUSED = object()  # a JointState that cannot make a measurement
_BLOCK = 128  # samples per block of the running minimum delay (_judge_delay)


@dataclass
class NodeStats:
    """What the node did (``uncertain_gaps``: gaps the observer did not judge)."""

    steps: int = 0
    refused: int = 0
    stale: bool = False
    step_seconds: list[float] = field(default_factory=list)
    errors: list[float] = field(default_factory=list)
    uncertain_gaps: int = 0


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
        set_realtime(config.realtime_priority)  # before the participant: its threads inherit
        ep = self.ep = Endpoints()
        self._ee_cls = msg.PointStamped if topics.end_effector_type == "point" else msg.PoseStamped
        self._js = ep.reader(topics.joint_states, msg.JointState, depth=1)
        self._ee = ep.reader(topics.end_effector, self._ee_cls, depth=1)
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
        self._decoder = cdr.JointStateDecoder(config.joints)
        self._encoder = cdr.CommandEncoder(len(config.joints))
        self._desired_encoder = cdr.PointEncoder()
        self._zero = np.zeros(len(config.joints))
        self._zero3 = np.zeros(3)
        dt = config.scenario.dt
        deadline = 0.5 * dt if config.command_deadline is None else config.command_deadline
        self._deadline_ns = deadline * 1e9 if deadline > 0 else math.inf
        self._block_min = self._prev_block_min = math.inf  # see _judge_delay
        self._block_count = 0
        self._stamp_ns = 0
        self._max_gap = 1.5 * dt
        self._prev_t: float | None = None
        self._ee_point: np.ndarray | None = None
        self._ee_time = -math.inf
        self._ee_stamp: float | None = None
        self._goal: np.ndarray | None = None
        self._path: Any = None
        self._t_track: float | None = None
        self._events_sent = 0
        self._override: tuple[str, str] | None = None  # the node's own verdict, if any

    # ------------------------------------------------------------------ inputs
    def _read_end_effector(self, now: float) -> None:
        buf, _, _ = cdr.take_newest(self._ee)
        if buf is not None:
            try:
                sec, nanosec, p = self._point(buf, self._ee_cls)
            except (struct.error, ValueError):
                pass  # a malformed sample: as if it had not come
            else:
                self._ee_point, self._ee_stamp, self._ee_time = p, sec + nanosec * 1e-9, now
        if self._target is not None:
            buf, _, _ = cdr.take_newest(self._target)
            if buf is not None:
                with contextlib.suppress(struct.error, ValueError):  # malformed: ignored
                    self._goal = self._point(buf, msg.PointStamped)[2]

    @staticmethod
    def _point(buf: bytes, cls: Any) -> tuple[int, int, np.ndarray]:
        if buf[:4] == cdr.CDR_LE:
            return cdr.decode_point(buf)
        s = cdr.decode_slow(cls, buf)
        p = s.point if hasattr(s, "point") else s.pose.position
        return s.header.stamp.sec, s.header.stamp.nanosec, np.array([p.x, p.y, p.z])

    def _joint_state(self, buf: bytes) -> tuple[int, int, np.ndarray | None]:
        if buf[:4] == cdr.CDR_LE:
            return self._decoder.decode(buf)
        s = cdr.decode_slow(msg.JointState, buf)  # another encapsulation: the IDL class
        names = list(s.name)
        stamp = s.header.stamp
        if len(s.position) != len(names) or not set(self.config.joints) <= set(names):
            return stamp.sec, stamp.nanosec, None
        pos = np.asarray(s.position, dtype=float)
        return stamp.sec, stamp.nanosec, pos[[names.index(j) for j in self.config.joints]]

    def _measure(self, buf: bytes) -> tuple[Measurement | object, str]:
        """The measurement of a raw ``JointState`` (or ``_REFUSED``) and its stamp label."""
        try:
            sec, nanosec, theta = self._joint_state(buf)
        except (struct.error, ValueError, UnicodeDecodeError):
            return _REFUSED, ""
        label = cdr.stamp_label_of(sec, nanosec)
        self._stamp_ns = sec * 1_000_000_000 + nanosec
        ee = self._ee_point
        # x·0 is nan for x = ±inf or nan and 0 otherwise: one cheap finiteness test
        if theta is None or ee is None or not math.isfinite(theta @ self._zero + ee @ self._zero3):
            return _REFUSED, label
        return Measurement(theta, ee, sec + nanosec * 1e-9, self._ee_stamp), label

    # ------------------------------------------------------------------ outputs
    def _publish_command(self, cmd: np.ndarray, stamp: float, answers: str = "") -> None:
        """Publish ``cmd``; ``answers``: the stamp of the JointState it answers.

        The stamp goes into the (one) layout dimension's label, which ros2_control ignores
        and a lockstep robot uses to pair each command with its sample.
        """
        cdr.write_raw(self._cmd, self._encoder.encode(cmd, answers))
        if self.recorder is not None:
            self.recorder.command(stamp, cmd)

    def _publish_status(self, stamp: float) -> None:
        level = status.health_level(self.ctrl, self._override)
        n = len(self.config.joints)
        out = status.status_array(self.ctrl, self.stats, n, self.config.controller, level, stamp)
        self._status.write(out)
        if self.recorder is not None:
            self.recorder.status(stamp, out)

    def _publish_events(self, stamp: float) -> None:
        arrays = status.event_arrays(self.ctrl, self._events_sent, self.config.controller, stamp)
        for array in arrays:
            self._events.write(array)
        self._events_sent += len(arrays)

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
        r_d, rd_dot = self._path.evaluate(t - self._t_track)  # the scalar call: ~15x sample's
        return Target(r_d, rd_dot)

    def _hold(self, reason: str, level: str, stamp: float) -> None:
        self._override = (level, reason)
        self._publish_command(self._zero, stamp)

    def _judge_gap(self, meas: Measurement) -> None:
        """Tell the runtime when the gap that just ended spanned several robot gaps."""
        t = float(meas.t or 0.0)
        if self._prev_t is not None and t - self._prev_t > self._max_gap:
            self._uncertain()
        self._prev_t = t

    def _judge_delay(self, stamp_ns: int) -> None:
        """Tell the runtime when this command may reach the robot after its deadline.

        The delay is from the ``JointState`` stamp (when the robot sampled) to now: the
        robot's own lateness, both clocks' offset, the inbound hop and the node. The
        offset is the smallest delay of the last 128 … 256 samples (a robot whose clock
        jumps is judged afresh within 256 samples).
        """
        delay = time.time_ns() - stamp_ns
        self._block_min = min(self._block_min, delay)
        self._block_count += 1
        if self._block_count >= _BLOCK:
            self._prev_block_min, self._block_min, self._block_count = self._block_min, delay, 0
        if delay - min(self._block_min, self._prev_block_min) > self._deadline_ns:
            self._uncertain()

    def _uncertain(self) -> None:
        hook = getattr(self.ctrl, "command_uncertain", None)
        if hook is not None and self.ctrl.state in ("babbling", "tracking"):
            hook()
            self.stats.uncertain_gaps += 1

    def run(self, stop: Callable[[], bool] | None = None) -> NodeStats:
        """Serve until ``stop()``, the configured ``duration`` of tracking, or staleness.

        The garbage collector's automatic passes are off while serving (startup objects
        frozen; a young-generation pass after the command at each status time); its state
        is restored on return.
        """
        enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        try:
            return self._serve(stop)
        finally:
            gc.unfreeze()
            if enabled:
                gc.enable()

    def _serve(self, stop: Callable[[], bool] | None) -> NodeStats:
        from cyclonedds.util import duration

        cfg = self.config
        timeout = cfg.measurement_timeout
        wait = duration(microseconds=int(min(timeout / 4, 0.01) * 1e6))
        started: bool | float = False
        handshake = 5
        last_js = time.monotonic()
        next_status = 0.0
        while not (stop is not None and stop()):
            self._waitset.wait(wait)
            now = time.monotonic()
            buf, _, _ = cdr.take_newest(self._js)
            self._read_end_effector(now)
            stamp = time.time()
            if buf is not None:
                last_js = now
                t0 = time.perf_counter()
                meas, label = self._measure(buf)
                if not isinstance(meas, Measurement):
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
                        self._override = ("warn", f"no subscriber on {cfg.commands_topic} yet")
                        continue
                    if handshake > 0:  # zero commands first: the robot is answering in
                        handshake -= 1  # step before the first probe of babbling
                        self._publish_command(self._zero, stamp, label)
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
                self._judge_gap(meas)
                target = self._target_at(meas)
                cmd = np.asarray(self.ctrl.step(meas, target), dtype=float)
                self._publish_command(cmd, stamp, label)
                # ---- after the command: nothing below delays it
                self.stats.step_seconds.append(time.perf_counter() - t0)
                self._judge_delay(self._stamp_ns)
                self._override = None
                self.stats.steps += 1
                if self.ctrl.state == "tracking":
                    self.stats.errors.append(math.dist(meas.position, target.position))
                if self.recorder is not None:
                    t_meas = float(meas.t or stamp)
                    self.recorder.joint_state(t_meas, meas.theta)
                    self.recorder.point("/end_effector", t_meas, meas.position, meas.position_t)
                    self.recorder.point("/dmfftc/desired", t_meas, target.position)
                self._publish_events(stamp)
                sec = math.floor(stamp)
                nanosec = min(round((stamp - sec) * 1e9), 999_999_999)
                cdr.write_raw(
                    self._desired, self._desired_encoder.encode(sec, nanosec, target.position)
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
            if now >= next_status and (started or buf is None):
                self._publish_status(stamp)
                gc.collect(0)
                next_status = now + cfg.topics.status_period
        if self.stats.stale:  # keep saying so until stopped: zero commands, STALE status
            while not (stop is not None and stop()):
                stamp = time.time()
                self._publish_command(self._zero, stamp)
                self._publish_status(stamp)
                time.sleep(cfg.topics.status_period)
        self._publish_command(self._zero, time.time())
        return self.stats

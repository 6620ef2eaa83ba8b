"""A stand-in with the expected API of ``dmfftc.Controller`` until the runtime lands.

The bridge drives a controller through ``start(measurement)``,
``step(measurement, target) -> command``, ``state``, ``health`` and ``events`` only
(:mod:`dmfftc.bridge.control`). ``dmfftc.Controller`` (the public streaming runtime,
issue 11 pt 1) is used when it exists; this module gives the same calls on top of the
scenario pieces (``build_controller``, the babbling probes of Sec. IV-B as a state
machine, the observer/detector glue of ``simulate()`` for locks and degradations) so
the bridge runs before it. It is deliberately small, and goes when the runtime lands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmfftc.errors import InfeasibleError
from dmfftc.plant.base import Measurement
from dmfftc.scenario.config import ScenarioConfig

__all__ = ["Health", "InterimController", "Target"]


@dataclass(frozen=True)
class Target:
    """Desired end-effector position [m] and velocity [m/s] now."""

    position: np.ndarray
    velocity: np.ndarray


@dataclass
class Health:
    """``status``: ``"ok"``, ``"warn"`` or ``"error"``; ``reason``; ``warnings``."""

    status: str = "ok"
    reason: str = ""
    warnings: list[str] = field(default_factory=list)


class InterimController:
    """Babbling → tracking (→ holding on an infeasible fault set), with online detection.

    Args:
        config: the scenario whose robot limits, controller, estimator and observer
            settings are used (its plant, path and duration are not).
    """

    def __init__(self, config: ScenarioConfig, task_dim: int = 3) -> None:
        from dmfftc.simulation import build_controller

        self.config = config
        self.n, self.m = config.robot.n, task_dim
        self.dt = config.dt
        self.vmax = np.array(config.robot.velocity_limit, dtype=float)
        self._ctrl = build_controller(config, self.n, task_dim)
        self.state = "idle"
        self.health = Health()
        self.events: list[Any] = []
        self._plan: list[tuple[int, np.ndarray]] = []
        self._J0 = np.zeros((task_dim, self.n))
        self._ref: Measurement | None = None
        self._detector: Any = None
        self._last = np.zeros(self.n)

    def _babble_plan(self) -> list[tuple[int, np.ndarray]]:
        """(joint measured after this gap or −1, command) per gap: +Δθ then −Δθ per joint."""
        step, plan = self.config.estimator.babble_step, []
        for i in range(self.n):
            v = self.vmax[i]
            gaps = max(1, math.ceil(step / (0.9 * v * self.dt))) if math.isfinite(v) else 1
            for sign in (1.0, -1.0):
                cmd = np.zeros(self.n)
                cmd[i] = sign * step / (gaps * self.dt)
                plan += [(-1, cmd)] * (gaps - 1) + [(i if sign > 0 else -1, cmd)]
        return plan

    def start(self, measurement: Measurement) -> None:
        """Begin babbling at ``measurement``."""
        self._ref = measurement
        self._plan = self._babble_plan()
        self._pending: int | None = None
        self.state = "babbling"
        self.health = Health()

    def _babble(self, meas: Measurement) -> np.ndarray:
        assert self._ref is not None
        if self._pending is not None:  # the +Δθ probe of joint i ended at this sample
            i = self._pending
            dq = meas.theta[i] - self._ref.theta[i]
            dr = meas.position - self._ref.position
            ok = abs(dq) > 0.5 * self.config.estimator.babble_step
            self._J0[:, i] = dr / dq if ok else 0.0
            self._pending = None
        if not self._plan:
            self._begin_tracking(meas)
            return np.zeros(self.n)
        joint, cmd = self._plan.pop(0)
        if joint >= 0:
            self._pending = joint
        return cmd

    def _begin_tracking(self, meas: Measurement) -> None:
        self._ctrl.reset(meas, self._J0)
        if self.config.detect:
            c = self.config
            self._detector = c.observer.build(self.n, self.dt, c.sensors.joint_noise)
            self._detector.reset(meas.theta, t0=0.0 if meas.t is None else meas.t)
        self.state = "tracking"

    def step(self, measurement: Measurement, target: Target) -> np.ndarray:
        """The joint-velocity command [rad/s] for the next gap."""
        if self.state == "babbling":
            self._last = self._babble(measurement)
            return self._last.copy()
        if self.state != "tracking":
            return np.zeros(self.n)
        n = self.n
        lock, bound, scale = np.zeros(n, bool), np.full(n, math.inf), np.ones(n)
        det = self._detector
        if det is not None:
            det.update(measurement.theta, self._last, t=measurement.t)
            lock = det.locked_mask()
            if not self._ctrl.feasible(lock):
                for j in np.argsort(det.locked_since()):
                    if lock[j]:
                        det.release(int(j) + 1, measurement.t or 0.0)
                        lock = det.locked_mask()
                        if self._ctrl.feasible(lock):
                            break
            scale = det.speed_scale()
            bound = np.where((scale < 1.0) & ~lock, scale * self.vmax, math.inf)
            self.events = list(det.events)
        try:
            cmd = self._ctrl.step(measurement, target.position, target.velocity, lock, bound)
        except InfeasibleError as exc:
            self.state = "holding"
            self.health = Health("error", str(exc))
            self._last = np.zeros(n)
            return self._last.copy()
        degraded = (scale < 1.0) & ~lock
        if degraded.any():
            cmd[degraded] /= scale[degraded]
        if det is not None:
            cmd = cmd + det.probe_command(measurement.t or 0.0)
        cmd = np.clip(cmd, -self.vmax, self.vmax)
        cmd[lock] = 0.0
        self._last = cmd
        locked = [int(j) + 1 for j in np.flatnonzero(lock)]
        self.health = Health("warn", f"joints {locked} locked") if locked else Health()
        return cmd.copy()

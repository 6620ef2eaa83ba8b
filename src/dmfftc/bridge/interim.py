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
        self._plan: list[np.ndarray] = []
        self._J0 = np.zeros((task_dim, self.n))
        self._detector: Any = None
        self._last = np.zeros(self.n)

    def _babble_plan(self) -> list[np.ndarray]:
        """Commands per gap: +Δθ then −Δθ for each joint within 0.9 θ̇⁺, then 3 still gaps."""
        step, plan = self.config.estimator.babble_step, []
        for i in range(self.n):
            v = self.vmax[i]
            gaps = max(1, math.ceil(step / (0.9 * v * self.dt))) if math.isfinite(v) else 1
            for sign in (1.0, -1.0):
                cmd = np.zeros(self.n)
                cmd[i] = sign * step / (gaps * self.dt)
                plan += [cmd] * gaps
        return plan + [np.zeros(self.n)] * 3

    def start(self, measurement: Measurement) -> None:
        """Begin babbling at ``measurement``."""
        self._plan = self._babble_plan()
        self._seen: list[Measurement] = [measurement]
        self._t0 = 0.0 if measurement.t is None else float(measurement.t)
        self.state = "babbling"
        self.health = Health()

    def _babble(self, meas: Measurement) -> np.ndarray:
        """The next probe; at the end ``J0`` by least squares over the measured motion.

        Each gap's measured displacements satisfy ``Δr ≈ J0 Δθ`` (Sec. IV-B, one joint
        moving at a time), so ``J0ᵀ = argmin ‖ΔΘ J0ᵀ − ΔR‖`` uses only measurements:
        a command answered one gap late, or a locked joint (zero column), is fine.
        """
        if self._seen[-1] is not meas:
            self._seen.append(meas)
        if self._plan:
            return self._plan.pop(0)
        theta = np.array([m.theta for m in self._seen])
        pos = np.array([m.position for m in self._seen])
        dq, dr = np.diff(theta, axis=0), np.diff(pos, axis=0)
        moved = np.abs(dq).sum(axis=0) > 0.5 * self.config.estimator.babble_step
        J0 = np.zeros((self.m, self.n))
        if moved.sum() < self.m:  # the probes were not applied: try again, then give up
            self._attempts = getattr(self, "_attempts", 0) + 1
            if self._attempts < 3:
                self._plan, self._seen = self._babble_plan(), [meas]
                self.health = Health("warn", f"babbling: only {int(moved.sum())} joints moved")
                return self._plan.pop(0)
            self.state = "holding"
            self.health = Health(
                "error",
                f"babbling: only joints {[int(j) + 1 for j in np.flatnonzero(moved)]} moved "
                "when probed; check that the robot applies the commands",
            )
            return np.zeros(self.n)
        sol = np.linalg.lstsq(dq[:, moved], dr, rcond=None)[0]
        J0[:, moved] = sol.T
        self._J0 = J0
        self._begin_tracking(meas)
        return np.zeros(self.n)

    def _begin_tracking(self, meas: Measurement) -> None:
        self._ctrl.reset(meas, self._J0)
        if self.config.detect:
            c = self.config
            self._detector = c.observer.build(self.n, self.dt, c.sensors.joint_noise)
            self._detector.reset(meas.theta, t0=self._time(meas))
        self.state = "tracking"

    def _time(self, meas: Measurement) -> float:
        """Seconds since :meth:`start` [s] (the measurement's stamp, else the step count)."""
        if meas.t is None:
            self._count = getattr(self, "_count", 0) + 1
            return self._count * self.dt
        return float(meas.t) - self._t0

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
            t = self._time(measurement)
            det.update(measurement.theta, self._last, t=t)
            lock = det.locked_mask()
            if not self._ctrl.feasible(lock):
                for j in np.argsort(det.locked_since()):
                    if lock[j]:
                        det.release(int(j) + 1, t)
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
            cmd = cmd + det.probe_command(t)
        cmd = np.clip(cmd, -self.vmax, self.vmax)
        cmd[lock] = 0.0
        self._last = cmd
        locked = [int(j) + 1 for j in np.flatnonzero(lock)]
        self.health = Health("warn", f"joints {locked} locked") if locked else Health()
        return cmd.copy()

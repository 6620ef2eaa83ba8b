"""Joint faults over time windows: locks (Eqs. (5)–(8)) and speed degradation (Sec. VI-F).

Joints are numbered from 1 in everything a user writes, as in the paper
(θ3 is joint 3); arrays inside are 0-based.

A *lock* makes the plant hold the joint still and, when the controller is told
about it, adds the row ``e_i^T`` to the fault matrix ``A`` of Eq. (7) so that
the QP enforces ``A θ̇ = 0`` (Eq. (14)). A *degradation* makes the joint unable
to exceed ``speed_limit`` [rad/s] (and optionally follow only a fraction
``effectiveness`` of its command); the controller, when told, tightens
``ξ±`` of Eq. (17) for that joint to ``±speed_limit``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmfftc.errors import ConfigError

__all__ = ["FAULT_KINDS", "Fault", "FaultSchedule", "fault_from_config"]

FAULT_KINDS = ("lock", "degrade")


@dataclass(frozen=True)
class Fault:
    """One fault of one or several joints over ``start <= t < end``.

    Args:
        kind: ``"lock"`` or ``"degrade"``.
        joints: 1-based joint numbers.
        start: onset [s].
        end: recovery [s] (``inf``: never recovers).
        speed_limit: for ``"degrade"``: the largest reachable speed [rad/s].
        effectiveness: for ``"degrade"``: fraction of its command the joint follows, in (0, 1].
    """

    kind: str
    joints: tuple[int, ...]
    start: float = 0.0
    end: float = math.inf
    speed_limit: float = math.inf
    effectiveness: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ConfigError(
                f"faults.kind must be one of {', '.join(FAULT_KINDS)}, got '{self.kind}'"
            )
        joints = self.joints
        if isinstance(joints, int):
            joints = (joints,)
        try:
            joints = tuple(int(j) for j in joints)
        except (TypeError, ValueError):
            raise ConfigError(
                f"faults.joints must be joint numbers (1-based), got {joints!r}"
            ) from None
        if not joints:
            raise ConfigError("faults.joints must name at least one joint (1-based)")
        object.__setattr__(self, "joints", joints)
        for name in ("start", "end", "speed_limit", "effectiveness"):
            v = float(getattr(self, name))
            if math.isnan(v) or (name in ("start", "effectiveness") and not math.isfinite(v)):
                raise ConfigError(f"faults.{name} must be a finite number, got {v}")
            object.__setattr__(self, name, v)
        if self.start < 0:
            raise ConfigError(f"faults.start must be >= 0 [s], got {self.start}")
        if not self.end > self.start:
            raise ConfigError(f"faults.end must be > start ({self.start} s), got {self.end}")
        if self.kind == "degrade":
            if not self.speed_limit > 0:
                raise ConfigError(
                    f"faults.speed_limit must be > 0 [rad/s], got "
                    f'{self.speed_limit} (use kind = "lock" for a stopped joint)'
                )
            if not 0 < self.effectiveness <= 1:
                raise ConfigError(
                    f"faults.effectiveness must be in (0, 1], got {self.effectiveness}"
                )
            if math.isinf(self.speed_limit) and self.effectiveness == 1.0:
                raise ConfigError("faults: a 'degrade' fault needs speed_limit or effectiveness")
        elif self.speed_limit != math.inf or self.effectiveness != 1.0:
            raise ConfigError('faults: speed_limit/effectiveness apply to kind = "degrade" only')

    def active(self, t: float) -> bool:
        """Whether the fault is in force at time ``t`` [s]."""
        return self.start <= t < self.end

    def describe(self) -> str:
        """Human-readable one-liner, 1-based joints."""
        js = "+".join(f"θ{j}" for j in self.joints)
        end = f"{self.end:g}" if math.isfinite(self.end) else "∞"
        window = f"[{self.start:g}, {end}) s"  # half-open, as everywhere a user reads one
        if self.kind == "lock":
            return f"{js} locked on {window}"
        parts = []
        if math.isfinite(self.speed_limit):
            parts.append(f"|θ̇| ≤ {self.speed_limit:g} rad/s")
        if self.effectiveness != 1.0:
            parts.append(f"effectiveness {self.effectiveness:g}")
        return f"{js} degraded ({', '.join(parts)}) on {window}"


_FAULT_KEYS = ("kind", "joints", "start", "end", "speed_limit", "effectiveness")


def fault_from_config(params: Mapping[str, Any], index: int = 0) -> Fault:
    """A :class:`Fault` from a TOML table; unknown keys are errors."""
    unknown = sorted(set(params) - set(_FAULT_KEYS))
    if unknown:
        raise ConfigError(
            f"faults[{index}]: unknown key '{unknown[0]}'; allowed: {', '.join(_FAULT_KEYS)}"
        )
    if "kind" not in params or "joints" not in params:
        raise ConfigError(f"faults[{index}]: 'kind' and 'joints' are required")
    return Fault(**params)


@dataclass(frozen=True)
class FaultSchedule:
    """All faults of a run, checked against the robot's joint count.

    Args:
        faults: the faults.
        n_joints: n, for the range check of joint numbers.
    """

    faults: tuple[Fault, ...]
    n_joints: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "faults", tuple(self.faults))
        for f in self.faults:
            for j in f.joints:
                if not 1 <= j <= self.n_joints:
                    raise ConfigError(f"faults.joints: joint {j} is outside 1..{self.n_joints}")

    def condition(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(locked mask, speed limit [rad/s], effectiveness)`` at time ``t`` [s]."""
        locked = np.zeros(self.n_joints, dtype=bool)
        limit = np.full(self.n_joints, math.inf)
        gain = np.ones(self.n_joints)
        for f in self.faults:
            if f.active(t):
                idx = [j - 1 for j in f.joints]
                if f.kind == "lock":
                    locked[idx] = True
                else:
                    limit[idx] = np.minimum(limit[idx], f.speed_limit)
                    gain[idx] = np.minimum(gain[idx], f.effectiveness)
        return locked, limit, gain

    def onset(self, joint: int, kind: str, t: float) -> float | None:
        """When the condition of ``joint`` (1-based) that a detector reported at ``t`` began.

        For ``"locked"``/``"degraded"``: the latest start ≤ t of a fault of that kind on
        the joint; for ``"recovered"``: the latest end ≤ t. ``None`` if there is none
        (a false alarm).
        """
        want = {"locked": "lock", "degraded": "degrade"}.get(kind)
        best: float | None = None
        for f in self.faults:
            if joint not in f.joints:
                continue
            edge = f.end if want is None else (f.start if f.kind == want else None)
            if edge is not None and edge <= t and (best is None or edge > best):
                best = edge
        return best

    def change_times(self) -> list[float]:
        """Sorted instants at which the joint condition changes [s]."""
        ts = {0.0}
        for f in self.faults:
            ts.add(f.start)
            if math.isfinite(f.end):
                ts.add(f.end)
        return sorted(ts)

    def timeline(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Conditions at every instant of ``times``: arrays (N, n) of mask, limit, effectiveness."""
        N = len(times)
        locked = np.zeros((N, self.n_joints), dtype=bool)
        limit = np.full((N, self.n_joints), math.inf)
        gain = np.ones((N, self.n_joints))
        for f in self.faults:
            on = (times >= f.start) & (times < f.end)
            for j in f.joints:
                if f.kind == "lock":
                    locked[on, j - 1] = True
                else:
                    limit[on, j - 1] = np.minimum(limit[on, j - 1], f.speed_limit)
                    gain[on, j - 1] = np.minimum(gain[on, j - 1], f.effectiveness)
        return locked, limit, gain

    def timeline_changes(
        self, times: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`timeline` plus a mask (N,) of the instants where the condition changes.

        The first instant always counts as a change (the plant is set up there).
        """
        locked, limit, gain = self.timeline(times)
        changes = np.ones(len(times), dtype=bool)
        changes[1:] = (
            np.any(locked[1:] != locked[:-1], axis=1)
            | np.any(limit[1:] != limit[:-1], axis=1)
            | np.any(gain[1:] != gain[:-1], axis=1)
        )
        return locked, limit, gain, changes

    def check_task(self, task_dim: int, duration: float) -> None:
        """Fail early when a lock leaves fewer free joints than the task's dimension.

        This is a count, not a rank test: the controller does not know the model,
        so rank deficiency is caught at run time from the estimated Jacobian.
        """
        for t in self.change_times():
            if t > duration:
                continue
            locked, _, _ = self.condition(t)
            free = self.n_joints - int(locked.sum())
            if free < task_dim:
                names = ", ".join(str(i + 1) for i in np.flatnonzero(locked))
                raise ConfigError(
                    f"faults: at t = {t:g} s joints {names} are locked, leaving {free} free "
                    f"joint(s) for a {task_dim}-dimensional task; lock at most "
                    f"{self.n_joints - task_dim} joints at once"
                )

    @classmethod
    def from_config(cls, items: Sequence[Mapping[str, Any]], n_joints: int) -> FaultSchedule:
        """From the ``[[faults]]`` tables of a scenario file."""
        return cls(tuple(fault_from_config(p, i) for i, p in enumerate(items)), n_joints)

"""The health monitor: no silent failure (docs/runtime.md, "Health").

A run's :class:`Health` is ``ok``, ``tracking_lost`` (the measured error stayed above the
threshold of :class:`~dmfftc.runtime.config.HealthConfig` for its persistence) or
``aborted`` (the runtime stopped controlling: an estimate that blew up, a fault set the
free joints cannot serve after the estimate diverged, the ``stop`` policy). The same rule
runs in the loop (:class:`HealthMonitor`, one sample at a time) and on a logged run
(:func:`first_loss`, used by :class:`~dmfftc.result.Result` for both engines), so a
simulation and the hardware loop say the same thing about the same samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "ESTIMATE_RESET",
    "STATUSES",
    "Health",
    "HealthMonitor",
    "count_warnings",
    "estimate_blown_up",
    "first_loss",
]

#: The warning of a run whose estimate became non-finite (and was reset).
ESTIMATE_RESET = (
    "the Jacobian estimate became non-finite and was reset to the last finite one "
    "(an estimate that blew up, e.g. on differenced sensor noise)"
)


def count_warnings(counts: dict[str, int]) -> list[str]:
    """One warning line per non-zero counter of :attr:`dmfftc.Controller.counts`."""
    out = []
    for key, what in (
        ("nonfinite", "non-finite samples"),
        ("outlier", "outlier samples (inconsistent with the motion commanded)"),
        ("stale", "stale samples (time stamp not advancing or a repeat)"),
    ):
        if counts.get(key):
            out.append(f"rejected {counts[key]} {what}")
    if counts.get("reacquired"):
        out.append(f"gate re-acquired the measurements {counts['reacquired']} times")
    if counts.get("estimator_failures"):
        out.append(ESTIMATE_RESET)
    return out


#: Every status a run can have.
STATUSES = ("ok", "tracking_lost", "aborted")


@dataclass(frozen=True)
class Health:
    """What the runtime says about a run.

    Attributes:
        status: ``ok``, ``tracking_lost`` or ``aborted``.
        first_loss_s: time of the first sample of the first loss [s] (``None`` when ok).
        reason: one line on why the status is not ok (``""`` when ok).
        warnings: one line each: things that did not stop the run but a user must know.
    """

    status: str = "ok"
    first_loss_s: float | None = None
    reason: str = ""
    warnings: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        """Whether the status is ``ok``."""
        return self.status == "ok"

    def to_dict(self) -> dict[str, object]:
        """The JSON fields ``status``, ``first_loss_s``, ``reason``, ``warnings``."""
        return {
            "status": self.status,
            "first_loss_s": self.first_loss_s,
            "reason": self.reason,
            "warnings": list(self.warnings),
        }


def first_loss(
    t: np.ndarray, error_mm: np.ndarray, threshold_mm: float, persistence_s: float, dt: float
) -> float | None:
    """Start time [s] of the first run of samples above ``threshold_mm`` lasting ``persistence_s``.

    A run of ``L`` consecutive samples lasts ``L·dt``; it counts when ``L·dt ≥ persistence_s``
    (at least one sample). Non-finite errors count as above.
    """
    above = ~(error_mm <= threshold_mm)
    need = max(1, math.ceil(persistence_s / dt - 1e-9))
    if not above.any():
        return None
    idx = np.flatnonzero(above)
    # start of each run of consecutive indices
    breaks = np.flatnonzero(np.diff(idx) != 1)
    starts = np.concatenate(([idx[0]], idx[breaks + 1]))
    ends = np.concatenate((idx[breaks], [idx[-1]]))
    long = np.flatnonzero(ends - starts + 1 >= need)
    return None if long.size == 0 else float(t[starts[long[0]]])


def estimate_blown_up(J: np.ndarray, J0_norm: float, ratio: float) -> bool:
    """Whether ``J`` is non-finite or ``‖J‖_F > ratio · ‖J0‖_F``."""
    s = float(np.sqrt(np.sum(J * J)))
    return not (s <= ratio * max(J0_norm, 1e-12))


class HealthMonitor:
    """The loop's monitor: feed it one error sample per step.

    Args:
        threshold_mm: loss threshold [mm].
        persistence_s: how long the error must stay above it [s].
        dt: sampling gap [s].
    """

    def __init__(self, threshold_mm: float, persistence_s: float, dt: float) -> None:
        self.threshold_mm = threshold_mm
        self.need = max(1, math.ceil(persistence_s / dt - 1e-9))
        self.status = "ok"
        self.first_loss_s: float | None = None
        self.reason = ""
        self.warnings: list[str] = []
        self._run = 0
        self._run_start = 0.0

    def warn(self, message: str) -> None:
        """Add a warning once."""
        if message not in self.warnings:
            self.warnings.append(message)

    def abort(self, t: float, reason: str) -> None:
        """Mark the run aborted at ``t`` [s] (the first abort's reason is kept)."""
        if self.status != "aborted":
            self.status = "aborted"
            self.reason = reason
            if self.first_loss_s is None:
                self.first_loss_s = t

    def update(self, t: float, error_mm: float) -> bool:
        """Take the error at ``t``; True when this sample makes the run lost (once)."""
        if error_mm <= self.threshold_mm:
            self._run = 0
            return False
        if self._run == 0:
            self._run_start = t
        self._run += 1
        if self._run == self.need and self.status == "ok":
            self.status = "tracking_lost"
            self.first_loss_s = self._run_start
            self.reason = (
                f"tracking error above {self.threshold_mm:.3g} mm for "
                f"{self.need} samples from t = {self._run_start:.4g} s"
            )
            return True
        return False

    def health(self) -> Health:
        """The current :class:`Health`."""
        return Health(self.status, self.first_loss_s, self.reason, tuple(self.warnings))

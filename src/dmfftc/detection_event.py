"""What a fault detector reports: :class:`DetectionEvent` (1-based joints)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from dmfftc.errors import ConfigError

__all__ = ["EVENT_KINDS", "DetectionEvent", "EventKind"]

EventKind = Literal["locked", "degraded", "recovered", "released"]

#: Kinds of :class:`DetectionEvent` (``released``: a lock belief given up to keep the
#: task feasible, see :meth:`FaultDetector.release`).
EVENT_KINDS: tuple[str, ...] = ("locked", "degraded", "recovered", "released")


@dataclass(frozen=True)
class DetectionEvent:
    """A change of the detector's belief about one joint.

    Attributes:
        joint: 1-based joint number, as in the paper (θ3 is joint 3).
        onset_s: the true onset [s], unknown to the detector (``None``); a runner that
            knows the fault schedule fills it in with :meth:`with_onset`.
        detected_s: time of the measurement on which the decision was taken [s].
        kind: ``"locked"``, ``"degraded"``, ``"recovered"`` or ``"released"``.
        effectiveness: the new belief: 0 for locked, the estimated σ for degraded,
            1 for recovered.
    """

    joint: int
    onset_s: float | None
    detected_s: float
    kind: EventKind
    effectiveness: float

    def __post_init__(self) -> None:
        if (
            isinstance(self.joint, bool)
            or not isinstance(self.joint, (int, np.integer))
            or self.joint < 1
        ):
            raise ConfigError(f"event.joint must be a 1-based joint number, got {self.joint!r}")
        if self.kind not in EVENT_KINDS:
            raise ConfigError(
                f"event.kind must be one of {', '.join(EVENT_KINDS)}, got {self.kind!r}"
            )

    @property
    def latency_s(self) -> float | None:
        """``detected_s − onset_s`` [s], or ``None`` while the onset is unknown."""
        return None if self.onset_s is None else self.detected_s - self.onset_s

    def with_onset(self, onset_s: float | None) -> DetectionEvent:
        """A copy with the true onset [s] filled in."""
        return replace(self, onset_s=None if onset_s is None else float(onset_s))

    def describe(self) -> str:
        """One line, 1-based joint."""
        text = f"θ{self.joint} {self.kind} at {self.detected_s:.3f} s"
        if self.kind == "degraded":
            text += f" (effectiveness {self.effectiveness:.2f})"
        if self.latency_s is not None:
            text += f", {1e3 * self.latency_s:.1f} ms after onset"
        return text

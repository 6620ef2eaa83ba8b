"""The controller node's status and fault events as ``diagnostic_msgs`` (off the hot path).

Built only at status time (every ``status_period``) or when the detector has a new event,
always after the command of that sample has gone out.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dmfftc.bridge import messages as msg

__all__ = ["LEVEL", "event_arrays", "health_level", "status_array"]

#: Runtime health status → DiagnosticStatus level name.
LEVEL = {"ok": "ok", "tracking_lost": "warn", "aborted": "error"}


def health_level(ctrl: Any, override: tuple[str, str] | None) -> tuple[str, str]:
    """(level name, reason): the node's own verdict if any, else the runtime's health."""
    if override is not None:
        return override
    health = ctrl.health
    level, reason = LEVEL.get(str(health.status), "error"), str(health.reason)
    if ctrl.state == "holding" and level == "ok":  # held, e.g. by the node
        level = "error"
        reason = next((str(w) for w in reversed(health.warnings) if "holding" in str(w)), "holding")
    return level, reason


def status_array(
    ctrl: Any, stats: Any, n: int, hardware_id: str, level: tuple[str, str], stamp: float
) -> Any:
    """The ``DiagnosticArray`` of one status: level, state, believed locks (1-based),
    tracking error [mm], steps, refusals, median step time [µs], uncertain gaps, warnings."""
    level_name, reason = level
    err = stats.errors[-1] if stats.errors else math.nan
    med = float(np.median(stats.step_seconds[-500:])) if stats.step_seconds else 0
    believed = getattr(ctrl, "believed_locked", None)
    believed = np.zeros(n, bool) if believed is None else believed
    locked = ",".join(str(int(j) + 1) for j in np.flatnonzero(believed))  # 1-based
    values = [
        msg.KeyValue("state", str(ctrl.state)),
        msg.KeyValue("believed_locked", locked),
        msg.KeyValue("tracking_error_mm", f"{1e3 * err:.4f}"),
        msg.KeyValue("steps", str(stats.steps)),
        msg.KeyValue("refused", str(stats.refused)),
        msg.KeyValue("step_time_median_us", f"{1e6 * med:.1f}"),
        msg.KeyValue("uncertain_gaps", str(stats.uncertain_gaps)),
    ]
    health = getattr(ctrl, "health", None)
    values += [msg.KeyValue("warning", str(w)) for w in getattr(health, "warnings", ())]
    status = msg.DiagnosticStatus(
        level=msg.DIAGNOSTIC_LEVELS[level_name],
        name="dmfftc",
        message=reason or str(ctrl.state),
        hardware_id=hardware_id,
        values=values,
    )
    return msg.DiagnosticArray(header=msg.header(stamp), status=[status])


def event_arrays(ctrl: Any, sent: int, hardware_id: str, stamp: float) -> list[Any]:
    """One ``DiagnosticArray`` per fault event after the first ``sent`` ones."""
    detector = getattr(ctrl, "detector", None)
    if detector is not None and len(detector.events) == sent:
        return []  # nothing new (the common case: no tuple of events built)
    return [
        msg.DiagnosticArray(
            header=msg.header(stamp),
            status=[
                msg.DiagnosticStatus(
                    level=1, name="dmfftc/fault", message=str(event), hardware_id=hardware_id
                )
            ],
        )
        for event in list(ctrl.events)[sent:]
    ]

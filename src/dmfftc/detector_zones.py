"""The fault detector's zone rules (Sec. V), one kernel each for both loops.

A joint's health state is healthy, degraded or locked. :func:`zone` maps the observer's
σ̂ (or, on noisy encoders, the displacement ratio) to the zone it lies in, with the
hysteresis of the lock release; :func:`window_zone` answers only when a whole window
``q ± confidence·sd`` lies inside one zone (noisy encoders: docs/observer.md).
:class:`~dmfftc.detector.FaultDetector` calls them with its thresholds, and the compiled
loop (:mod:`dmfftc.engine_detect`) with the same thresholds packed in its parameters.
Hand-written on purpose (issue 12): they run inside the compiled loop at every step.
"""

from __future__ import annotations

from numba import njit

from dmfftc.kernel_options import LEAF

__all__ = ["DEGRADED", "HEALTHY", "LOCKED", "UNSURE", "window_zone", "zone"]

#: The health states (the detector's state codes).
HEALTHY, DEGRADED, LOCKED = 0, 1, 2
#: :func:`window_zone`: the window lies in no single zone.
UNSURE = -1


@njit(**LEAF)
def zone(
    state: int, s: float, lock: float, lock_release: float, degrade: float, recover: float
) -> int:
    """The zone of ``s`` for a joint in ``state``.

    Args:
        state: the joint's state now (:data:`HEALTHY`, :data:`DEGRADED` or :data:`LOCKED`).
        s: σ̂ (or the displacement ratio) [1].
        lock, lock_release, degrade, recover: the thresholds [1],
            ``lock < lock_release < degrade < recover``: below ``lock`` locked; a locked
            joint stays locked below ``lock_release``; below ``degrade`` degraded; a
            degraded joint recovers at ``recover``.
    """
    if state == LOCKED:
        if s >= recover:
            return HEALTHY
        return DEGRADED if s >= lock_release else LOCKED
    if s < lock:
        return LOCKED
    if state == DEGRADED:
        return HEALTHY if s >= recover else DEGRADED
    return DEGRADED if s < degrade else HEALTHY


@njit(**LEAF)
def window_zone(
    state: int,
    q: float,
    sd: float,
    confidence: float,
    lock: float,
    lock_release: float,
    degrade: float,
    recover: float,
) -> int:
    """The zone the window ``q ± confidence·sd`` lies in for a joint in ``state``, or
    :data:`UNSURE` (the thresholds as for :func:`zone`; ``sd`` the ratio's std [1])."""
    lo, hi = q - confidence * sd, q + confidence * sd
    if hi < lock:
        return LOCKED
    if lo >= recover:
        return HEALTHY
    if state == LOCKED:
        if hi < lock_release:
            return LOCKED
        return DEGRADED if lo >= lock_release and hi < degrade else UNSURE
    if state == DEGRADED:
        return DEGRADED if lo >= lock and hi < recover else UNSURE
    if lo >= degrade:
        return HEALTHY
    return DEGRADED if lo >= lock and hi < degrade else UNSURE

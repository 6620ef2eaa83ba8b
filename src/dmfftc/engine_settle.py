"""``FaultDetector.settle`` and ``release`` in the compiled loop (:mod:`dmfftc.engine_kernel`).

The part of online detection (:mod:`dmfftc.engine_detect`) that runs only when the believed
locks change, and allocates (the free columns of Ĵ and their SVD, as numpy's
``np.linalg.svd``): a joint believed locked is not driven, so it may have recovered unseen,
and the oldest lock beliefs are given up while the task is infeasible with them (the
controller's rank check, ``DMFFTCController.check_rank``) and, under encoder noise, while
the estimated free Jacobian is poorly conditioned (``σ_min/σ_max < release_conditioning``;
only beliefs at least ``probe_period`` old). Hand-written loops, as everything that runs
inside numba.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.detector_zones import HEALTHY, LOCKED
from dmfftc.engine_detect import (
    P_BLOWUP,
    P_J0_NORM,
    P_NOISY,
    P_PROBE_PERIOD,
    P_RANK_TOL,
    P_REL_COND,
    P_SIGMA0,
    T_BELIEVED,
    T_CANDIDATE,
    T_COUNT,
    T_DP,
    T_EFF,
    T_LOCKED_AT,
    T_S,
    T_SETTLED,
    T_STATE,
    T_Y,
    append_event,
    qp_bounds,
    restart_window,
)

__all__: list[str] = []  # the loop's own kernels (detect_settle)

_HEALTHY, _LOCKED = HEALTHY, LOCKED


@njit(cache=True)
def _free_singular_values(J, lock):  # type: ignore[no-untyped-def]
    """The singular values of ``J``'s columns not in ``lock`` (descending; empty if none)."""
    m, n = J.shape
    free = 0
    for j in range(n):
        if not lock[j]:
            free += 1
    if free == 0:
        return np.empty(0)
    Jf = np.empty((m, free))
    c = 0
    for j in range(n):
        if not lock[j]:
            for i in range(m):
                Jf[i, c] = J[i, j]
            c += 1
    return np.linalg.svd(Jf)[1]


@njit(cache=True)
def _feasible(det, J, lock):  # type: ignore[no-untyped-def]
    """``DMFFTCController.feasible(lock)`` on ``J``: 1 feasible, 0 not, -1 ``J`` blew up."""
    dp = det[T_DP]
    m, n = J.shape
    s2 = 0.0
    for i in range(m):
        for j in range(n):
            s2 += J[i, j] * J[i, j]
    if not math.sqrt(s2) <= dp[P_BLOWUP] * max(dp[P_J0_NORM], 1e-12):
        return -1
    free = 0
    for j in range(n):
        if not lock[j]:
            free += 1
    if free < m:
        return 0
    s = _free_singular_values(J, lock)
    return 1 if s[s.shape[0] - 1] > dp[P_RANK_TOL] * max(s[0], 1e-300) else 0


@njit(cache=True)
def _poor(det, J, lock):  # type: ignore[no-untyped-def]
    """``settle``'s ``poor(lock)``: under encoder noise, the free columns of ``J`` have
    ``σ_min < release_conditioning · σ_max`` (False without noise or without a lock)."""
    dp = det[T_DP]
    if dp[P_NOISY] == 0.0:
        return False
    any_lock = False
    for j in range(lock.shape[0]):
        any_lock = any_lock or lock[j]
    if not any_lock:
        return False
    s = _free_singular_values(J, lock)  # settle keeps a free joint (feasible, or no lock)
    return s.shape[0] > 0 and s[s.shape[0] - 1] < dp[P_REL_COND] * s[0]


@njit(cache=True)
def _release(det, i, t):  # type: ignore[no-untyped-def]
    """``FaultDetector.release(i + 1, t)``."""
    det[T_STATE][i] = _HEALTHY
    det[T_CANDIDATE][i] = -1
    det[T_COUNT][i] = 0.0
    det[T_EFF][i] = 1.0
    det[T_LOCKED_AT][i] = math.nan
    for r in range(3):  # observer.reset_joint(i)
        det[T_Y][r, i] = 0.0
        det[T_S][r, i] = det[T_DP][P_SIGMA0]
    restart_window(det, i)
    append_event(det, i, t, 3, 1.0)


@njit(cache=True)
def _oldest_first(at):  # type: ignore[no-untyped-def]
    """``np.argsort(at)``: the lock times ascending, NaN last, ties by joint (numpy's sort
    of fewer than 16 elements is this stable insertion sort)."""
    n = at.shape[0]
    order = np.arange(n)
    for a in range(1, n):
        v = order[a]
        b = a - 1
        while b >= 0 and (at[v] < at[order[b]] or (math.isnan(at[order[b]])
                                                  and not math.isnan(at[v]))):  # fmt: skip
            order[b + 1] = order[b]
            b -= 1
        order[b + 1] = v
    return order


@njit(cache=True)
def settle_kernel(det, J, t):  # type: ignore[no-untyped-def]
    """``FaultDetector.settle(feasible, J, t)`` into ``det``'s ``believed``; -1: ``J`` blew up.

    The oldest lock beliefs are given up until the task is feasible; then, under encoder
    noise, those at least ``probe_period`` old while the free Jacobian is poorly conditioned.
    """
    state, settled, lock = det[T_STATE], det[T_SETTLED], det[T_BELIEVED]
    n = state.shape[0]
    same = True
    for i in range(n):
        lock[i] = state[i] == _LOCKED
        if lock[i] != settled[i]:
            same = False
    if same:
        return 0
    f = _feasible(det, J, lock)
    if f < 0:
        return -1
    at = det[T_LOCKED_AT]
    if f == 0:
        order = _oldest_first(at)
        for r in range(n):
            j = order[r]
            if lock[j]:
                _release(det, j, t)
                lock[j] = False
                f = _feasible(det, J, lock)
                if f < 0:
                    return -1
                if f == 1:
                    break
    if _poor(det, J, lock):
        order = _oldest_first(at)  # after the releases above (their times are NaN now)
        old = t - det[T_DP][P_PROBE_PERIOD]
        for r in range(n):
            j = order[r]
            if lock[j] and at[j] <= old:
                _release(det, j, t)
                lock[j] = False
                if not _poor(det, J, lock):
                    break
    for i in range(n):
        settled[i] = lock[i]
    return 0


@njit(cache=True)
def detect_settle(det, t, J, known_locked, vmax):  # type: ignore[no-untyped-def]
    """The rest of ``detect_track`` when it returned 1: settle, then the QP's bounds.

    Returns -1 when the Jacobian estimate blew up (the runtime's EstimatorDivergedError),
    else 0.
    """
    if settle_kernel(det, J, t) < 0:
        return -1
    qp_bounds(det, known_locked, vmax)
    return 0

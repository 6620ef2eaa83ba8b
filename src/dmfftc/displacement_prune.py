"""The displacement scan of :func:`~dmfftc.displacement.displacement_scan` with the same
outputs for less work: windows that provably cannot pass are not evaluated.

Per joint ``i`` at sample ``k``, every window uses samples ``a … k`` with
``a ≥ lo = max(first_i, k + 2 − H, 0)``, and its statistics are differences of block
means of ``f_j = C[j+1] − C[j]`` (the residual ``e_j`` from ``CE``, the commanded
position ``p_j`` from ``CP``). Sliding maxima and minima of ``f`` over ``[lo, k]``
(monotone deques, amortised O(1) a sample) bound every window at once:

* ``|D| ≤ range(p over [a, k]) + ε`` and ``|r| ≤ range(e over [a, k]) + ε``, where
  ``ε = 1e-14 (F + M)`` covers the rounding of the prefix sums and of the four-term
  difference (``F`` the largest ``|f|``, ``M`` a bound on ``|C|`` over the region: the
  exact error is below ``1.1e-15 (F + M)``), and a factor ``1 + 1e-12`` the rounding of the
  bound itself.
* A window is tested only if ``|D| ≥ T = max(min_step, min_speed)`` (``B + G ≥ 1``):
  the windows whose span ``2B + G`` is at most ``s*``, the longest suffix of the region
  over which the range of ``p`` is below ``T`` (read off the deques from the back), are
  skipped.
* A lock needs ``ρ̂ ≤ ratio < 1/2``, hence ``|r| ≥ |D| / 2 ≥ T / 2`` (``q = 1 + r/D`` in
  floating point is then ≥ 1/2); with the range of ``e`` over the whole region below that,
  no window locks (a healthy joint without encoder noise: ``e`` is rounding).
* A lock needs, more sharply, ``|r| ≥ (1 − ratio) |D|``. Over a run of samples in which
  the commanded position moves one way by at least ``δ`` a sample (the joint's monotone
  run: every increment of p of one sign and ``|Δp| ≥ δ``), a window inside the run has
  ``|D| ≥ (B + G) δ``, so no window of the run with ``(B + G) δ − ε > (range(e) + ε) /
  (1 − ratio)`` locks (``δ`` the least increment of the run's last two blocks of ``H``
  samples, which cover the region). This is the bound that prunes on noisy encoders, where the range
  of e is the noise's (a few σθ) but the displacement of a moving joint grows with the
  window: once the ratio window is known, the lock search stops at about
  ``2 range(e) / ((1 − ratio) δ)`` samples of span instead of testing every window.
* The remaining windows are evaluated in order of span (ties in the scan's order), each
  with the scan's own arithmetic, and the joint stops once its lock is found (or
  impossible) and its ratio window (the shortest with ``std(ρ̂) ≤ std_target``) is found.

So ``lock``, ``rho`` and ``rho_std`` are those of the full scan bit for bit
(``tests/test_displacement_prune.py`` checks it on random and recorded sequences). A
non-finite ``f`` in the region turns the pruning off until it has left. Hand-written
numba (as every compiled kernel of dmfftc), leaf kernels (``kernel_options.LEAF``: they
allocate nothing, and a call does not count references of its many arrays).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from dmfftc.kernel_options import LEAF

#: The kernels here are the detector's own (they check nothing and keep state across calls:
#: :class:`dmfftc.displacement.DisplacementTest` is the checked entry).
__all__ = ["MONOTONE", "PRUNE_SLOTS"]

#: A window is tested only if its commanded displacement is at least this fraction of
#: the commanded path length (the command does not reverse inside it).
MONOTONE = 0.5
#: Rows of the integer state ``DQS`` (n columns): deque heads (4), counts (4), the next
#: sample to push, the sample from which pruning is safe again (after a non-finite f), the
#: first sample of the joint's monotone run of p, the run's sign (0: no run) and the first
#: sample of the run's current block of H samples.
PRUNE_SLOTS = 13
_NEXT, _BAD, _RUN, _RSIGN, _BLOCK = 8, 9, 10, 11, 12
#: A lock needs ``|r| ≥ (1 − ratio)|D|``; this margin covers ``q``'s rounding.
_Q_MARGIN = 1e-9
#: Relative and absolute-per-magnitude slack of the bounds (module docstring).
_REL = 1e-12
_ABS = 1e-14


def window_order(
    Bs: NDArray[np.int64], Gs: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Windows by span ``2B + G`` (stable), and ``after[s]``: how many have span ≤ ``s``."""
    spans = 2 * Bs + Gs
    order = np.argsort(spans, kind="stable").astype(np.int64)
    top = int(spans.max()) if spans.size else 0
    after = np.searchsorted(spans[order], np.arange(top + 2), side="right").astype(np.int64)
    return order, after


def prune_state(H: int, n: int) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """Empty deques for rings of ``H`` rows and ``n`` joints: ``(FV, DQ, DQS)``.

    With ``L`` the power of two ≥ ``H``: ``FV`` (2, L + 1, n) holds ``f`` of ``e`` and ``p``
    by sample ``j mod L`` (its rows 0 … L − 1; ``FV[0, L]`` and ``FV[1, L]`` the least
    ``|Δp|`` of each joint's monotone run over its previous and its current block of ``H``
    samples, so that together they cover the region); ``DQ`` (4, L, n) the sample indices
    of the max/min deques of ``e`` and of ``p``; ``DQS`` their heads, counts, the next
    sample to push, the end of a non-finite stretch and the monotone run's first sample,
    sign and current block.
    """
    L = 1 << max(int(H) - 1, 1).bit_length()  # a power of two ≥ H: slots by a mask, no division
    FV = np.zeros((2, L + 1, n))
    return FV, np.zeros((4, L, n), np.int64), np.zeros((PRUNE_SLOTS, n), np.int64)


@njit(**LEAF)
def _push(FV, DQ, DQS, d, src, j, i, M):  # type: ignore[no-untyped-def]
    """Append sample ``j`` to deque ``d`` (even: max, odd: min) of signal ``src``."""
    v = FV[src, j & M, i]
    head, cnt = DQS[d, i], DQS[4 + d, i]
    top = d == 0 or d == 2
    while cnt > 0:
        w = FV[src, DQ[d, (head + cnt - 1) & M, i] & M, i]
        if (top and w <= v) or (not top and w >= v):
            cnt -= 1
        else:
            break
    DQ[d, (head + cnt) & M, i] = j
    DQS[4 + d, i] = cnt + 1


@njit(**LEAF)
def _evict(DQ, DQS, d, lo, i, M):  # type: ignore[no-untyped-def]
    """Drop the samples before ``lo`` from the front of deque ``d``."""
    head, cnt = DQS[d, i], DQS[4 + d, i]
    while cnt > 0 and DQ[d, head, i] < lo:
        head = (head + 1) & M
        cnt -= 1
    DQS[d, i], DQS[4 + d, i] = head, cnt


@njit(**LEAF)
def _front(FV, DQ, DQS, d, src, i, M):  # type: ignore[no-untyped-def]
    """The extreme value of deque ``d`` over the region (its front)."""
    return FV[src, DQ[d, DQS[d, i], i] & M, i]


@njit(**LEAF)
def _quiet_span(FV, DQ, DQS, i, k, lo, M, T, slack):  # type: ignore[no-untyped-def]
    """Longest ``s`` such that ``p`` has range ``(· + slack)(1 + _REL) < T`` over ``[k+1−s, k]``.

    Walks the max and min deques of ``p`` (2, 3) from the back; each event is an index at
    which the suffix maximum or minimum changes.
    """
    hm, cm = DQS[2, i], DQS[6, i]
    hn, cn = DQS[3, i], DQS[7, i]
    pm, pn = cm - 1, cn - 1  # positions (from the head) of the element ≥ a
    vmax = FV[1, DQ[2, (hm + pm) & M, i] & M, i]
    vmin = FV[1, DQ[3, (hn + pn) & M, i] & M, i]
    if not ((vmax - vmin + slack) * (1.0 + _REL) < T):
        return 0
    while pm > 0 or pn > 0:
        jm = DQ[2, (hm + pm - 1) & M, i] if pm > 0 else -1
        jn = DQ[3, (hn + pn - 1) & M, i] if pn > 0 else -1
        j = max(jm, jn)
        if jm == j:
            pm -= 1
            vmax = FV[1, jm & M, i]
        if jn == j:
            pn -= 1
            vmin = FV[1, jn & M, i]
        if not ((vmax - vmin + slack) * (1.0 + _REL) < T):
            return k - j
    return k + 1 - lo


@njit(**LEAF)
def displacement_scan_pruned(  # type: ignore[no-untyped-def]
    CE,
    CP,
    CQ,
    k,
    first,
    Bs,
    Gs,
    sigma,
    sigmas,
    ratio,
    conf,
    belief,
    min_step,
    min_speed,
    std_target,
    order,
    after,
    FV,
    DQ,
    DQS,
    lock,
    rho,
    rho_std,
):
    """:func:`~dmfftc.displacement.displacement_scan` (same arguments, same outputs), pruned.

    ``order``, ``after``: :func:`window_order` of ``Bs``, ``Gs``; ``FV``, ``DQ``, ``DQS``:
    :func:`prune_state`, updated in place (call once per sample ``k``, in order; the
    deques push every sample since the last call that the windows may still use).
    """
    H = CE.shape[0]
    n = CE.shape[1]
    kp = (k + 1) % H
    M = DQ.shape[1] - 1  # the deques' mask (prune_state)
    T = max(min_step, min_speed)
    lock_prunable = ratio < 0.5 and conf >= 0.0
    nw = order.shape[0]
    for i in range(n):
        lock[i] = False
        rho[i] = math.nan
        rho_std[i] = math.inf
        lo = max(first[i], k + 2 - H, 0)
        for d in range(4):
            _evict(DQ, DQS, d, lo, i, M)
        j0 = max(DQS[_NEXT, i], lo)
        for j in range(j0, k + 1):  # the new samples' f = C[j+1] − C[j]
            r0 = kp - 1 - (k - j)  # row j % H without a division (k − j < H)
            if r0 < 0:
                r0 += H
            r2 = r0 + 1 if r0 + 1 < H else 0
            fe = CE[r2, i] - CE[r0, i]
            fp = CP[r2, i] - CP[r0, i]
            # the monotone run of p (its previous sample pushed: j − 1 ≥ 0 and in order)
            if j > 0 and (j > j0 or j0 == DQS[_NEXT, i]):
                inc = fp - FV[1, (j - 1) & M, i]
                sign = 1 if inc > 0.0 else (-1 if inc < 0.0 else 0)  # NaN: 0
                step = abs(inc)
                if sign != 0 and sign == DQS[_RSIGN, i]:
                    if j - DQS[_BLOCK, i] >= H:  # a new block of H: the one before forgotten
                        FV[0, M + 1, i], FV[1, M + 1, i] = FV[1, M + 1, i], step
                        DQS[_BLOCK, i] = j
                    else:
                        FV[1, M + 1, i] = min(FV[1, M + 1, i], step)
                else:  # a new run: both blocks' least |Δp| start from this increment
                    DQS[_RUN, i], DQS[_RSIGN, i], DQS[_BLOCK, i] = j - 1, sign, j
                    FV[0, M + 1, i], FV[1, M + 1, i] = step, step
            else:
                DQS[_RUN, i], DQS[_RSIGN, i] = j, 0
            FV[0, j & M, i] = fe
            FV[1, j & M, i] = fp
            if not (math.isfinite(fe) and math.isfinite(fp)):
                DQS[_BAD, i] = j + H
            for d in range(4):
                _push(FV, DQ, DQS, d, d // 2, j, i, M)
        DQS[_NEXT, i] = max(DQS[_NEXT, i], k + 1)
        skip = 0  # windows (in span order) that cannot pass |D| ≥ T
        can_lock = True
        run_span, delta, lock_thr = 0, 0.0, math.inf  # the monotone run's bound (docstring)
        if k >= DQS[_BAD, i] and DQS[4, i] > 0 and DQS[6, i] > 0:
            emax, emin = _front(FV, DQ, DQS, 0, 0, i, M), _front(FV, DQ, DQS, 1, 0, i, M)
            pmax, pmin = _front(FV, DQ, DQS, 2, 1, i, M), _front(FV, DQ, DQS, 3, 1, i, M)
            width = k + 1 - lo
            Fe = max(abs(emax), abs(emin))
            Fp = max(abs(pmax), abs(pmin))
            se = _ABS * (Fe + (abs(CE[kp, i]) + width * Fe) * (1.0 + _REL))
            sp = _ABS * (Fp + (abs(CP[kp, i]) + width * Fp) * (1.0 + _REL))
            if lock_prunable and (emax - emin + se) * (1.0 + _REL) < 0.5 * T:
                can_lock = False
            s_star = _quiet_span(FV, DQ, DQS, i, k, lo, M, T, sp)
            skip = after[min(s_star, after.shape[0] - 1)]
            if lock_prunable and DQS[_RSIGN, i] != 0:
                # windows inside the run (span ≤ run_span) with (B + G) δ > lock_thr cannot
                # lock: |D| ≥ (B + G) δ − sp there, |r| ≤ range(e) + se everywhere
                run_span = k + 1 - max(DQS[_RUN, i], lo)
                # the least |Δp| of the run's last two blocks of H samples: over the region
                delta = min(FV[0, M + 1, i], FV[1, M + 1, i]) * (1.0 - _REL) - _ABS * Fp
                reach = (emax - emin + se) * (1.0 + _REL) / ((1.0 - ratio) * (1.0 - _Q_MARGIN))
                lock_thr = (reach + sp) * (1.0 + _REL)
        good = False
        best = -1.0
        best_w = nw
        whole = run_span >= k + 1 - lo  # the run covers every window of the region
        for o in range(skip, nw):
            if good and (lock[i] or not can_lock):
                break
            w = order[o]
            B = Bs[w]
            G = Gs[w]
            if good and delta > 0.0 and run_span >= (2 * B + G) and (B + G) * delta > lock_thr:
                if whole and (2 * B + G) * delta > 2.0 * lock_thr:
                    break  # every later window has B + G ≥ (2B + G) / 2: none can lock
                continue
            a = k + 1 - 2 * B - G  # first sample of the reference block
            if a < k + 2 - H or a < 0 or a < first[i]:
                continue
            e0 = kp - B  # rows (k + 1 − B), (a + B), a mod H without a division (2B + G < H)
            if e0 < 0:
                e0 += H
            r1 = e0 - G
            if r1 < 0:
                r1 += H
            a0 = r1 - B
            if a0 < 0:
                a0 += H
            s = sigma * math.sqrt(2.0 / B)
            D = (CP[kp, i] - CP[e0, i] - CP[r1, i] + CP[a0, i]) / B
            aD = abs(D)
            if aD < min_step or aD < min_speed * (B + G):
                continue
            path = (CQ[kp, i] - CQ[e0, i] - CQ[r1, i] + CQ[a0, i]) / B
            monotone = aD >= MONOTONE * path
            r = (CE[kp, i] - CE[e0, i] - CE[r1, i] + CE[a0, i]) / B  # M − D
            q = 1.0 + r / D
            if (
                (monotone or belief[i] >= 1.0)
                and q + conf * s / aD <= ratio
                and (belief[i] - q) * aD >= sigmas * s
            ):
                lock[i] = True
            if not monotone or good:
                continue
            sd = s / aD
            if sd <= std_target:  # the shortest such window (span order): the ratio
                good = True
                rho[i] = q
                rho_std[i] = sd
            else:
                info = aD / s if s > 0 else aD * 1e300
                if info > best or (info == best and w < best_w):
                    best = info
                    best_w = w
                    rho[i] = q
                    rho_std[i] = sd

"""The arithmetic of one frame of the motion check, Eq. (H1), in one compiled call.

:class:`dmfftc.runtime.health.MotionCheck` runs at every accepted sample of the readable loop
and of the streaming runtime; with numpy its per-frame terms were a dozen small array
operations (about a third of a runtime step). Hand-written numba as every kernel of the
package; the sums run left to right, so they differ from numpy's (BLAS) order in the last
bit, which moves the statistic ``z`` by about 1e-16 of itself: a flag (``z > 5`` held for a
second) could only differ at an exact tie.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.kernel_options import LEAF

__all__ = ["motion_replay", "motion_terms"]


@njit(**LEAF)
def motion_terms(J0, th, th0, r, r0, r2, t2, rel2, floor2):  # type: ignore[no-untyped-def]
    """``(‖ε‖², denominator)`` of one frame of Eq. (H1).

    ``ε = (r − r0) − Ĵ0 (θ − θ0)``; the denominator is ``2mσr² + 2σθ²‖Ĵ0‖_F²
    + c²‖Ĵ0 Δθ‖² + ε0²`` with ``r2 = σr²``, ``t2 = σθ²``, ``rel2 = c²``, ``floor2 = ε0²``.
    A numerator that is not finite (a blown-up Ĵ) is returned as ``inf``.

    Args:
        J0: the estimate held at the earlier frame (m, n) [m/rad].
        th, th0: joint angles at the two frames (n,) [rad]; r, r0: positions (m,) [m].
        r2, t2, rel2, floor2: the terms' constants (see above).
    """
    m, n = J0.shape
    num = 0.0
    jj = 0.0
    pp = 0.0
    for i in range(m):
        p = 0.0
        for j in range(n):
            c = J0[i, j]
            p += c * (th[j] - th0[j])
            jj += c * c
        e = (r[i] - r0[i]) - p
        num += e * e
        pp += p * p
    if not math.isfinite(num):
        num = math.inf
    return num, 2.0 * m * r2 + 2.0 * t2 * jj + rel2 * pp + floor2


# nogil: a campaign's threads (dmfftc.batch_pool) build their episodes' results at once
@njit(cache=True, nogil=True)
def motion_replay(  # type: ignore[no-untyped-def]
    accepted, tm, pt, theta, r, J, consts, hist_max
):
    """:meth:`dmfftc.runtime.health.MotionCheck.update` over a logged run: the first flag.

    The fast engine's loop does not call the motion check (it changes no command while
    ``health.on_loss = "continue"``); this runs it afterwards on what the loop logged, with
    the class's arithmetic in its order (its deques as index ranges, its running sums
    added to and taken from in the same sequence, :func:`motion_terms` per frame), so the
    flag falls on the same sample with the same ``z`` (``tests/test_motion_check.py``).

    Args:
        accepted: (K,) whether sample ``k`` passed the gate (the runtime calls ``update``
            only then).
        tm: (K,) the samples' clock [s] (``Measurement.t``, else the runtime's ``k φ``).
        pt: (K,) the position's stamp ``Measurement.position_t`` [s]; NaN for ``None``.
        theta: (K, n) measured joint angles [rad]; r: (K, m) measured positions [m].
        J: (K, m, n) the estimate after step ``k`` [m/rad] (what ``update`` is given).
        consts: ``(σr², σθ², c², ε0², window [s], limit, lag [s], frames, persist [s])``.
        hist_max: the length of the class's history of angles (its ``deque`` maxlen).

    Returns:
        ``(k, z)``: the sample at which ``update`` first returns True and ``z`` then, or
        ``(-1, nan)``.
    """
    r2, t2, rel2, floor2 = consts[0], consts[1], consts[2], consts[3]
    window, limit, lag, frames_min, persist = consts[4], consts[5], consts[6], consts[7], consts[8]
    K = accepted.shape[0]
    hist = np.empty(hist_max, np.int64)  # ring of the accepted samples, newest at hn - 1
    hn = 0  # samples pushed so far
    fk = np.empty(K, np.int64)  # frames: the sample of (t, r, J) and that of its angles
    fth = np.empty(K, np.int64)
    fh = ft = 0
    tt, tn, td = np.empty(K), np.empty(K), np.empty(K)  # the window's terms
    th_ = te = 0
    num_s = den_s = 0.0
    last_pt = math.nan
    have_first = False
    t_first = 0.0
    above = False
    above_since = 0.0
    for k in range(K):
        if not accepted[k]:
            continue
        t = tm[k]
        hist[hn % hist_max] = k
        hn += 1
        p = pt[k]
        has_pt = not math.isnan(p)
        if has_pt:
            if p == last_pt:
                continue
            last_pt = p
        tau = t
        if has_pt and not (t < p):  # min(position_t, t)
            tau = p
        kth = -1
        for back in range(min(hn, hist_max)):  # MotionCheck._theta_at: newest first
            h = hist[(hn - 1 - back) % hist_max]
            if tm[h] <= tau + 1e-9:
                kth = h
                break
        if kth < 0:
            continue
        fk[ft], fth[ft] = k, kth
        ft += 1
        while ft - fh > 2 and tm[fk[fh + 1]] <= t - lag + 1e-9:
            fh += 1  # keep the newest frame at least MOTION_LAG back
        k0 = fk[fh]
        if tm[k0] >= t:
            continue
        num, den = motion_terms(
            J[k0], theta[kth], theta[fth[fh]], r[k], r[k0], r2, t2, rel2, floor2
        )
        if not have_first:
            have_first, t_first = True, t
        tt[te], tn[te], td[te] = t, num, den
        te += 1
        num_s += num
        den_s += den
        while te > th_ and tt[th_] < t - window - 1e-9:
            num_s -= tn[th_]
            den_s -= td[th_]
            th_ += 1
        if te - th_ < frames_min or t - t_first < window - 1e-9:
            continue
        z = num_s / max(den_s, 1e-300) if math.isfinite(num_s) else math.inf
        if z <= limit:
            above = False
            continue
        if not above:
            above, above_since = True, t
        if t - above_since >= persist - 1e-9:
            return k, z
    return -1, math.nan

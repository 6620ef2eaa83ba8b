"""Sensors, measurement gate and safety clamp of the compiled loop (:mod:`dmfftc.engine_kernel`).

:func:`sense_kernel` is :class:`~dmfftc.sensors.SensedPlant`'s ``_sense`` on the kernel's
state: noisy encoders and a camera with its own rate, noise and latency. The noise is not
drawn here: :mod:`dmfftc.engine` draws it in Python, all at once, from the very
``numpy.random.Generator`` streams the readable plant uses (after motor babbling has used
them), and the kernel adds it in the same order (one draw of ``(N, n)`` gives the same
numbers as ``N`` draws of ``(n,)``; tested). :func:`gate_kernel` is the glue of
:meth:`dmfftc.runtime.guard.MeasurementGate.check` around its own compiled test
(:func:`~dmfftc.runtime.guard.gate_test_kernel`); the clamp is
:func:`~dmfftc.runtime.safety.clamp_kernel` itself. Hand-written loops, as everything that
runs inside numba.
"""

from __future__ import annotations

import math

from numba import njit

from dmfftc.kernel_options import LEAF
from dmfftc.runtime.guard import gate_sent_kernel, gate_test_kernel

#: Slots of the sensors' integer state ``si``.
(S_SENSED, S_ENC, S_CAM, S_HAS_RATE, S_LAT_SAMPLES, S_NEXT, S_USED, S_HEAD, S_LEN, S_RUN,
 S_OUTLIERS, S_STALE, S_REACQUIRE, S_EROW, S_REACQUIRED, S_STALE_RUN) = range(16)  # fmt: skip
#: Slots of the sensors' float state ``sf``.
(F_TIME, F_HELD_T, F_GATE_T, F_R_TIME, F_CLOCK, F_JOINT_TOL, F_SLACK, F_R_TOL0, F_EE_SPEED,
 F_RATE, F_LATENCY, F_TOL, F_LAST_GAP, F_STALE_AFTER) = range(14)  # fmt: skip
#: Gate verdicts (those of :mod:`dmfftc.runtime.guard`).
ACCEPTED, NONFINITE, OUTLIER, STALE = 0, 1, 2, 3


@njit(**LEAF)
def sense_kernel(theta, pos, dt, sense):  # type: ignore[no-untyped-def]
    """``SensedPlant.step``'s sensing after a plant step of ``dt`` [s], into ``sense``'s buffers.

    ``sense`` is the tuple of :func:`dmfftc.engine_kernel._episode_kernel`
    (``(σθ z, σr z, si, sf, pending times, pending samples, held sample, measured θ,
    measured r, gate θ, gate r, gate |motion|, gate Σ commanded motion, gate speeds, …)``):
    each step takes the next row of the pre-drawn encoder noise ``σθ z`` [rad], each camera
    sample the next row of ``σr z`` [m].
    """
    enc, cam, si, sf, pend_t = sense[0], sense[1], sense[2], sense[3], sense[4]
    pend_v, held, mtheta, mpos = sense[5], sense[6], sense[7], sense[8]
    n, m = theta.shape[0], pos.shape[0]
    if si[S_SENSED] == 0:
        for j in range(n):
            mtheta[j] = theta[j]
        for i in range(m):
            mpos[i] = pos[i]
        return
    sf[F_TIME] += dt
    time, tol = sf[F_TIME], sf[F_TOL]
    L = pend_t.shape[0]
    rate = sf[F_RATE]
    if si[S_HAS_RATE] == 0 or time >= si[S_NEXT] / rate - tol:  # _camera_due
        slot = (si[S_HEAD] + si[S_LEN]) % L  # _take_sample
        pend_t[slot] = time
        if si[S_CAM] != 0:
            u = si[S_USED]
            for i in range(m):
                pend_v[slot, i] = pos[i] + cam[u, i]
            si[S_USED] = u + 1
        else:
            for i in range(m):
                pend_v[slot, i] = pos[i]
        si[S_LEN] += 1
        if si[S_HAS_RATE] != 0:
            si[S_NEXT] = math.floor((time + tol) * rate) + 1
    lat_k = si[S_LAT_SAMPLES]
    while si[S_LEN] > 0 and (  # _deliver
        si[S_LEN] > lat_k if lat_k > 0 else pend_t[si[S_HEAD]] + sf[F_LATENCY] <= time + tol
    ):
        h = si[S_HEAD]
        sf[F_HELD_T] = pend_t[h]
        for i in range(m):
            held[i] = pend_v[h, i]
        si[S_HEAD] = (h + 1) % L
        si[S_LEN] -= 1
    for i in range(m):
        mpos[i] = held[i]
    if si[S_ENC] != 0:
        r = si[S_EROW]
        for j in range(n):
            mtheta[j] = theta[j] + enc[r, j]
        si[S_EROW] = r + 1
    else:
        for j in range(n):
            mtheta[j] = theta[j]


@njit(**LEAF)
def gate_kernel(mtheta, mpos, dt, sense):  # type: ignore[no-untyped-def]
    """``MeasurementGate.check`` on the sample ``(mtheta, mpos)``: a verdict above.

    The time stamp is the sensors' control time (``NaN``: none, ideal sensors).
    """
    si, sf = sense[2], sense[3]
    g_theta, g_r, moved, cmd_sum = sense[9], sense[10], sense[11], sense[12]
    t = sf[F_TIME] if si[S_SENSED] != 0 else math.nan
    g_t = sf[F_GATE_T]
    if not math.isnan(t) and not math.isnan(g_t) and not t > g_t:
        si[S_STALE] += 1
        return STALE
    r_gap = max(sf[F_CLOCK] - sf[F_R_TIME], dt)
    r_tol = sf[F_R_TOL0] + sf[F_EE_SPEED] * r_gap
    code = gate_test_kernel(mtheta, mpos, g_theta, g_r, moved, cmd_sum, sf[F_JOINT_TOL],
                        sf[F_SLACK], r_tol)  # fmt: skip
    if code == 1:
        return NONFINITE
    if code == 2:  # a bit-identical repeat while commanded (MeasurementGate.check)
        si[S_STALE_RUN] += 1
        if math.isnan(t) and si[S_STALE_RUN] < si[S_REACQUIRE]:
            si[S_STALE] += 1
            return STALE
        if math.isnan(t):
            si[S_REACQUIRED] += 1
        code = 0
    if code == 3:
        si[S_RUN] += 1
        if si[S_RUN] < si[S_REACQUIRE]:
            si[S_OUTLIERS] += 1
            return OUTLIER
        si[S_REACQUIRED] += 1
        code = 4  # reacquired: taken as it is
    # the gap since the last accepted sample (MeasurementGate.last_gap)
    sf[F_LAST_GAP] = t - g_t if not (math.isnan(t) or math.isnan(g_t)) else sf[F_CLOCK]
    for j in range(g_theta.shape[0]):
        g_theta[j] = mtheta[j]
    sf[F_GATE_T] = t
    if code == 4:
        for i in range(g_r.shape[0]):
            g_r[i] = mpos[i]
        sf[F_R_TIME] = sf[F_CLOCK]
    for j in range(moved.shape[0]):  # _clock_reset
        moved[j] = 0.0
        cmd_sum[j] = 0.0
    sf[F_R_TIME] -= sf[F_CLOCK]
    sf[F_CLOCK] = 0.0
    si[S_RUN] = 0
    si[S_STALE_RUN] = 0
    return ACCEPTED


@njit(**LEAF)
def sent_kernel(cmd, dt, sense):  # type: ignore[no-untyped-def]
    """``MeasurementGate.sent``: record the command [rad/s] sent for the coming gap."""
    gate_sent_kernel(cmd, dt, sense[13], sense[12], sense[11])
    sense[3][F_CLOCK] += dt

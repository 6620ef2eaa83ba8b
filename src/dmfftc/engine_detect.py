"""Online fault detection (``detect = true``) in the compiled loop (:mod:`dmfftc.engine_kernel`).

The mathematics is the readable path's own kernels: the observer's Eqs. (61)–(66) are
:func:`~dmfftc.observer.observer_update` and the sliding-window displacement test is
:func:`~dmfftc.displacement_prune.displacement_scan_pruned` (the full scan's outputs for
less work), called as
:class:`~dmfftc.observer.JointStateObserver` and :class:`~dmfftc.displacement.DisplacementTest`
call them. What is here is the glue of :class:`~dmfftc.detector.FaultDetector` (zones,
persistence, hysteresis, the lock test, probes) and of the runtime's ``Controller._track``
(believed locks, degraded speed bounds), on the arrays of :func:`detect_arguments`;
``settle`` and ``release`` (the part that allocates) are in :mod:`dmfftc.engine_settle`.
On noise-free encoders σ̂ decides the zones (the paper's detector); under encoder noise the
displacement ratio does (its confidence interval inside a zone,
``FaultDetector._window_zone``) and ``settle`` also releases old lock beliefs on a poorly
conditioned free Jacobian. Hand-written loops, as everything that runs inside numba.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from dmfftc.detector_zones import DEGRADED, HEALTHY, LOCKED, window_zone, zone
from dmfftc.displacement_prune import displacement_scan_pruned
from dmfftc.kernel_options import LEAF
from dmfftc.observer import observer_update

__all__ = ["DP_SIZE", "EVENT_CODES", "detect_arguments"]  # the per-step kernels are the loop's own

#: Event kinds in the event buffer's column 2 (``DetectionEvent.kind``).
EVENT_CODES = ("locked", "degraded", "recovered", "released")
_HEALTHY, _DEGRADED, _LOCKED = HEALTHY, DEGRADED, LOCKED
#: Slots of the float parameters ``dp``.
(P_DT, P_MU3, P_K1, P_K2, P_MIN_CMD, P_SLO, P_SHI, P_LOCK, P_LOCK_REL, P_DEGRADE, P_RECOVER,
 P_PERSIST_H, P_PERSIST_D, P_PERSIST_L, P_EFF_TAU, P_PROBE_SPEED, P_PROBE_PERIOD,
 P_PROBE_DUR, P_SIGMA0, P_D_SIGMA, P_D_SIGMAS, P_D_RATIO, P_D_CONF, P_D_MIN_STEP,
 P_D_MIN_SPEED, P_D_STD, P_BLOWUP, P_J0_NORM, P_RANK_TOL, P_NOISY, P_CONF, P_STD_MAX,
 P_REL_COND) = range(33)  # fmt: skip
#: Length of ``dp``.
DP_SIZE = 33
#: Slots of the integer state ``di``.
(D_ON, D_ORDER, D_FAST_LOCK, D_FAST_SAMPLES, D_OBS_K, D_OBS_STEPS, D_DISP_K, D_EVENTS,
 D_OVERFLOW, D_TRACKED) = range(10)  # fmt: skip
#: Event buffer capacity (a run with more events is re-run by the readable loop).
EVENT_CAPACITY = 1024
#: Positions in the detector's state tuple ``det``.
(T_DP, T_DI, T_THETA_PREV, T_Y, T_S, T_E, T_EXCITED, T_CE, T_CP, T_CQ, T_Q, T_FIRST, T_P,
 T_THETA0, T_DLOCK, T_RHO, T_RHO_STD, T_BELIEF, T_BS, T_GS, T_STATE, T_CANDIDATE, T_FAST,
 T_COUNT, T_EFF, T_LOCKED_AT, T_SETTLED, T_EVENTS, T_WANT, T_QLIM, T_LAST, T_SCALE,
 T_LOG_SIGMA, T_LOG_Y, T_LOG_BELIEVED, T_BELIEVED, T_SIGMA, T_ORDER, T_AFTER, T_FV, T_DQ,
 T_DQS) = range(42)  # fmt: skip


def detect_arguments(
    detector: Any, blowup_ratio: float, J0_norm: float, rank_tol: float, n: int, N: int
) -> tuple[np.ndarray, ...]:
    """The detector's state for the kernel (the tuple ``det``): a copy of ``detector`` reset.

    ``detector`` ``None`` (``detect = false``): placeholders of the same kinds that the kernel
    does not read, but ``want`` and ``qlim`` (the locked set and speed limits the QP gets).
    ``blowup_ratio``, ``J0_norm`` and ``rank_tol`` are the controller's rank check's
    (``DMFFTCController.check_rank``, run by ``FaultDetector.settle``).
    """
    f1, i1, b1 = np.zeros(1), np.zeros(1, np.int64), np.zeros(1, np.bool_)
    f2, b2 = np.zeros((1, 1)), np.zeros((1, 1), np.bool_)
    tail = (np.zeros((EVENT_CAPACITY, 4)), np.zeros(n, np.bool_), np.full(n, np.inf),
            np.zeros(n), np.ones(n))  # fmt: skip
    if detector is None:
        return (np.zeros(DP_SIZE), np.zeros(10, np.int64), f1, f2, f2, f1, b1, f2, f2, f2, f1, i1,
                f1, f1, b1, f1, f1, f1, i1, i1, i1, i1, i1, f1, f1, f1, b1, *tail, f2, f2, b2,
                b1, f1, i1, i1, np.zeros((1, 1, 1)), np.zeros((1, 1, 1), np.int64),
                np.zeros((1, 1), np.int64))  # fmt: skip
    obs, disp = detector.observer, detector.displacement
    dp = np.array([obs.dt, obs.mu3, obs.k1, obs.k2, obs.min_command, obs.sigma_bounds[0],
                   obs.sigma_bounds[1], detector.lock_level, detector.lock_release,
                   detector.degrade_level, detector.recover_level,
                   detector.recover_persistence, detector.degrade_persistence,
                   detector.lock_persistence, detector.effectiveness_tau,
                   detector.probe_speed, detector.probe_period, detector.probe_duration,
                   obs.sigma0, disp.noise_std, disp.sigmas, disp.ratio, disp.conf,
                   disp.min_step, disp.min_speed * disp.dt, disp.std_target, blowup_ratio,
                   J0_norm, rank_tol, 1.0 if obs.noise_std > 0 else 0.0, detector.confidence,
                   detector.sigma_std_max, detector.release_conditioning])  # fmt: skip
    di = np.array([1, obs.order, int(detector.fast_lock), detector.fast_samples, obs._k,
                   obs.steps, disp._k, 0, 0, 0], dtype=np.int64)  # fmt: skip
    return (dp, di, obs._theta_prev.copy(), obs._Y.copy(), obs._S.copy(), obs._E.copy(),
            obs._excited.copy(), disp._CE.copy(), disp._CP.copy(), disp._CQ.copy(),
            disp._q.copy(), disp._first.copy(), disp._p.copy(), disp._theta0.copy(),
            disp.lock.copy(), disp.rho.copy(), disp.rho_std.copy(), disp.belief.copy(),
            disp._Bs.copy(), disp._Gs.copy(), detector._state.copy(),
            detector._candidate.copy(), detector._fast_count.copy(), detector._count.copy(),
            detector._eff.copy(), detector._locked_at.copy(), detector._settled.copy(), *tail,
            np.ones((N + 1, n)), np.zeros((N + 1, n)), np.zeros((N + 1, n), np.bool_),
            np.zeros(n, np.bool_), np.zeros(n), disp._order.copy(), disp._after.copy(),
            disp._FV.copy(), disp._DQ.copy(), disp._DQS.copy())  # fmt: skip


@njit(**LEAF)
def append_event(det, i, t, kind, eff):  # type: ignore[no-untyped-def]
    """Append the event (joint ``i + 1``, ``t`` [s], ``EVENT_CODES[kind]``, ``eff``)."""
    di, ev = det[T_DI], det[T_EVENTS]
    c = di[D_EVENTS]
    if c >= ev.shape[0]:
        di[D_OVERFLOW] = 1
        return
    ev[c, 0], ev[c, 1], ev[c, 2], ev[c, 3] = i + 1, t, kind, eff
    di[D_EVENTS] = c + 1


@njit(**LEAF)
def restart_window(det, i):  # type: ignore[no-untyped-def]
    """``DisplacementTest.restart(i)``."""
    det[T_FIRST][i] = max(det[T_DI][D_DISP_K], 0)


@njit(**LEAF)
def _transition(det, i, zone, now):  # type: ignore[no-untyped-def]
    """``FaultDetector._transition``: joint ``i`` goes to ``zone`` at ``now`` [s]."""
    restart_window(det, i)
    det[T_FAST][i] = 0
    det[T_STATE][i] = zone
    det[T_CANDIDATE][i] = -1
    det[T_COUNT][i] = 0.0
    if zone == _LOCKED:
        det[T_LOCKED_AT][i] = now
        append_event(det, i, now, 0, 0.0)
    elif zone == _DEGRADED:
        det[T_LOCKED_AT][i] = math.nan
        append_event(det, i, now, 1, min(max(det[T_EFF][i], 0.0), 1.0))
    else:
        det[T_LOCKED_AT][i] = math.nan
        append_event(det, i, now, 2, 1.0)


@njit(**LEAF)
def _zone(dp, state, s):  # type: ignore[no-untyped-def]
    """``FaultDetector._zone``: :func:`~dmfftc.detector_zones.zone` with ``dp``'s thresholds."""
    return zone(state, s, dp[P_LOCK], dp[P_LOCK_REL], dp[P_DEGRADE], dp[P_RECOVER])


@njit(**LEAF)
def _window_zone(dp, state, q, sd):  # type: ignore[no-untyped-def]
    """``FaultDetector._window_zone``: :func:`~dmfftc.detector_zones.window_zone`, or -1."""
    return window_zone(state, q, sd, dp[P_CONF], dp[P_LOCK], dp[P_LOCK_REL], dp[P_DEGRADE],
                       dp[P_RECOVER])  # fmt: skip


@njit(**LEAF)
def speed_scale_kernel(det, out):  # type: ignore[no-untyped-def]
    """``FaultDetector.speed_scale`` into ``out``: 1 healthy, the estimate degraded, 0 locked."""
    state, eff = det[T_STATE], det[T_EFF]
    for i in range(out.shape[0]):
        if state[i] == _DEGRADED:
            out[i] = min(max(eff[i], 0.0), 1.0)
        elif state[i] == _LOCKED:
            out[i] = 0.0
        else:
            out[i] = 1.0


@njit(**LEAF)
def detector_update(det, theta, cmd, now):  # type: ignore[no-untyped-def]
    """``FaultDetector.update(θ, command_previous, t = now)`` on a finite sample, in place.

    The observer (:func:`~dmfftc.observer.observer_update`, Eqs. (61)–(66)), the
    displacement test (:func:`~dmfftc.displacement_prune.displacement_scan_pruned`) and the
    lock test,
    then the zone, persistence and hysteresis rule: on σ̂ of the excited joints without
    encoder noise, on the displacement ratio ``ρ̂`` (of a std ≤ ``sigma_std_max``) with it.
    """
    dp, di = det[T_DP], det[T_DI]
    n = theta.shape[0]
    dt = dp[P_DT]
    S, sigma = det[T_S], det[T_SIGMA]
    di[D_OBS_STEPS] += 1  # JointStateObserver.update (the sample is finite)
    di[D_OBS_K] = observer_update(theta, cmd, det[T_THETA_PREV], det[T_Y], S, det[T_E],
                                  det[T_EXCITED], di[D_OBS_K], di[D_ORDER], dt, dp[P_MU3],
                                  dp[P_K1], dp[P_K2], dp[P_MIN_CMD], dp[P_SLO],
                                  dp[P_SHI])  # fmt: skip
    for i in range(n):
        sigma[i] = S[0, i]
    a = min(dt / dp[P_EFF_TAU], 1.0)
    speed_scale_kernel(det, det[T_BELIEF])  # DisplacementTest.update
    CE, CP, CQ, p, q, th0 = det[T_CE], det[T_CP], det[T_CQ], det[T_P], det[T_Q], det[T_THETA0]
    for i in range(n):
        c = dt * cmd[i]
        p[i] += c
        q[i] += abs(c)
    di[D_DISP_K] += 1
    H = CE.shape[0]
    j, jn = di[D_DISP_K] % H, (di[D_DISP_K] + 1) % H  # DisplacementTest._push
    for i in range(n):
        CE[jn, i] = CE[j, i] + (theta[i] - th0[i] - p[i])
        CP[jn, i] = CP[j, i] + p[i]
        CQ[jn, i] = CQ[j, i] + q[i]
    flags = det[T_DLOCK]
    displacement_scan_pruned(CE, CP, CQ, di[D_DISP_K], det[T_FIRST], det[T_BS], det[T_GS],
                             dp[P_D_SIGMA], dp[P_D_SIGMAS], dp[P_D_RATIO], dp[P_D_CONF],
                             det[T_BELIEF], dp[P_D_MIN_STEP], dp[P_D_MIN_SPEED], dp[P_D_STD],
                             det[T_ORDER], det[T_AFTER], det[T_FV], det[T_DQ], det[T_DQS],
                             flags, det[T_RHO], det[T_RHO_STD])  # fmt: skip
    state, fast = det[T_STATE], det[T_FAST]
    if di[D_FAST_LOCK] != 0:  # FaultDetector._lock_test
        for i in range(n):
            if state[i] != _LOCKED and flags[i]:
                fast[i] += 1
                if fast[i] >= di[D_FAST_SAMPLES]:
                    for r in range(3):  # observer.set_sigma(i, 0)
                        det[T_Y][r, i] = 0.0
                        S[r, i] = 0.0
                    _transition(det, i, _LOCKED, now)
            else:
                fast[i] = 0
    excited, eff, cand, count = det[T_EXCITED], det[T_EFF], det[T_CANDIDATE], det[T_COUNT]
    rho, rho_std = det[T_RHO], det[T_RHO_STD]
    noisy = dp[P_NOISY] != 0.0  # σ̂'s noise grows with command jitter: ρ̂ decides
    for i in range(n):
        st = state[i]
        if noisy:
            if not rho_std[i] <= dp[P_STD_MAX]:
                continue
            s = rho[i]
            zone = _window_zone(dp, st, s, rho_std[i])
            if zone < 0:  # not confidently in any zone: proves nothing, pause
                continue
        else:
            if not excited[i]:
                continue
            s = sigma[i]
            zone = _zone(dp, st, s)
        eff[i] += a * (s - eff[i])
        if zone == st:
            cand[i] = -1
            count[i] = 0.0
            continue
        if zone != cand[i]:
            cand[i] = zone
            count[i] = 0.0
        count[i] += dt
        persist = dp[P_PERSIST_H + zone]
        if count[i] >= persist - 1e-12:
            _transition(det, i, zone, now)


@njit(**LEAF)
def probe_kernel(det, t, cmd):  # type: ignore[no-untyped-def]
    """``cmd += FaultDetector.probe_command(t)``: probes of the joints believed locked."""
    dp, state, locked_at = det[T_DP], det[T_STATE], det[T_LOCKED_AT]
    period, dur, speed = dp[P_PROBE_PERIOD], dp[P_PROBE_DUR], dp[P_PROBE_SPEED]
    for i in range(cmd.shape[0]):
        if state[i] != _LOCKED:
            continue
        age = t - locked_at[i]
        if age < period:
            continue
        phase = age % period
        if phase < 0.5 * dur:
            cmd[i] += speed
        elif phase < dur:
            cmd[i] += -speed


@njit(**LEAF)
def qp_bounds(det, known_locked, vmax):  # type: ignore[no-untyped-def]
    """The locked set, speed bounds and scale the QP gets (end of ``detect_track``)."""
    lock, want, qlim, scale = det[T_BELIEVED], det[T_WANT], det[T_QLIM], det[T_SCALE]
    speed_scale_kernel(det, scale)
    for j in range(lock.shape[0]):
        want[j] = lock[j] or known_locked[j]
        qlim[j] = scale[j] * vmax[j] if (scale[j] < 1.0 and not lock[j]) else math.inf
    det[T_DI][D_TRACKED] = 1


@njit(**LEAF)
def detect_track(det, theta, k, t, J, known_locked, vmax):  # type: ignore[no-untyped-def]
    """``Controller._track`` before the QP at step ``k`` (time ``t`` [s]): detect, settle.

    ``det``'s ``want`` receives the locked set the QP gets (believed | known), ``qlim`` the
    speed bounds (``scale · vmax`` for degraded joints, else inf) and ``scale`` the believed
    effectiveness. Returns 1 when the believed locks changed since the last settle: then
    :func:`~dmfftc.engine_settle.detect_settle` must finish the step (it allocates; this
    leaf kernel does not, so that the per-step call counts no references of the detector's
    arrays); else 0.
    """
    if k > 0:  # θ_k against what the joints were sent over [t_{k-1}, t_k)
        detector_update(det, theta, det[T_LAST], t)
    state, settled, lock = det[T_STATE], det[T_SETTLED], det[T_BELIEVED]
    same = True
    for i in range(state.shape[0]):  # settle_kernel's own first test
        lock[i] = state[i] == _LOCKED
        if lock[i] != settled[i]:
            same = False
    if not same:
        return 1
    qp_bounds(det, known_locked, vmax)
    return 0


@njit(**LEAF)
def detect_command(det, t, cmd):  # type: ignore[no-untyped-def]
    """``Controller._track`` after the QP: undo the degraded scaling, add the probes."""
    lock, scale = det[T_BELIEVED], det[T_SCALE]
    for j in range(cmd.shape[0]):
        if scale[j] < 1.0 and not lock[j]:
            cmd[j] /= scale[j]
    probe_kernel(det, t, cmd)


@njit(**LEAF)
def detect_log(det, k, final):  # type: ignore[no-untyped-def]
    """Log σ̂, ỹ and the believed locks of step ``k`` (``final``: the detector's own mask)."""
    S, Y, state = det[T_S], det[T_Y], det[T_STATE]
    ls, ly, lb, bel = det[T_LOG_SIGMA], det[T_LOG_Y], det[T_LOG_BELIEVED], det[T_BELIEVED]
    for j in range(S.shape[1]):
        ls[k, j] = S[0, j]
        ly[k, j] = Y[0, j]
        lb[k, j] = (state[j] == _LOCKED) if final else bel[j]


def detection_fields(det: tuple[np.ndarray, ...], config: Any) -> dict[str, Any]:
    """The Result's detection series and events from ``det`` (``{}`` without ``detect``)."""
    from dmfftc.detection_event import DetectionEvent

    if not config.detect:
        return {}
    sigma = det[T_LOG_SIGMA]
    schedule = config.schedule()
    events = []
    for row in det[T_EVENTS][: det[T_DI][D_EVENTS]]:
        joint, t, kind = int(row[0]), float(row[1]), EVENT_CODES[int(row[2])]
        e = DetectionEvent(joint, None, t, kind, float(row[3]))  # type: ignore[arg-type]
        events.append(e.with_onset(schedule.onset(e.joint, e.kind, e.detected_s)))
    return {
        "sigma_hat": sigma,
        "y_tilde": det[T_LOG_Y],
        "lambda_tilde": 1.0 - sigma,
        "believed_locked": det[T_LOG_BELIEVED],
        "detections": events,
    }

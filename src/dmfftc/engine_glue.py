"""Small compiled helpers of the fast engine's step loops (engine_kernel, engine_plain).

First the loop's set-up when the locked set changes (the rows of Eq. (7) and the
objective's scratch: they allocate, so they are not leaf kernels); then plain loops on
arrays instead of NumPy expressions or views (numba builds and reference-counts a view at
every step), the kinematic plant's step and the zeroing estimator's reset: leaf kernels (no
allocation, no reference counting: :data:`dmfftc.kernel_options.LEAF`), and at the end
copies of the array helpers for one rank each that numba inlines into the leaf loop of
``engine_plain``. Hand-written loops, as everything that runs inside numba.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.kernel_options import LEAF
from dmfftc.robot import dh_frames, dh_position
from dmfftc.solver.base import kkt_residual_kernel
from dmfftc.solver.exact import EXACT_CONVERGED, exact_kernel
from dmfftc.solver.lvi import lvi_kernel
from dmfftc.task import pose_vector

#: Return codes of the step loops.
#: ``CHART``: the pose task's orientation reached the rotation-vector chart's singularity.
DONE, RANK_CHECK, BAD_PROBLEM, DIVERGED, CHART = 0, 1, 2, 3, 4
#: Slots of the loops' integer state vector ``istate`` (it carries the loop state across a
#: pause): plant step, estimator step, restart flag, rejected count, the last solve's ``n``
#: and ``p`` (its warm start's shape), estimator failures, and the step at which the runtime
#: stops (``health.on_loss = "stop"``: that step's command is zero and the runtime holds from
#: then on; past the last step: never).
PLANT_K, EST_K, RESTART, REJECTED, SOL_N, SOL_P, EST_FAILURES, HOLD = range(8)
#: Solver kinds (``ipar[3]``).
SOLVER_LVI, SOLVER_EXACT, SOLVER_PINV = 0, 1, 2  # PINV: the pseudoinverse baseline


@njit(cache=True)
def fault_rows(locked, m):  # type: ignore[no-untyped-def]
    """``C`` (zeros but the unit rows of Eq. (7) below row ``m``), ``d`` (zeros) and ``H``."""
    n = locked.shape[0]
    p = m + int(locked.sum())
    C = np.zeros((p, n))
    r = m
    for j in range(n):
        if locked[j]:
            C[r, j] = 1.0
            r += 1
    return C, np.zeros(p), np.empty((p, p))


@njit(cache=True)
def objective_scratch(C, n):  # type: ignore[no-untyped-def]
    """``(Cs, ds, p, s, ξ⁻_y, ξ⁺_y)``: the scratch of
    :func:`~dmfftc.objective.kernels.objective_problem`."""
    q = C.shape[0]
    return np.empty((q, n)), np.empty(q), np.empty(n), np.empty(n), np.empty(n), np.empty(n)


@njit(**LEAF)
def finite_array(a):  # type: ignore[no-untyped-def]
    """Whether every entry of the 1-D or 2-D array ``a`` is finite (no temporary array)."""
    if a.ndim == 1:
        for i in range(a.shape[0]):  # noqa: SIM110 (no generator expressions in numba)
            if not math.isfinite(a[i]):
                return False
        return True
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[i, j]):
                return False
    return True


@njit(**LEAF)
def copy_array(src, dst):  # type: ignore[no-untyped-def]
    """``dst[:] = src`` for 1-D or 2-D arrays, as plain loops (no view objects)."""
    if src.ndim == 1:
        for i in range(src.shape[0]):
            dst[i] = src[i]
    else:
        for i in range(src.shape[0]):
            for j in range(src.shape[1]):
                dst[i, j] = src[i, j]


@njit(**LEAF)
def put_at(src, dst, k):  # type: ignore[no-untyped-def]
    """``dst[k] = src`` for a 1-D ``src`` and 2-D ``dst`` or a 2-D ``src`` and 3-D ``dst``.

    Written as loops on ``dst`` itself: a view ``dst[k]`` handed to a function costs more than
    the copy (numba builds and reference-counts it at every step).
    """
    if src.ndim == 1:
        for i in range(src.shape[0]):
            dst[k, i] = src[i]
    else:
        for i in range(src.shape[0]):
            for j in range(src.shape[1]):
                dst[k, i, j] = src[i, j]


@njit(**LEAF)
def take_row(src, k, dst):  # type: ignore[no-untyped-def]
    """``dst[:] = src[k]`` for a 2-D ``src`` (loops, no view: see :func:`put_at`)."""
    for i in range(dst.shape[0]):
        dst[i] = src[k, i]


@njit(**LEAF)
def same_mask(a, b):  # type: ignore[no-untyped-def]
    """Whether the 1-D masks ``a`` and ``b`` are equal."""
    for i in range(a.shape[0]):  # noqa: SIM110 (no generator expressions in numba)
        if a[i] != b[i]:
            return False
    return True


@njit(**LEAF)
def plant_step(cmd, plant, dh, k, dt, taylor_zhang, v):  # type: ignore[no-untyped-def]
    """``KinematicPlant.step`` in place: ``cmd`` [rad/s] for ``dt`` [s], then measure.

    ``plant`` and ``dh`` are those of :func:`_episode_kernel`, ``k`` the steps done since the
    reset (the first two are Euler steps under Taylor–Zhang), ``v`` scratch (n,). Returns
    False if the pose task's chart is singular at the new angles (the readable plant raises
    ``ConfigError(CHART_SINGULAR)`` there).
    """
    theta, hist, pos, locked, limit, gain, frames, rot = plant
    for j in range(theta.shape[0]):
        v[j] = 0.0 if locked[j] else min(max(cmd[j] * gain[j], -limit[j]), limit[j])
    for j in range(theta.shape[0]):
        th = theta[j]
        if locked[j]:
            new = th
        elif not taylor_zhang or k < 2:
            new = th + dt * v[j]  # Eq. (41) / (47)
        else:
            new = 1.5 * th - hist[0, j] + 0.5 * hist[1, j] + dt * v[j]  # Eq. (48)
        hist[1, j] = hist[0, j]
        hist[0, j] = th
        theta[j] = new
    if pos.shape[0] == 3:  # KinematicPlant._measure: the position task, r_e = f(θ)
        dh_position(theta, dh[0], dh[1], dh[2], dh[3], dh[4], pos)
        return True
    dh_frames(theta, dh[0], dh[1], dh[2], dh[3], dh[4], frames)  # the pose task
    return pose_vector(frames[theta.shape[0]], rot[0], rot[1], pos)


@njit(**LEAF)
def reset_estimator(est, theta, pos, J):  # type: ignore[no-untyped-def]
    """``ZeroingEstimator.reset(J, θ, r_e)`` in place (``J`` may be ``Jh[0]`` itself).

    ``est`` starts with ``(θ, r_e, V, W, Jh)`` of the zeroing estimator (the fast engine's
    tuple also carries the prefilter's state behind them: :func:`prefilter_start`).
    """
    est_theta, est_r, Vh, Wh, Jh = est[0], est[1], est[2], est[3], est[4]
    copy_array(theta, est_theta)
    copy_array(pos, est_r)
    Vh[:] = 0.0
    Wh[:] = 0.0
    for i in (2, 1, 0):  # Jh[0] last: J may be a view of it
        copy_array(J, Jh[i])


@njit(**LEAF)
def prefilter_start(fq, fr, theta, pos):  # type: ignore[no-untyped-def]
    """``FilteredEstimator._start(θ, r_e)``: both stages of the prefilter at the sample.

    ``fq`` (2, n) and ``fr`` (2, m) are the stages of the angles and the position; (2, 0)
    arrays (no prefilter, ``estimator.filter_tau = 0``) make this a no-op.
    """
    for s in range(fq.shape[0]):
        for j in range(fq.shape[1]):
            fq[s, j] = theta[j]
        for i in range(fr.shape[1]):
            fr[s, i] = pos[i]


@njit(**LEAF)
def prefilter(fq, fr, theta, pos, alpha):  # type: ignore[no-untyped-def]
    """``FilteredEstimator.update``'s two first-order stages, in place (the estimator then
    takes ``fq[1]``, ``fr[1]``): ``q0 += α(θ − q0)``, ``q1 += α(q0 − q1)``, the same for ``r``."""
    for j in range(fq.shape[1]):
        fq[0, j] += alpha * (theta[j] - fq[0, j])
    for j in range(fq.shape[1]):
        fq[1, j] += alpha * (fq[0, j] - fq[1, j])
    for i in range(fr.shape[1]):
        fr[0, i] += alpha * (pos[i] - fr[0, i])
    for i in range(fr.shape[1]):
        fr[1, i] += alpha * (fr[0, i] - fr[1, i])


@njit(**LEAF)
def secant_start(P, Hp, p0, p_hessian):  # type: ignore[no-untyped-def]
    """``_allocate`` of RLS and Kalman in place: ``P = diag(p0 I_n, p_hessian I)``, ``Hp = 0``.

    ``P`` is (s, s) with ``s = n + Hp.shape[1]`` (the Kalman filter's Hessian state; no
    Hessian columns: ``P = p0 I``); a (0, 0) ``P`` (no secant estimator) makes it a no-op.
    """
    s = P.shape[0]
    n = s - Hp.shape[1]
    for a in range(s):
        for b in range(s):
            P[a, b] = 0.0
        P[a, a] = p0 if a < n else p_hessian
    for i in range(Hp.shape[0]):
        for c in range(Hp.shape[1]):
            Hp[i, c] = 0.0


# The two solvers' wrappers, inlined (numba IR) into both step loops (the general one of
# engine_kernel and the leaf one of engine_plain): the same operations in one place.


@njit(inline="always")
def lvi_solve(C, d, lo, hi, y, x, istate, iterations, tol, work):  # type: ignore[no-untyped-def]
    """``LVISolver.solve`` in place: its ``x`` into ``x`` (n,); the residual [1] returned.

    ``y`` is the warm start ``[x; u]`` (n + p,): ``x`` kept and ``u`` restarted from 0 when
    ``p`` changed (all of it when ``n`` did, as recorded in ``istate[SOL_N]``, ``[SOL_P]``);
    on non-finite iterates ``y = [clip(0, lo, hi); 0]`` and its KKT residual.
    """
    n, p = x.shape[0], C.shape[0]
    if istate[SOL_N] != n:
        for j in range(n + p):
            y[j] = 0.0
    elif istate[SOL_P] != p:
        for j in range(n, n + p):
            y[j] = 0.0
    istate[SOL_N], istate[SOL_P] = n, p
    _, res, finite = lvi_kernel(C, d, lo, hi, y, iterations, tol, work)
    if not finite:
        for j in range(n, n + p):
            y[j] = 0.0
        for j in range(n):
            y[j] = min(max(0.0, lo[j]), hi[j])
        res = kkt_residual_kernel(C, d, lo, hi, y[:n], y[n:])
    for j in range(n):
        x[j] = y[j]
    return res


@njit(inline="always")
def exact_solve(C, d, lo, hi, u, x, istate, iterations, tol, work, H):  # type: ignore[no-untyped-def]
    """``ExactSolver.solve`` in place: ``x`` (n,) and the residual [1] returned.

    Warm-started from the multipliers ``u`` (p,) unless ``n``, ``p`` changed or the last
    call failed (``istate[SOL_N] = -1``).
    """
    n, p = x.shape[0], C.shape[0]
    if istate[SOL_N] != n or istate[SOL_P] != p:
        for j in range(p):
            u[j] = 0.0
        istate[SOL_N], istate[SOL_P] = n, p
    _, res, status = exact_kernel(C, d, lo, hi, u, x, iterations, tol, work, H)
    if status != EXACT_CONVERGED:
        istate[SOL_N] = -1
    return res


# Inlined (numba IR) copies for the leaf loop of :mod:`dmfftc.engine_plain`, one per array
# rank (numba types an inlined body before it prunes the branches of another rank): a call
# of a compiled function costs more than these few loads and stores.


@njit(inline="always")
def copy1(src, dst):  # type: ignore[no-untyped-def]
    """``dst[:] = src`` for 1-D arrays."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(inline="always")
def copy2(src, dst):  # type: ignore[no-untyped-def]
    """``dst[:] = src`` for 2-D arrays."""
    for i in range(src.shape[0]):
        for j in range(src.shape[1]):
            dst[i, j] = src[i, j]


@njit(inline="always")
def put1(src, dst, k):  # type: ignore[no-untyped-def]
    """``dst[k] = src`` for a 1-D ``src`` and a 2-D ``dst``."""
    for i in range(src.shape[0]):
        dst[k, i] = src[i]


@njit(inline="always")
def put2(src, dst, k):  # type: ignore[no-untyped-def]
    """``dst[k] = src`` for a 2-D ``src`` and a 3-D ``dst``."""
    for i in range(src.shape[0]):
        for j in range(src.shape[1]):
            dst[k, i, j] = src[i, j]


@njit(inline="always")
def take1(src, k, dst):  # type: ignore[no-untyped-def]
    """``dst[:] = src[k]`` for a 2-D ``src``."""
    for i in range(dst.shape[0]):
        dst[i] = src[k, i]


@njit(inline="always")
def finite1(a):  # type: ignore[no-untyped-def]
    """Whether every entry of the 1-D array ``a`` is finite."""
    for i in range(a.shape[0]):  # noqa: SIM110 (no generator expressions in numba)
        if not math.isfinite(a[i]):
            return False
    return True


@njit(inline="always")
def finite2(a):  # type: ignore[no-untyped-def]
    """Whether every entry of the 2-D array ``a`` is finite."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[i, j]):
                return False
    return True


@njit(inline="always")
def same1(a, b):  # type: ignore[no-untyped-def]
    """Whether the 1-D masks ``a`` and ``b`` are equal."""
    for i in range(a.shape[0]):  # noqa: SIM110 (no generator expressions in numba)
        if a[i] != b[i]:
            return False
    return True

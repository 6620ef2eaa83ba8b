"""The ``fused`` estimator in the compiled loop: the glue of ``FusedEstimator``.

The mathematics (Eqs. (F0)–(F10)) is :func:`~dmfftc.estimator.joint_filter.joint_filter_step`,
:func:`~dmfftc.estimator.fused_kernels.fused_predict` (or the Hessian's, the per-axis or the
revolute chain's :func:`~dmfftc.estimator.revolute.revolute_predict`) and
:func:`~dmfftc.estimator.fused_kernels.fused_correct`, called as the class calls them; what
is here is the class's bookkeeping (the ring of past states for late frames, the motion
average of Eq. (F2), which frame is new) on the arrays of :func:`fused_arguments`, for
:mod:`dmfftc.engine_kernel`. Hand-written loops, as everything that runs inside numba.

The kernels of a step (:func:`fused_observe`, :func:`fused_restart`, :func:`fused_jacobian`
and what they call) are leaf kernels (:data:`dmfftc.kernel_options.LEAF`), so a call no
longer counts the references of the state's 23 arrays. They allocate nothing (a late frame
is replayed in the scratch of :func:`fused_arguments`; the revolute chain's ``F P Fᵀ``, a
:data:`~dmfftc.kernel_options.SELF_CONTAINED` kernel, writes its BLAS products into
scratch too: ``benchmarks/allocations.py``). On the noisy detected campaign's
episodes this took 0.89× the loop's CPU time, the same commands (docs/performance.md).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.estimator.fused import FusedEstimator
from dmfftc.estimator.fused_axis import axis_correct, axis_predict, axis_reset
from dmfftc.estimator.fused_kernels import (
    fused_correct,
    fused_predict,
    fused_predict_hessian,
    hessian_noise,
)
from dmfftc.estimator.joint_filter import joint_filter_step, mean_variance
from dmfftc.estimator.revolute import revolute_predict
from dmfftc.kernel_options import LEAF

__all__ = ["fused_arguments", "fused_commanded", "fused_observe", "fused_reset", "fused_restart"]

#: Slots of the integer state ``fi``.
#: ``I_AXIS`` 1: ``P`` and the ring hold the per-axis covariance (:mod:`.estimator.fused_axis`);
#: ``I_HESS`` 1: the state holds the Hessian ``H`` (Eqs. (F1h), (F2h)), ``P`` is dense.
#: ``I_HAS_U`` 1: a command was sent since the reset (``FusedEstimator._u``, Eq. (F0)).
#: ``I_REV`` 1: ``structure = "revolute"``, the axes in the state (Eqs. (F8)–(F10)).
#: ``I_FRAME`` 1: ``track = "frame"``, the newest frame's offset carried forward (Eq. (F7)).
(I_HEAD, I_COUNT, I_FIRST, I_HAS_LAST, I_STALE, I_REJECTED, I_RATE, I_ON, I_AXIS, I_HESS,
 I_HAS_U, I_REV, I_FRAME) = range(13)  # fmt: skip
#: Slots of the float state ``ff``.
(G_T, G_MOTION2, G_LAST_PT, G_NIS, G_DT, G_ALPHA, G_THETA_VAR, G_DRIFT, G_POS_DRIFT,
 G_DRIFT_RATE, G_P_MAX, G_R_VAR, G_P_POS, G_P0, G_P_RATE, G_HESS2,
 G_P_HESS, G_SLIP, G_AXIS2, G_P_AXIS, G_FRAME_W) = range(21)  # fmt: skip
_TIME_TOL = 1e-9


def fused_arguments(est: FusedEstimator | None, n: int, m: int) -> tuple[np.ndarray, ...]:
    """The fused filter's state for the kernel: a copy of ``est`` just after its reset.

    The last two entries are scratch for a late frame's replay (the ring's state at the
    frame: ``x`` and ``P``'s shapes), so that the kernels allocate nothing. ``est`` ``None``
    (another estimator): placeholders the kernel does not read.
    """
    if est is None:
        z1, z2 = np.zeros(1), np.zeros((1, 1))
        return (z1, z2, z1, z2, np.zeros((1, 1, 1)), np.zeros((1, n)), np.zeros((1, 4)),
                np.zeros(n), np.zeros(m), np.zeros(n), np.zeros(n), np.zeros((m, m)),
                np.zeros((1, m)), np.zeros((1, m)), np.zeros(m), np.zeros(m),
                np.zeros(13, dtype=np.int64), np.zeros(21), np.zeros((2, m)),
                np.zeros((3, n)), np.zeros((1, 1)), z1, z2)  # fmt: skip
    fi = np.zeros(13, dtype=np.int64)
    # the per-axis covariance, else dense (encoder noise and/or the Hessian state)
    fi[I_AXIS], fi[I_HESS] = (1 if est._axis else 0), (1 if est._hess else 0)
    fi[I_HEAD], fi[I_COUNT], fi[I_FIRST] = est._head, est._count, 1 if est._first else 0
    fi[I_RATE], fi[I_ON] = 1 if est._rate else 0, 1
    fi[I_HAS_U], fi[I_REV] = (0 if est._u is None else 1), (1 if est._rev else 0)
    fi[I_FRAME] = 1 if est._track_frame else 0
    ff = np.zeros(21)
    ff[G_T], ff[G_MOTION2], ff[G_NIS] = est._t, est._motion2, est.nis
    ff[G_DT], ff[G_ALPHA], ff[G_THETA_VAR] = est.dt, est._alpha, est._theta_var
    ff[G_DRIFT], ff[G_POS_DRIFT], ff[G_DRIFT_RATE] = est.drift, est.position_drift, est.drift_rate
    ff[G_P_MAX], ff[G_R_VAR], ff[G_P_POS] = est.p_max, est._r_var, est.p_position
    ff[G_P0], ff[G_P_RATE] = est.p0, est.p_rate
    ff[G_HESS2], ff[G_P_HESS] = est.hessian**2, est.p_hessian  # _noise's q_hess, the H prior
    ff[G_SLIP] = est.joint_slip
    ff[G_AXIS2], ff[G_P_AXIS] = est.axis_noise**2, est.p_axis  # _noise's q_axis, the prior
    ff[G_FRAME_W] = est.frame_weight
    N = est._x.shape[0]  # the revolute transition's scratch: F (N, N), w, s (n, 3), G (N, N)
    rev = np.zeros((2 * N + 2 * n, N)) if est._rev else np.zeros((1, 1))
    joints = est._joints  # the joint-angle filter (Eq. (F0)): rows θ̂, its variances, φu
    jf = np.array([joints.theta, joints.var, np.zeros(n) if est._u is None else est._u])
    return (est._x.copy(), est._P.copy(), est._T.copy(), est._X.copy(), est._PB.copy(),
            est._D.copy(), est._Q.copy(), est._theta.copy(), est._rhat.copy(),
            est._dtheta.copy(), est._h.copy(), est._S.copy(), est._K.copy(), est._A.copy(),
            est._nu.copy(), est._rtmp.copy(), fi, ff, np.array([est._r0, est._offset]), jf,
            rev, np.zeros_like(est._x), np.zeros_like(est._P))  # fmt: skip


@njit(cache=True)
def fused_reset(fz, J0, theta0, r0):  # type: ignore[no-untyped-def]
    """``FusedEstimator.reset(J0, θ0, r0)`` in place (same sizes as before)."""
    x, P, T, X, PB, D, Q, ftheta, rhat = (
        fz[0],
        fz[1],
        fz[2],
        fz[3],
        fz[4],
        fz[5],
        fz[6],
        fz[7],
        fz[8],
    )
    fi, ff, fr0 = fz[16], fz[17], fz[18]
    m, n = J0.shape
    P[:, :] = 0.0
    x[:] = 0.0
    for i in range(m):
        x[i] = r0[i]
    if fi[I_AXIS] != 0:
        axis_reset(P, n, ff[G_P_POS], ff[G_P0], ff[G_P_RATE])
    else:
        for i in range(m):
            P[i, i] = ff[G_P_POS]
        for i in range(m * n):
            P[m + i, m + i] = ff[G_P0]
        if fi[I_RATE] != 0:
            for i in range(m * n):
                P[m + m * n + i, m + m * n + i] = ff[G_P_RATE]
        if fi[I_HESS] != 0:  # a symmetric prior of H (Eq. (F2h))
            hessian_noise(P, m, n, ff[G_P_HESS])
        if fi[I_REV] != 0:  # the axes: prior mean 0, variance p_axis (Eq. (F10))
            for i in range(m + m * n, x.shape[0]):
                P[i, i] = ff[G_P_AXIS]
    for i in range(m):
        for j in range(n):
            x[m + i * n + j] = J0[i, j]
        rhat[i] = r0[i]
        fr0[0, i], fr0[1, i] = r0[i], 0.0  # the reset's frame; "frame": no offset yet
    ftheta[:] = theta0
    jf = fz[19]  # JointAngleFilter.reset; no command since (FusedEstimator._u None)
    for j in range(n):
        jf[0, j], jf[1, j] = theta0[j], ff[G_THETA_VAR]
    fi[I_HAS_U] = 0
    fi[I_HAS_LAST], fi[I_FIRST] = 0, 1
    ff[G_T], ff[G_MOTION2] = 0.0, 0.0
    T[:] = -math.inf
    X[:, :] = 0.0
    PB[:, :, :] = 0.0
    D[:, :] = 0.0
    Q[:, :] = 0.0
    fi[I_HEAD], fi[I_COUNT] = 0, 1
    T[0] = 0.0
    X[0, :] = x
    PB[0, :, :] = P
    fz[9][:] = 0.0
    fi[I_STALE], fi[I_REJECTED] = 0, 0
    ff[G_NIS] = math.nan


@njit(**LEAF)
def _predict(fz, x, P, dtheta, q, m):  # type: ignore[no-untyped-def]
    if fz[16][I_AXIS] != 0:
        axis_predict(x, P, dtheta, m, q[0], q[1], q[2], fz[17][G_DT], q[3], fz[16][I_RATE] != 0,
                     fz[10])  # fmt: skip
        return
    if fz[16][I_REV] != 0:  # scratch: F, w, s, then G (fused_arguments)
        N, n, R = x.shape[0], dtheta.shape[0], fz[20]
        revolute_predict(x, P, dtheta, m, q[0], q[1], q[3], q[2], R[:N], R[N : N + n, :3],
                         R[N + n : N + 2 * n, :3], R[N + 2 * n : 2 * N + 2 * n])  # fmt: skip
        return
    if fz[16][I_HESS] != 0:
        fused_predict_hessian(x, P, dtheta, m, q[0], q[1], q[3], q[2])
        return
    fused_predict(x, P, dtheta, m, q[0], q[1], q[2], fz[17][G_DT], q[3], fz[16][I_RATE] != 0,
                  0.0, fz[10])  # fmt: skip


@njit(**LEAF)
def _copy_row(src, dst):  # type: ignore[no-untyped-def]
    """``dst[:] = src`` (1-D) as a plain loop."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(**LEAF)
def _copy_matrix(src, dst):  # type: ignore[no-untyped-def]
    """``dst[:, :] = src`` (2-D) as plain loops (a slice assignment may allocate)."""
    for a in range(src.shape[0]):
        for b in range(src.shape[1]):
            dst[a, b] = src[a, b]


@njit(**LEAF)
def _advance(fz, theta, t, m):  # type: ignore[no-untyped-def]
    """``FusedEstimator._advance``: the encoder increment to ``theta`` at time ``t`` [s]."""
    x, P, T, X, PB, D, Q, ftheta, rhat = (
        fz[0],
        fz[1],
        fz[2],
        fz[3],
        fz[4],
        fz[5],
        fz[6],
        fz[7],
        fz[8],
    )
    dtheta, fi, ff = fz[9], fz[16], fz[17]
    n = theta.shape[0]
    moved = fi[I_HAS_U] != 0
    th = theta  # without encoder noise θ̂ is the reading (JointAngleFilter.step)
    if ff[G_THETA_VAR] > 0.0:  # Eq. (F0): the increments of θ̂
        jf = fz[19]
        th = jf[0]
        joint_filter_step(th, jf[1], theta, jf[2], moved, ff[G_THETA_VAR], ff[G_SLIP])
    for j in range(n):
        dtheta[j] = th[j] - ftheta[j]
        ftheta[j] = th[j]
    a = ff[G_ALPHA]  # _noise: Eq. (F2)
    ff[G_MOTION2] += a * (np.dot(dtheta, dtheta) - ff[G_MOTION2])
    inc_var = 0.0 if moved else 2.0 * ff[G_THETA_VAR]  # Eq. (F0) filters the increments
    moved2 = max(ff[G_MOTION2] - n * inc_var, 0.0)
    q_jac = ff[G_DRIFT] ** 2 * math.sqrt(moved2)
    q_pos = ff[G_POS_DRIFT] ** 2 * ff[G_DT]
    q_rate = ff[G_DRIFT_RATE] ** 2 * ff[G_DT]
    if fi[I_HESS] != 0:  # the 4th slot is q_hess (Eq. (F2h)): H walks along the path
        q_rate = ff[G_HESS2] * math.sqrt(moved2)
    if fi[I_REV] != 0:  # the 4th slot is q_axis (Eq. (F10)): the axes walk along the path
        q_rate = ff[G_AXIS2] * math.sqrt(moved2)
    shrink = 1.0 - min(q_jac / ff[G_P_MAX], 0.5)
    L = T.shape[0]  # _push (the ring's next row holds q, no temporary array)
    h = (fi[I_HEAD] + 1) % L
    q = Q[h]
    q[0], q[1], q[2], q[3] = q_pos, q_jac, shrink, q_rate
    _predict(fz, x, P, dtheta, q, m)
    ff[G_T] = t
    fi[I_HEAD] = h
    fi[I_COUNT] = min(fi[I_COUNT] + 1, L)
    T[h] = t
    _copy_row(dtheta, D[h])
    _copy_row(x, X[h])
    _copy_matrix(P, PB[h])
    off = fz[18][1]  # "frame": the newest frame's offset carried forward (Eq. (F7))
    for i in range(m):
        rhat[i] = x[i] + off[i] if fi[I_FRAME] != 0 else x[i]


@njit(**LEAF)
def _correct_at(fz, y, tau, m):  # type: ignore[no-untyped-def]
    """``FusedEstimator._correct_at``: frame ``y`` taken at ``tau`` [s], replayed (Eq. (F6))."""
    x0, P0, T, X, PB, D, Q, rhat = fz[0], fz[1], fz[2], fz[3], fz[4], fz[5], fz[6], fz[8]
    fi, ff = fz[16], fz[17]
    L, h = T.shape[0], fi[I_HEAD]
    n = fz[7].shape[0]
    back = -1
    if T[h] <= tau + _TIME_TOL:
        back = 0
    else:
        for i in range(1, fi[I_COUNT]):
            if T[(h - i) % L] <= tau + _TIME_TOL:
                back = i
                break
    if back < 0:
        fi[I_STALE] += 1
        return
    k = (h - back) % L
    x, P = x0, P0
    if back > 0:  # the ring's state at the frame, in the scratch (fused_arguments)
        x, P = fz[21], fz[22]
        _copy_row(X[k], x)
        _copy_matrix(PB[k], P)
    if fi[I_AXIS] != 0:
        nis = axis_correct(x, P, y, n, ff[G_R_VAR], fz[12], fz[13], fz[14], fz[15])
    else:
        nis = fused_correct(x, P, y, n, ff[G_R_VAR], mean_variance(fz[19][1]), fz[11], fz[12],
                            fz[13], fz[14], fz[15])  # fmt: skip
    if nis < 0.0:
        fi[I_REJECTED] += 1
        return
    ff[G_NIS] = nis
    frame, off = fi[I_FRAME] != 0, fz[18][1]
    if frame:  # the frame's offset from the posterior, carried forward (Eq. (F7))
        for i in range(m):
            off[i] = (y[i] - x[i]) * ff[G_FRAME_W]
    _copy_row(x, X[k])
    _copy_matrix(P, PB[k])
    for i in range(back):
        j = (k + 1 + i) % L
        _predict(fz, x, P, D[j], Q[j], m)
        _copy_row(x, X[j])
        _copy_matrix(P, PB[j])
    if back:
        _copy_row(x, x0)
        _copy_matrix(P, P0)
    for i in range(m):
        if frame:
            rhat[i] = x0[i] + off[i]
        else:
            rhat[i] = x[i] if back else fz[15][i]


@njit(**LEAF)
def fused_observe(fz, theta, y, t, pt, stamped):  # type: ignore[no-untyped-def]
    """``FusedEstimator.observe(Measurement(θ, y, t, position_t = pt))`` in place.

    ``stamped`` False: a measurement without stamps (``t`` and ``position_t`` None, the
    ideal sensors' samples): taken at the filter's clock plus φ, a new frame every call;
    ``t`` and ``pt`` are then not read.
    """
    fi, ff, r0 = fz[16], fz[17], fz[18]
    m = y.shape[0]
    for j in range(theta.shape[0]):
        if not math.isfinite(theta[j]):
            return
    if not stamped:
        t = ff[G_T] + ff[G_DT]
    elif fi[I_FIRST] != 0:  # align the clock of the reset
        fz[2][fi[I_HEAD]] = t - ff[G_DT]
    _advance(fz, theta, t, m)
    if not stamped:
        new, tau = True, t
    else:
        tau = pt
        if fi[I_FIRST] == 0:
            new = fi[I_HAS_LAST] == 0 or pt != ff[G_LAST_PT]
        else:
            new = False
            for i in range(m):
                if y[i] != r0[0, i]:
                    new = True
        ff[G_LAST_PT] = tau
        fi[I_HAS_LAST] = 1
    fi[I_FIRST] = 0
    finite = True
    for i in range(m):
        if not math.isfinite(y[i]):
            finite = False
    if new and finite:
        _correct_at(fz, y, min(tau, t), m)


@njit(**LEAF)
def fused_restart(fz, theta, m):  # type: ignore[no-untyped-def]
    """``FusedEstimator.restart_differences``: advance with the encoders only."""
    for j in range(theta.shape[0]):
        if not math.isfinite(theta[j]):
            return
    _advance(fz, theta, fz[17][G_T] + fz[17][G_DT], m)


@njit(**LEAF)
def fused_jacobian(fz, J):  # type: ignore[no-untyped-def]
    """``FusedEstimator.J`` (the view into the state) copied into ``J`` (m×n)."""
    x = fz[0]
    m, n = J.shape
    for i in range(m):
        for j in range(n):
            J[i, j] = x[m + i * n + j]


@njit(**LEAF)
def fused_commanded(jf, fi, u, dt):  # type: ignore[no-untyped-def]
    """``FusedEstimator.commanded(u, dt)`` on the state's ``fz[19]`` (its row 2) and
    ``fz[16]``: the move ``φu`` [rad] the joint-angle filter predicts with (Eq. (F0)); a
    non-finite command or gap forgets it. (Two arrays, not the state: a call hands each
    array of a tuple over with its reference count, which the step loop pays every step.)"""
    ok = math.isfinite(dt)
    for j in range(u.shape[0]):
        ok = ok and math.isfinite(u[j])
    fi[I_HAS_U] = 1 if ok else 0
    if ok:
        for j in range(u.shape[0]):
            jf[2, j] = u[j] * dt

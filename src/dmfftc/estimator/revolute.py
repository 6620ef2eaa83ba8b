"""The fused filter's revolute-chain prediction of the Jacobian (``structure = "revolute"``).

For a serial chain of revolute joints numbered base to tip, with ``J_j`` [m/rad] the
position Jacobian column of joint ``j`` and ``z_j`` the unit axis of joint ``j`` (both in
the world frame, signed so that ``J_j = z_j × (p − o_j)``), the Hessian is fixed by ``J``
and the axes (docs/estimators.md, Eqs. (F8)–(F10)):

``∂J_j/∂θ_l = z_l × J_j`` (l ≤ j),  ``∂J_j/∂θ_l = z_j × J_l`` (l > j),       (F8)

and the axes turn with the joints before them, ``dz_l = Σ_{k<l} (z_k × z_l) dθ_k`` (F9).
The axes are *not* the robot model: they are states of the filter, learnt from the frames
like ``J`` (an extended Kalman filter, Eq. (F10)), starting from zero (no prior guess: the
prediction is then the unstructured one) with a wide prior. State
``x = [p; vec(J); z_1; …; z_n]`` (``N = m + m·n + 3n``, ``m = 3``); ``vec(J)`` row-major
(``x[m + i·n + j] = J_ij``), ``z_l = x[m + m·n + 3l : m + m·n + 3l + 3]``.

The assumption (serial chain, revolute joints, numbered base to tip, a 3-D point task) is the
caller's: a prismatic joint or another order makes Eq. (F8) wrong, which the runtime's motion
check (docs/runtime.md, Eq. (H1)) then flags as a prediction gone implausible.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.kernel_options import LEAF, SELF_CONTAINED

__all__ = ["revolute_predict", "revolute_transition"]


@njit(**LEAF)
def _cross_rows(  # type: ignore[no-untyped-def]
    F, row, col, a0, a1, a2, scale
):
    """Add ``scale · [a]×`` (the matrix of ``b ↦ a × b``) to the 3×3 block of ``F`` at the
    rows ``row`` and columns ``col`` (tuples of three indices: the x, y, z entries)."""
    F[row[0], col[1]] += -scale * a2
    F[row[0], col[2]] += scale * a1
    F[row[1], col[0]] += scale * a2
    F[row[1], col[2]] += -scale * a0
    F[row[2], col[0]] += -scale * a1
    F[row[2], col[1]] += scale * a0


@njit(**LEAF)
def revolute_transition(
    x: np.ndarray, dtheta: np.ndarray, m: int, F: np.ndarray, w: np.ndarray, s: np.ndarray
) -> None:
    """The state transition of Eqs. (F8)–(F10) over the increment ``Δθ``, in place.

    With ``w_j = Σ_{l≤j} Δθ_l z_l`` and ``s_j = Σ_{l>j} Δθ_l J_l``, Eq. (F8) gives the
    change of column ``j`` over the step, ``ΔJ_j = w_j × J_j + z_j × s_j``, and

    ``J ← J + ΔJ``,  ``p ← p + (J + ½ΔJ) Δθ``,  ``z_l ← z_l + w_{l−1} × z_l`` (Eq. (F10));

    ``F`` receives the Jacobian of that map at the prior ``x`` (exact in ``J`` and ``p``,
    which enter linearly; bilinear in ``z``), and ``x`` the predicted mean.

    Args:
        x: state ``[p; vec(J); z]`` (N,) updated in place [m, m/rad, 1].
        dtheta: encoder increment (n,) [rad].
        m: task dimension (3).
        F: receives the transition matrix (N, N).
        w, s: scratch (n, 3) each.
    """
    n = dtheta.shape[0]
    N = x.shape[0]
    mn = m * n
    oz = m + mn
    for a in range(N):
        for b in range(N):
            F[a, b] = 0.0
        F[a, a] = 1.0
    acc0 = acc1 = acc2 = 0.0
    for j in range(n):  # w_j (cumulative from the base)
        d = dtheta[j]
        acc0 += d * x[oz + 3 * j]
        acc1 += d * x[oz + 3 * j + 1]
        acc2 += d * x[oz + 3 * j + 2]
        w[j, 0], w[j, 1], w[j, 2] = acc0, acc1, acc2
    acc0 = acc1 = acc2 = 0.0
    for j in range(n - 1, -1, -1):  # s_j (cumulative from the tip, l > j)
        s[j, 0], s[j, 1], s[j, 2] = acc0, acc1, acc2
        d = dtheta[j]
        acc0 += d * x[m + j]
        acc1 += d * x[m + n + j]
        acc2 += d * x[m + 2 * n + j]
    # rows of J: I + ∂ΔJ/∂x (J enters linearly, z bilinearly)
    for j in range(n):
        rj = (m + j, m + n + j, m + 2 * n + j)
        zj = (x[oz + 3 * j], x[oz + 3 * j + 1], x[oz + 3 * j + 2])
        Jj = (x[m + j], x[m + n + j], x[m + 2 * n + j])
        _cross_rows(F, rj, rj, w[j, 0], w[j, 1], w[j, 2], 1.0)  # ∂(w_j × J_j)/∂J_j
        for lx in range(j + 1, n):  # ∂(z_j × s_j)/∂J_l = Δθ_l [z_j]×
            cl = (m + lx, m + n + lx, m + 2 * n + lx)
            _cross_rows(F, rj, cl, zj[0], zj[1], zj[2], dtheta[lx])
        for lx in range(j + 1):  # ∂(w_j × J_j)/∂z_l = −Δθ_l [J_j]× (l ≤ j)
            cz = (oz + 3 * lx, oz + 3 * lx + 1, oz + 3 * lx + 2)
            _cross_rows(F, rj, cz, Jj[0], Jj[1], Jj[2], -dtheta[lx])
        cz = (oz + 3 * j, oz + 3 * j + 1, oz + 3 * j + 2)  # ∂(z_j × s_j)/∂z_j = −[s_j]×
        _cross_rows(F, rj, cz, s[j, 0], s[j, 1], s[j, 2], -1.0)
    # rows of p: e_i + Σ_j Δθ_j (δ_J + ½ ∂ΔJ_ij/∂x)
    for i in range(m):
        for c in range(N):
            acc = 0.0
            for j in range(n):
                r = m + i * n + j
                acc += dtheta[j] * (F[r, c] - (1.0 if c == r else 0.0))
            F[i, c] += 0.5 * acc
        for j in range(n):
            F[i, m + i * n + j] += dtheta[j]
    # rows of z: z_l ← z_l + w_{l−1} × z_l
    for lx in range(1, n):
        rz = (oz + 3 * lx, oz + 3 * lx + 1, oz + 3 * lx + 2)
        zl = (x[rz[0]], x[rz[1]], x[rz[2]])
        _cross_rows(F, rz, rz, w[lx - 1, 0], w[lx - 1, 1], w[lx - 1, 2], 1.0)
        for k in range(lx):
            cz = (oz + 3 * k, oz + 3 * k + 1, oz + 3 * k + 2)
            _cross_rows(F, rz, cz, zl[0], zl[1], zl[2], -dtheta[k])
    # the mean: ΔJ_j = w_j × J_j + z_j × s_j (prior J, z); p with J + ½ΔJ; then J and z
    for j in range(n):
        J0, J1, J2 = x[m + j], x[m + n + j], x[m + 2 * n + j]
        z0, z1, z2 = x[oz + 3 * j], x[oz + 3 * j + 1], x[oz + 3 * j + 2]
        d0 = w[j, 1] * J2 - w[j, 2] * J1 + z1 * s[j, 2] - z2 * s[j, 1]
        d1 = w[j, 2] * J0 - w[j, 0] * J2 + z2 * s[j, 0] - z0 * s[j, 2]
        d2 = w[j, 0] * J1 - w[j, 1] * J0 + z0 * s[j, 1] - z1 * s[j, 0]
        d = dtheta[j]
        x[0] += d * (J0 + 0.5 * d0)
        x[1] += d * (J1 + 0.5 * d1)
        x[2] += d * (J2 + 0.5 * d2)
        s[j, 0], s[j, 1], s[j, 2] = d0, d1, d2  # s_j is no longer needed: keep ΔJ_j
    for j in range(n):
        x[m + j] += s[j, 0]
        x[m + n + j] += s[j, 1]
        x[m + 2 * n + j] += s[j, 2]
    for lx in range(n - 1, 0, -1):  # tip first: w_{l−1} uses the prior axes only
        a0, a1, a2 = w[lx - 1, 0], w[lx - 1, 1], w[lx - 1, 2]
        o = oz + 3 * lx
        z0, z1, z2 = x[o], x[o + 1], x[o + 2]
        x[o] = z0 + a1 * z2 - a2 * z1
        x[o + 1] = z1 + a2 * z0 - a0 * z2
        x[o + 2] = z2 + a0 * z1 - a1 * z0


# SELF_CONTAINED: np.dot with an out array needs numba's runtime (it allocates nothing here)
@njit(**SELF_CONTAINED)
def revolute_predict(  # type: ignore[no-untyped-def]
    x, P, dtheta, m, q_pos, q_jac, q_axis, shrink, F, w, s, G
):
    """Time update of the revolute-chain filter, in place (Eqs. (F10), (F2)).

    ``x ← f(x, Δθ)`` and ``P ← F P Fᵀ`` (:func:`revolute_transition`); the rows and
    columns of ``J`` are scaled by ``√shrink``, ``P`` is symmetrised as ``½(Pn + Pnᵀ)`` and
    ``diag(q_pos I, q_jac I, q_axis I)`` is added [m², (m/rad)², 1].

    Args:
        x: state (N,) [m, m/rad, 1]; P: its covariance (N, N), both updated in place.
        dtheta: encoder increment (n,) [rad]; m: task dimension (3).
        q_pos, q_jac, q_axis: process variances of the step; shrink: Eq. (F2)'s factor.
        F: scratch for the transition matrix (N, N); w, s: scratch (n, 3) each; G: scratch
            (N, N) for ``F P``.

    Compiled (the readable filter and the fast engine's loop call it): ``F P Fᵀ`` is two
    BLAS products, numpy's ``F @ P @ F.T`` (the same bits) written into ``G`` and then into
    ``P`` itself, so that a step allocates nothing; the rest hand-written loops.
    """
    revolute_transition(x, dtheta, m, F, w, s)
    np.dot(F, P, G)
    np.dot(G, F.T, P)  # P is not read again: it receives F P Fᵀ
    n = dtheta.shape[0]
    mn = m * n
    N = P.shape[0]
    if shrink < 1.0:
        g = math.sqrt(shrink)
        for a in range(m, m + mn):
            for b in range(N):
                P[a, b] *= g
        for a in range(N):
            for b in range(m, m + mn):
                P[a, b] *= g
    for a in range(N):  # ½(Pn + Pnᵀ) in place (the diagonal is unchanged: (v + v)·½ = v)
        for b in range(a + 1, N):
            v = (P[a, b] + P[b, a]) * 0.5
            P[a, b] = v
            P[b, a] = v
    for i in range(N):
        P[i, i] += q_pos if i < m else (q_jac if i < m + mn else q_axis)

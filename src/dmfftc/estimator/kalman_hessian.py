"""The Kalman filter's Hessian state: ``J`` follows its Taylor expansion along the motion.

A random walk models ``J`` as drifting in time, so a filter that trusts it little lags
``J`` as the arm moves (docs/campaigns.md: the relative error of ``Ĵ`` along the commanded
motion grows to ~1 % before a lost path). But ``J`` is a function of θ: over one
increment ``Δθ`` each row moves by the Hessian of its coordinate,
``J_i(θ + Δθ) = J_i(θ) + H_i Δθ + O(‖Δθ‖²)`` with ``H_i = ∂²f_i/∂θ²`` (symmetric). The
state of row i becomes ``z_i = [J_i; η_i]``, ``η_i`` the ``n(n+1)/2`` entries
``H_i[j, l]``, j ≤ l, and the pair ``(Δθ, Δr)`` of a step (``J`` at the step's start)

.. math::
    (K1h)\\quad \\Delta r_i = J_i^T\\Delta\\theta
          + \\tfrac12\\Delta\\theta^T H_i \\Delta\\theta + v_i = g^T z_i + v_i,
          \\qquad g = [\\Delta\\theta;\\ w],\\ \\
          w_{jl} = \\tfrac12 c_{jl}\\Delta\\theta_j\\Delta\\theta_l\\ (c_{jj} = 1,\\ c_{jl} = 2)

    (K2h)\\quad J_i \\leftarrow J_i + H_i\\Delta\\theta,\\quad \\eta_i \\leftarrow \\eta_i; \\qquad
          \\Sigma \\leftarrow F\\Sigma F^T
          + \\mathrm{diag}(q\\varphi\\, I_n,\\ q_H\\|\\Delta\\theta\\|\\, I),
          \\quad F = \\begin{bmatrix} I & G(\\Delta\\theta) \\\\ 0 & I \\end{bmatrix}

with ``(G η_i)_j = Σ_l H_i[j, l] Δθ_l``. The regressor ``g`` and the transition ``F`` are
the same for every row and the noises isotropic, so the block structure of
:mod:`dmfftc.estimator.kalman` carries over: one shared ``s×s`` covariance ``Σ``,
``s = n + n(n+1)/2`` (27 at n = 6), O(s² + s·n²) a step. ``q_H = hessian²`` [(m/rad²)²/rad]
makes ``H`` walk along the path (per radian of motion, as the fused filter's Eq. (F2h)); at
rest nothing changes. Before ``Q`` is added, the ``J`` rows and columns of ``Σ`` are scaled
by ``√(1 − qφ/p_max)`` and the ``H`` ones by ``√(1 − q_H‖Δθ‖/p_hessian)``: the covariance
update of mean-reverting walks, so a direction the motion never excites stays at most
``p_max`` (``J``) or ``p_hessian`` (``H``), as in the plain filter. A step whose walk reaches
the stationary variance (``q_H‖Δθ‖ ≥ p_hessian``, for example a glitch of the encoders that
reads as a jump of many radians) scales by 0: that is the limit of the mean-reverting walk
(the old covariance is forgotten, the new one is the walk's), not a clipped error.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.estimator.broyden import secant_pair

__all__ = [
    "cap_trace",
    "hessian_measurement_update",
    "hessian_predict",
    "kalman_hessian_update",
    "packed_index",
]


def packed_index(n: int) -> np.ndarray:
    """``idx[j, k]``: the position of ``H[j, l] = H[l, j]`` in the packed ``η`` (n×n ints)."""
    idx = np.zeros((n, n), dtype=np.int64)
    p = 0
    for j in range(n):
        for k in range(j, n):
            idx[j, k] = p
            idx[k, j] = p
            p += 1
    return idx


@njit(cache=True)
def hessian_measurement_update(
    J: np.ndarray,
    Hp: np.ndarray,
    S_: np.ndarray,
    h: np.ndarray,
    dr: np.ndarray,
    g: np.ndarray,
    Sg: np.ndarray,
    idx: np.ndarray,
    rvar: float,
) -> float:
    """The measurement update of Eq. (K1h) on every row, in place.

    Args:
        J: (m, n) [m/rad]; Hp: packed Hessians (m, n(n+1)/2) [m/rad²].
        S_: shared covariance Σ (s, s), s = n + n(n+1)/2.
        h: Δθ (n,) [rad]; dr: Δr (m,) [m].
        g, Sg: scratch (s,): the regressor g and Σg.
        idx: :func:`packed_index` (n, n).
        rvar: variance ``r`` of one component of Δr [m²].

    Returns:
        The innovation variance ``gᵀΣg + r``; when it is not finite and positive nothing
        is changed.
    """
    n = h.shape[0]
    m = dr.shape[0]
    s = g.shape[0]
    for j in range(n):
        g[j] = h[j]
        for k in range(j, n):
            g[n + idx[j, k]] = (0.5 if j == k else 1.0) * h[j] * h[k]
    S = rvar
    for a in range(s):
        v = 0.0
        for b in range(s):
            v += S_[a, b] * g[b]
        Sg[a] = v
        S += g[a] * v
    if not (S > 0.0 and math.isfinite(S)):
        return S
    inv = 1.0 / S
    nh = s - n
    for i in range(m):
        e = dr[i]
        for j in range(n):
            e -= J[i, j] * g[j]
        for p in range(nh):
            e -= Hp[i, p] * g[n + p]
        e *= inv
        for j in range(n):
            J[i, j] += e * Sg[j]
        for p in range(nh):
            Hp[i, p] += e * Sg[n + p]
    for a in range(s):
        for b in range(a, s):
            v = S_[a, b] - Sg[a] * Sg[b] * inv
            S_[a, b] = v
            S_[b, a] = v
    return S


@njit(cache=True)
def hessian_predict(
    J: np.ndarray,
    Hp: np.ndarray,
    S_: np.ndarray,
    h: np.ndarray,
    idx: np.ndarray,
    A: np.ndarray,
    qdt: float,
    p_max: float,
    q_h: float,
    p_hessian: float,
) -> None:
    """The time update of Eq. (K2h) over the increment ``h``, in place.

    Args:
        J, Hp, S_: as :func:`hessian_measurement_update`.
        h: Δθ (n,) [rad].
        idx: :func:`packed_index`.
        A: scratch (s, s).
        qdt: the random walk of each ``J`` entry over the step, ``qφ`` [(m/rad)²].
        p_max: stationary variance of a ``J`` entry [(m/rad)²].
        q_h: the walk of each ``H`` entry over the step, ``hessian²‖Δθ‖`` [(m/rad²)²].
        p_hessian: stationary variance of an ``H`` entry [(m/rad²)²].
    """
    n = h.shape[0]
    m = J.shape[0]
    s = S_.shape[0]
    for i in range(m):  # J_i += H_i Δθ
        for j in range(n):
            v = 0.0
            for k in range(n):
                v += Hp[i, idx[j, k]] * h[k]
            J[i, j] += v
    # A = F Σ: only the J rows change, A[j] = Σ[j] + Σ_l h_l Σ[n + idx[j, k]]
    for j in range(n):
        for c in range(s):
            v = S_[j, c]
            for k in range(n):
                v += h[k] * S_[n + idx[j, k], c]
            A[j, c] = v
    for a in range(n, s):
        for c in range(s):
            A[a, c] = S_[a, c]
    # Σ = A Fᵀ: only the J columns change, Σ[:, j] = A[:, j] + Σ_l h_l A[:, n + idx[j, k]]
    for a in range(s):
        for j in range(n):
            v = A[a, j]
            for k in range(n):
                v += h[k] * A[a, n + idx[j, k]]
            S_[a, j] = v
        for c in range(n, s):
            S_[a, c] = A[a, c]
    cj = math.sqrt(max(0.0, 1.0 - qdt / p_max))
    ch = math.sqrt(max(0.0, 1.0 - q_h / p_hessian))
    for a in range(s):
        fa = cj if a < n else ch
        for b in range(a, s):
            fb = cj if b < n else ch
            v = 0.5 * (S_[a, b] + S_[b, a]) * fa * fb
            S_[a, b] = v
            S_[b, a] = v
    for a in range(s):
        S_[a, a] += qdt if a < n else q_h


@njit(cache=True)
def cap_trace(P: np.ndarray, cap: float) -> None:
    """Scale ``P`` in place so that ``trace(P) ≤ cap`` (a numerical backstop)."""
    n = P.shape[0]
    tr = 0.0
    for a in range(n):
        tr += P[a, a]
    if tr > cap:
        s = cap / tr
        for a in range(n):
            for b in range(n):
                P[a, b] *= s


@njit(cache=True)
def kalman_hessian_update(
    theta: np.ndarray,
    r: np.ndarray,
    prev_theta: np.ndarray,
    prev_r: np.ndarray,
    dtheta: np.ndarray,
    dr: np.ndarray,
    J: np.ndarray,
    Hp: np.ndarray,
    P: np.ndarray,
    g: np.ndarray,
    Pg: np.ndarray,
    idx: np.ndarray,
    A: np.ndarray,
    qdt: float,
    rvar: float,
    p_max: float,
    hessian2: float,
    p_hessian: float,
    min_step: float,
) -> int:
    """One step with the Hessian state, in place: Eq. (K1h), then Eq. (K2h), then the cap.

    Args:
        theta, r, prev_theta, prev_r, dtheta, dr: as :func:`kalman_update`.
        J: (m, n) [m/rad]; Hp: packed Hessians (m, n(n+1)/2) [m/rad²].
        P: shared covariance Σ (s, s), s = n + n(n+1)/2.
        g, Pg: scratch (s,); A: scratch (s, s); idx: ``packed_index(n)``.
        qdt: ``qφ`` [(m/rad)²]; rvar: ``r`` [m²]; p_max: bound of a ``J`` entry's variance.
        hessian2: ``hessian²`` [(m/rad²)²/rad]: the walk of ``H`` per radian of motion.
        p_hessian: initial and largest variance of a Hessian entry [(m/rad²)²].
        min_step: dead band ``min_speed · φ`` [rad] on ‖Δθ‖.

    Returns:
        1 after an update, 0 at rest (nothing learnt, nothing moves), -1 for a non-finite
        sample (ignored).
    """
    ss = secant_pair(theta, r, prev_theta, prev_r, dtheta, dr)
    if ss < 0.0:
        return -1
    if ss == 0.0 or ss < min_step * min_step:
        return 0
    hessian_measurement_update(J, Hp, P, dtheta, dr, g, Pg, idx, rvar)
    q_h = hessian2 * math.sqrt(ss)
    hessian_predict(J, Hp, P, dtheta, idx, A, qdt, p_max, q_h, p_hessian)
    n = J.shape[1]
    cap_trace(P, n * p_max + (P.shape[0] - n) * p_hessian)
    return 1

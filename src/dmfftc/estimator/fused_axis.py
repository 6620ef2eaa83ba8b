"""The fused filter's steps on its per-axis covariance (:mod:`dmfftc.estimator.fused`).

Without encoder noise (σθ = 0) the fused filter's dynamics are ``I_m ⊗ F`` (every axis
``i`` of the state ``[p_i; J_i·; D_i·]`` moves with the same increments ``Δθ``, Eqs. (F1),
(F2)) and its measurement noise is isotropic (``S = P_pp + σr² I``, Eq. (F3)). When the
initial covariance is ``I_m ⊗ P₀`` (the reset's diagonal) the covariance stays
``I_m ⊗ P_axis`` exactly: one ``K × K`` matrix ``P_axis`` (``K = 1 + n``, ``+ n`` with
the drift ``D``) shared by the ``m`` axes instead of the dense ``N × N`` one
(``N = m·K``), so a step costs O(K²·n) instead of O(N²·m).

The state ``x`` keeps the dense layout of :mod:`dmfftc.estimator.fused_kernels`
(``[p; vec(J); vec(D)]``, row-major); ``P_axis``'s local index ``l`` of axis ``i`` is
``p_i`` (``l = 0``), ``J_ij`` (``l = 1 + j``) and ``D_ij`` (``l = 1 + n + j``). The
kernels run the dense kernels' operations on the nonzero entries in the same order, so
they give the dense results (bit for bit on x86-64; tests/test_fused_axis.py holds 1e-12).
Hand-written loops because they run inside numba kernels.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.kernel_options import LEAF

__all__ = ["axis_correct", "axis_dense", "axis_predict", "axis_reset"]


@njit(**LEAF)
def axis_reset(Pa: np.ndarray, n: int, p_position: float, p0: float, p_rate: float) -> None:
    """``P_axis = diag(p_position, p0 I_n, p_rate I_n)`` in place (the reset, ``I_m ⊗ P₀``).

    Args:
        Pa: (K, K) with ``K = 1 + n`` (no drift) or ``1 + 2n`` (drift ``D``).
        n: number of joints.
        p_position: initial variance of ``p_i`` [m²].
        p0: initial variance of ``J_ij`` [(m/rad)²].
        p_rate: initial variance of ``D_ij`` [(m/rad/s)²] (read when ``K = 1 + 2n``).
    """
    K = Pa.shape[0]
    for a in range(K):
        for b in range(K):
            Pa[a, b] = 0.0
    Pa[0, 0] = p_position
    for j in range(n):
        Pa[1 + j, 1 + j] = p0
    for a in range(1 + n, K):
        Pa[a, a] = p_rate


@njit(**LEAF)
def axis_predict(
    x: np.ndarray,
    Pa: np.ndarray,
    dtheta: np.ndarray,
    m: int,
    q_pos: float,
    q_jac: float,
    shrink: float,
    dt: float,
    q_rate: float,
    rate: bool,
    h: np.ndarray,
) -> None:
    """Time update over one encoder increment ``Δθ`` on ``P_axis``, in place (Eqs. (F1), (F2)).

    :func:`~dmfftc.estimator.fused_kernels.fused_predict` without the encoder-error block
    (``theta_var = 0``): ``p ← p + J Δθ``, ``J ← J + φ D``; ``P_axis ← F P_axis Fᵀ`` with
    ``F = [[1, Δθᵀ, 0], [0, I, φ I], [0, 0, I]]``, the ``J``/``D`` rows and columns scaled by
    ``√shrink``, then ``diag(q_pos, q_jac I, q_rate I)`` added.

    Args:
        x: dense state (m·K,) updated in place.
        Pa: per-axis covariance (K, K) updated in place (kept exactly symmetric).
        dtheta: increment (n,) [rad].
        m: task dimension.
        q_pos, q_jac, shrink, dt, q_rate, rate: as for ``fused_predict``.
        h: scratch (n,), receives the regressor ``Δθ``.
    """
    n = dtheta.shape[0]
    K = Pa.shape[0]
    mn = m * n
    o_d = m + mn
    for j in range(n):
        h[j] = dtheta[j]
    for c in range(K):  # G = F P (rows)
        s = 0.0
        for j in range(n):
            s += h[j] * Pa[1 + j, c]
        Pa[0, c] += s
    if rate:
        for j in range(n):
            for c in range(K):
                Pa[1 + j, c] += dt * Pa[1 + n + j, c]
    for r in range(K):  # P = G Fᵀ (columns)
        s = 0.0
        for j in range(n):
            s += Pa[r, 1 + j] * h[j]
        Pa[r, 0] += s
        if rate:
            for j in range(n):
                Pa[r, 1 + j] += dt * Pa[r, 1 + n + j]
    for i in range(m):  # the mean (after the covariance, which needed the old J)
        s = 0.0
        for j in range(n):
            s += x[m + i * n + j] * h[j]
        x[i] += s
    if rate:
        for a in range(mn):
            x[m + a] += dt * x[o_d + a]
    if shrink < 1.0:
        g = math.sqrt(shrink)
        for a in range(1, K):
            for b in range(K):
                Pa[a, b] *= g
                Pa[b, a] *= g
    for a in range(K):
        for b in range(a + 1, K):
            v = 0.5 * (Pa[a, b] + Pa[b, a])
            Pa[a, b] = v
            Pa[b, a] = v
    Pa[0, 0] += q_pos
    for j in range(n):
        Pa[1 + j, 1 + j] += q_jac
    for a in range(1 + n, K):
        Pa[a, a] += q_rate


@njit(**LEAF)
def axis_correct(
    x: np.ndarray,
    Pa: np.ndarray,
    y: np.ndarray,
    n: int,
    r_var: float,
    k: np.ndarray,
    A: np.ndarray,
    nu: np.ndarray,
    r_hat: np.ndarray,
) -> float:
    """Measurement update with one camera sample ``y`` on ``P_axis`` (Eqs. (F3)–(F5)).

    :func:`~dmfftc.estimator.fused_kernels.fused_correct` with ``theta_var = 0``:
    ``S = (P_axis[0, 0] + σr²) I_m``, so every axis has the gain ``k = P_axis[:, 0] / s``
    (the same for all axes), ``x_i += k ν_i``, and the Joseph form
    ``P_axis − k aᵀ − a kᵀ + s k kᵀ`` (``a = P_axis[:, 0]``) is applied once.
    ``r_hat`` receives ``r̂ = y − σr² S⁻¹ ν`` (Eq. (F5)).

    Args:
        x: dense state (m·K,), updated in place.
        Pa: per-axis covariance (K, K), updated in place.
        y: camera sample (m,) [m].
        n: number of joints.
        r_var: ``σr²`` [m²] (> 0).
        k, A: scratch with at least K rows (2-D, column 0 is used; the dense kernel's
            ``K`` and ``A`` arrays fit).
        nu: scratch (m,).
        r_hat: receives ``r̂`` (m,) [m].

    Returns:
        The normalised innovation ``νᵀ S⁻¹ ν``, or ``-1.0`` when ``S`` is not positive
        definite, ``y`` or ``Ĵ`` is not finite (then nothing is changed).
    """
    m = y.shape[0]
    K = Pa.shape[0]
    for a in range(m):
        nu[a] = y[a] - x[a]
        if not math.isfinite(nu[a]):
            return -1.0
    for a in range(m * n):  # the dense S has σθ²·(ĴĴᵀ) with σθ² = 0: NaN unless Ĵ is finite
        if not math.isfinite(x[m + a]):
            return -1.0
    s = Pa[0, 0] + r_var
    if not (s > 0.0 and math.isfinite(s)):
        return -1.0
    L = math.sqrt(s)
    for r in range(K):  # K = P[:, :m] S^-1 by the dense kernel's two triangular solves
        k[r, 0] = (Pa[0, r] / L) / L
    nis = 0.0
    for a in range(m):
        w = (nu[a] / L) / L
        r_hat[a] = w
        nis += nu[a] * w
    for a in range(m):
        r_hat[a] = y[a] - r_var * r_hat[a]
    for r in range(K):
        A[r, 0] = Pa[r, 0]
    for i in range(m):
        x[i] += k[0, 0] * nu[i]
        for j in range(n):
            x[m + i * n + j] += k[1 + j, 0] * nu[i]
        if 1 + n < K:
            for j in range(n):
                x[m + m * n + i * n + j] += k[1 + n + j, 0] * nu[i]
    for r in range(K):  # Joseph form
        for c in range(r, K):
            v = Pa[r, c]
            v -= k[r, 0] * A[c, 0] + A[r, 0] * k[c, 0]
            v += k[r, 0] * (s * k[c, 0])
            Pa[r, c] = v
            Pa[c, r] = v
    return nis


@njit(**LEAF)
def axis_dense(Pa: np.ndarray, m: int, n: int, P: np.ndarray) -> None:
    """The dense covariance ``P`` (N×N, the layout of ``fused_kernels``) of ``I_m ⊗ P_axis``."""
    K = Pa.shape[0]
    N = P.shape[0]
    for a in range(N):
        for b in range(N):
            P[a, b] = 0.0
    for i in range(m):
        for a in range(K):
            ga = _glob(i, a, m, n)
            for b in range(K):
                P[ga, _glob(i, b, m, n)] = Pa[a, b]


@njit(**LEAF)
def _glob(i: int, a: int, m: int, n: int) -> int:
    """The dense index of local index ``a`` of axis ``i``."""
    if a == 0:
        return i
    if a <= n:
        return m + i * n + a - 1
    return m + m * n + i * n + a - 1 - n

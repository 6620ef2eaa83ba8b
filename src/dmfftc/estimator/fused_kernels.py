"""The compiled steps of the fused filter (:mod:`dmfftc.estimator.fused`).

Hand-written loops because they run inside numba kernels: the Python estimator calls
them once per control step (and once per replayed step after a late camera frame),
and the compiled engine is meant to call the same kernels from its own loop.

State ``x = [p; vec(J)]`` (``N = m + m·n`` entries): ``p`` [m] the end-effector
position at the *measured* joint angles, ``J`` [m/rad] the Jacobian (row-major,
``x[m + i·n + j] = J_ij``). Covariance ``P`` (N×N). docs/estimators.md derives the
equations; the names below follow it (Eqs. (F1)–(F6)).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.kernel_options import LEAF

__all__ = ["fused_correct", "fused_predict", "fused_predict_hessian", "hessian_noise"]


@njit(**LEAF)
def fused_predict(
    x: np.ndarray,
    P: np.ndarray,
    dtheta: np.ndarray,
    m: int,
    q_pos: float,
    q_jac: float,
    shrink: float,
    dt: float,
    q_rate: float,
    rate: bool,
    theta_var: float,
    h: np.ndarray,
) -> None:
    """Time update over one measured encoder increment ``Δθ``, in place (Eqs. (F1), (F2)).

    State ``x = [r; vec(J); vec(D)?; e?]``: ``r`` (m), ``J`` (m·n, row-major), the
    optional drift ``D = dJ/dt`` (m·n, when ``rate``) and the optional encoder error
    ``e`` of the latest reading (n, when ``theta_var > 0``). With ``θ_true = θ_meas − e``,

    ``r ← r + J (Δθ + e_old − e_new)``, ``J ← J + φ D``, ``D ← D``, ``e ← e_new``,

    linearised at the estimate: ``P ← F P Fᵀ`` with ``∂r/∂J = I_m ⊗ (Δθ + ê)ᵀ`` and
    ``∂r/∂e_old = Ĵ`` (two structured passes, O(N·m·(n+1))), then the fresh reading's
    error enters: ``Var(e) = σθ² I``, ``Cov(r, e) = −σθ² Ĵ``, ``Var(r) += σθ² Ĵ Ĵᵀ``.
    The rows and columns of ``J`` and ``D`` are scaled by ``√shrink`` (a mean-reverting
    walk, which bounds the variance of what the motion never excites) and
    ``diag(q_pos I, q_jac I, q_rate I)`` is added.

    Args:
        x: state (N,) updated in place.
        P: covariance (N, N) updated in place (kept exactly symmetric).
        dtheta: measured increment ``θ_k − θ_{k−1}`` (n,) [rad].
        m: task dimension.
        q_pos: process variance of each position entry over this step [m²].
        q_jac: process variance of each Jacobian entry over this step [(m/rad)²].
        shrink: factor in (0, 1] applied to the Jacobian (and drift) block of ``P``.
        dt: sampling gap φ [s] (for ``J ← J + φ D``).
        q_rate: process variance of each entry of ``D`` over this step [(m/rad/s)²].
        rate: whether the state has the ``D`` block.
        theta_var: ``σθ²`` [rad²]; > 0: the state ends with the ``e`` block (not used by
            :class:`~dmfftc.estimator.fused.FusedEstimator`, which passes 0: linearised
            at ``ê`` it let the camera residual of a curved motion leak into ``ê`` and
            lost the Jacobian on the paper's arm; the camera-noise form of
            :func:`fused_correct` is used instead).
        h: scratch (n,), receives the regressor ``Δθ + ê``.
    """
    n = dtheta.shape[0]
    N = x.shape[0]
    mn = m * n
    o_d = m + mn  # first index of D
    o_e = o_d + (mn if rate else 0)  # first index of e
    enc = theta_var > 0.0
    for j in range(n):
        h[j] = dtheta[j] + (x[o_e + j] if enc else 0.0)
    # G = F P (rows), using the old J and e
    for i in range(m):
        for c in range(N):
            s = 0.0
            for j in range(n):
                s += h[j] * P[m + i * n + j, c]
                if enc:
                    s += x[m + i * n + j] * P[o_e + j, c]
            P[i, c] += s
    if rate:
        for a in range(mn):
            for c in range(N):
                P[m + a, c] += dt * P[o_d + a, c]
    # P = G Fᵀ (columns)
    for r in range(N):
        for i in range(m):
            s = 0.0
            for j in range(n):
                s += P[r, m + i * n + j] * h[j]
                if enc:
                    s += P[r, o_e + j] * x[m + i * n + j]
            P[r, i] += s
        if rate:
            for a in range(mn):
                P[r, m + a] += dt * P[r, o_d + a]
    # the mean (after the covariance, which needed the old J and e)
    for i in range(m):
        s = 0.0
        for j in range(n):
            s += x[m + i * n + j] * h[j]
        x[i] += s
    if rate:
        for a in range(mn):
            x[m + a] += dt * x[o_d + a]
    if enc:  # the fresh reading's error replaces the old one
        for j in range(n):
            x[o_e + j] = 0.0
            for c in range(N):
                P[o_e + j, c] = 0.0
                P[c, o_e + j] = 0.0
        for j in range(n):
            P[o_e + j, o_e + j] = theta_var
            for i in range(m):
                v = -theta_var * x[m + i * n + j]
                P[i, o_e + j] = v
                P[o_e + j, i] = v
        for a in range(m):
            for b in range(m):
                s = 0.0
                for j in range(n):
                    s += x[m + a * n + j] * x[m + b * n + j]
                P[a, b] += theta_var * s
    _shrink_symmetrise_add(P, m, o_e, m + mn, shrink, q_pos, q_jac)
    if rate:
        for a in range(o_d, o_d + mn):
            P[a, a] += q_rate


@njit(**LEAF)
def fused_correct(
    x: np.ndarray,
    P: np.ndarray,
    y: np.ndarray,
    n: int,
    r_var: float,
    theta_var: float,
    S: np.ndarray,
    K: np.ndarray,
    A: np.ndarray,
    nu: np.ndarray,
    r_hat: np.ndarray,
) -> float:
    """Measurement update with one camera sample ``y`` (Eqs. (F3)–(F5)), in place.

    ``y = p − J e + v`` with encoder noise ``e ~ N(0, σθ² I)`` and camera noise
    ``v ~ N(0, σr² I)``: the innovation covariance is ``S = P_pp + σθ² Ĵ Ĵᵀ + σr² I``,
    the gain ``K = P[:, :m] S⁻¹``, the state ``x += K (y − p̂)`` and the covariance the
    Joseph form ``P − K P[:m] − P[:, :m] Kᵀ + K S Kᵀ`` (kept symmetric). ``r_hat``
    receives the estimate of the true position at the sample's instant,
    ``r̂ = y − σr² S⁻¹ (y − p̂)`` (Eq. (F5)).

    Args:
        x, P: state (N,) and covariance (N, N), updated in place.
        y: camera sample (m,) [m].
        n: number of joints.
        r_var: ``σr²`` [m²] (> 0; a floor keeps ``S`` positive definite).
        theta_var: ``σθ²`` [rad²] for a state without the encoder-error block (the
            encoder noise then enters as camera noise ``σθ² Ĵ Ĵᵀ``, the estimator's
            case); 0 when ``e`` is in the state.
        S, K, A, nu: scratch (m, m), (N, m), (N, m), (m,).
        r_hat: receives ``r̂`` (m,) [m].

    Returns:
        The normalised innovation ``νᵀ S⁻¹ ν`` (χ² with m degrees of freedom when the
        model holds), or ``-1.0`` when ``S`` is not positive definite or ``y`` is not
        finite (then nothing is changed).
    """
    m = y.shape[0]
    N = x.shape[0]
    for a in range(m):
        nu[a] = y[a] - x[a]
        if not math.isfinite(nu[a]):
            return -1.0
        for b in range(a, m):
            u = 0.0
            for j in range(n):
                u += x[m + a * n + j] * x[m + b * n + j]
            v = P[a, b] + theta_var * u
            if a == b:
                v += r_var
            S[a, b] = v
            S[b, a] = v
    # Cholesky S = L Lᵀ, L stored in the lower triangle of A[:m, :m] (A is scratch here)
    for a in range(m):
        for b in range(a + 1):
            s = S[a, b]
            for c in range(b):
                s -= A[a, c] * A[b, c]
            if a == b:
                if not (s > 0.0 and math.isfinite(s)):
                    return -1.0
                A[a, a] = math.sqrt(s)
            else:
                A[a, b] = s / A[b, b]
    # K^T = S^-1 P[:m, :]: solve column by column (K[r, :] = S^-1 P[:m, r])
    for r in range(N):
        for a in range(m):  # forward: L z = P[:m, r]
            s = P[a, r]
            for c in range(a):
                s -= A[a, c] * K[r, c]
            K[r, a] = s / A[a, a]
        for a in range(m - 1, -1, -1):  # back: Lᵀ w = z
            s = K[r, a]
            for c in range(a + 1, m):
                s -= A[c, a] * K[r, c]
            K[r, a] = s / A[a, a]
    # w = S^-1 ν (reuse r_hat as scratch, then form r̂); normalised innovation
    for a in range(m):
        s = nu[a]
        for c in range(a):
            s -= A[a, c] * r_hat[c]
        r_hat[a] = s / A[a, a]
    for a in range(m - 1, -1, -1):
        s = r_hat[a]
        for c in range(a + 1, m):
            s -= A[c, a] * r_hat[c]
        r_hat[a] = s / A[a, a]
    nis = 0.0
    for a in range(m):
        nis += nu[a] * r_hat[a]
    for a in range(m):
        r_hat[a] = y[a] - r_var * r_hat[a]
    # A = P[:, :m] (the cross covariance with p) before P changes
    for r in range(N):
        for a in range(m):
            A[r, a] = P[r, a]
    for r in range(N):
        s = 0.0
        for a in range(m):
            s += K[r, a] * nu[a]
        x[r] += s
    for r in range(N):  # Joseph form, exploiting P[:, :m] = A
        for c in range(r, N):
            v = P[r, c]
            for a in range(m):
                v -= K[r, a] * A[c, a] + A[r, a] * K[c, a]
                ks = 0.0
                for b in range(m):
                    ks += S[a, b] * K[c, b]
                v += K[r, a] * ks
            P[r, c] = v
            P[c, r] = v
    return nis


@njit(**LEAF)
def fused_predict_hessian(
    x: np.ndarray,
    P: np.ndarray,
    dtheta: np.ndarray,
    m: int,
    q_pos: float,
    q_jac: float,
    q_hess: float,
    shrink: float,
) -> None:
    """Time update with a Hessian state, in place (Eqs. (F1h), (F2h) of docs/estimators.md).

    State ``x = [p; vec(J); vec(H)]`` (``N = m + m·n + m·n²``): ``H_ijl = ∂J_ij/∂θ_l``
    [m/rad²] (row-major, ``x[m + m·n + (i·n + j)·n + l]``). Over the increment ``Δθ``

    ``p ← p + J Δθ + ½ H[Δθ] Δθ``,  ``J ← J + H[Δθ]``,  ``H ← H``,

    i.e. ``f`` and ``J`` follow their second-order Taylor expansion along the motion, and
    the Jacobian no longer needs a random walk to follow the arm. ``P ← F P Fᵀ`` with
    ``∂p_i/∂J_ij = Δθ_j``, ``∂p_i/∂H_ijl = ½Δθ_jΔθ_l``, ``∂J_ij/∂H_ijl = Δθ_l`` (two
    structured passes, O(N·m·n²)); the rows and columns of ``J`` and ``H`` are scaled by
    ``√shrink`` and ``diag(q_pos I, q_jac I, q_hess I)`` is added.

    Args:
        x: state (N,) updated in place.
        P: covariance (N, N) updated in place (kept exactly symmetric).
        dtheta: encoder increment (n,) [rad].
        m: task dimension.
        q_pos: process variance of each position entry over this step [m²].
        q_jac: process variance of each Jacobian entry over this step [(m/rad)²].
        q_hess: process variance of each Hessian entry over this step [(m/rad²)²].
        shrink: factor in (0, 1] applied to the Jacobian and Hessian blocks of ``P``.
    """
    n = dtheta.shape[0]
    N = x.shape[0]
    mn = m * n
    o_h = m + mn
    for i in range(m):  # rows of p, with the old rows of J
        for c in range(N):
            s = 0.0
            for j in range(n):
                a = o_h + (i * n + j) * n
                s += dtheta[j] * P[m + i * n + j, c]
                u = 0.0
                for lx in range(n):
                    u += dtheta[lx] * P[a + lx, c]
                s += 0.5 * dtheta[j] * u
            P[i, c] += s
    for b in range(mn):  # rows of J
        a = o_h + b * n
        for c in range(N):
            s = 0.0
            for lx in range(n):
                s += dtheta[lx] * P[a + lx, c]
            P[m + b, c] += s
    for r in range(N):  # columns, the same transform
        for i in range(m):
            s = 0.0
            for j in range(n):
                a = o_h + (i * n + j) * n
                s += dtheta[j] * P[r, m + i * n + j]
                u = 0.0
                for lx in range(n):
                    u += dtheta[lx] * P[r, a + lx]
                s += 0.5 * dtheta[j] * u
            P[r, i] += s
        for b in range(mn):
            a = o_h + b * n
            s = 0.0
            for lx in range(n):
                s += dtheta[lx] * P[r, a + lx]
            P[r, m + b] += s
    for i in range(m):  # the mean, p with the old J
        s = 0.0
        for j in range(n):
            a = o_h + (i * n + j) * n
            u = 0.0
            for lx in range(n):
                u += x[a + lx] * dtheta[lx]
            s += (x[m + i * n + j] + 0.5 * u) * dtheta[j]
        x[i] += s
    for b in range(mn):
        a = o_h + b * n
        s = 0.0
        for lx in range(n):
            s += x[a + lx] * dtheta[lx]
        x[m + b] += s
    _shrink_symmetrise_add(P, m, N, o_h, shrink, q_pos, q_jac)
    hessian_noise(P, m, n, q_hess)


@njit(**LEAF)
def _shrink_symmetrise_add(  # type: ignore[no-untyped-def]
    P, m, shrunk_end, jac_end, shrink, q_pos, q_jac
):
    """The common end of both time updates, in place: rows and columns ``m:shrunk_end``
    scaled by ``√shrink``, ``P`` made exactly symmetric, ``q_pos`` added to the position
    diagonal and ``q_jac`` to the Jacobian diagonal ``m:jac_end``."""
    N = P.shape[0]
    if shrink < 1.0:
        g = math.sqrt(shrink)
        for a in range(m, shrunk_end):
            for b in range(N):
                P[a, b] *= g
                P[b, a] *= g
    for a in range(N):
        for b in range(a + 1, N):
            v = 0.5 * (P[a, b] + P[b, a])
            P[a, b] = v
            P[b, a] = v
    for i in range(m):
        P[i, i] += q_pos
    for a in range(m, jac_end):
        P[a, a] += q_jac


@njit(**LEAF)
def hessian_noise(P: np.ndarray, m: int, n: int, q: float) -> None:
    """Add ``q`` [(m/rad²)²] to the Hessian block of ``P``, keeping ``H`` symmetric.

    ``H_ijl = ∂²f_i/∂θ_j∂θ_l = H_ilj``: the variance ``q`` enters each pair ``(j, l)``,
    ``(l, j)`` fully correlated, so the two entries move together and their difference
    keeps its (zero) prior variance (used for the prior too, Eq. (F2h)).
    """
    o_h = m + m * n
    for i in range(m):
        for j in range(n):
            for lx in range(n):
                a = o_h + (i * n + j) * n + lx
                P[a, a] += q
                if lx != j:
                    P[a, o_h + (i * n + lx) * n + j] += q

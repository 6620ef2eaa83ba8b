"""The numba kernels of the exact QP2 solver (semismooth Newton on the dual).

:class:`dmfftc.solver.exact.ExactSolver` documents the method; these are its
compiled parts, callable from other compiled loops (the fast engine).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.kernel_options import LEAF
from dmfftc.solver.base import (
    PROBLEM_OK,
    FloatArray,
    check_problem_kernel,
)

__all__ = [
    "EXACT_CONVERGED",
    "EXACT_INFEASIBLE",
    "EXACT_MAX_ITERATIONS",
    "EXACT_NONFINITE",
    "EXACT_STALLED",
    "cholesky_solve",
    "exact_kernel",
    "make_exact_workspace",
]


#: Status codes returned by :func:`exact_kernel`.
EXACT_CONVERGED = 0
EXACT_MAX_ITERATIONS = 1
EXACT_STALLED = 2
EXACT_NONFINITE = 3
EXACT_INFEASIBLE = 4

_ARMIJO = 1e-4
_STALL_SCALE_CAP = 1e4
_PIVOT_RTOL = 1e-13
_LEVENBERG_RTOL = 1e-10


# Hand-written on purpose (issue 12): the exact QP runs inside the compiled (numba)
# control loop, where no library solver (scipy, qpsolvers) can be called. The helpers of
# exact_kernel are inlined into it (numba IR, the same arithmetic): a call of a compiled
# function takes its arrays field by field, which costs ~5 % of a warm-started solve.
@njit(cache=True)
def make_exact_workspace(n: int, p: int) -> tuple[FloatArray, FloatArray]:
    """Workspace of :func:`exact_kernel`.

    Args:
        n: Number of variables.
        p: Number of rows of ``C``.

    Returns:
        ``(work, H)``: a float64 vector of length ``7n + 4p`` and a ``(p, p)`` matrix.
    """
    return np.empty(7 * n + 4 * p), np.empty((p, p))


@njit(inline="always")
def _cholesky(H: FloatArray, delta: float, pivot_tol: float) -> bool:
    """Factor ``H + δI = L Lᵀ`` in place (``L`` in the lower triangle); False on breakdown."""
    p = H.shape[0]
    for j in range(p):
        s = H[j, j] + delta
        for k in range(j):
            s -= H[j, k] * H[j, k]
        if not s > pivot_tol:
            return False
        ljj = math.sqrt(s)
        H[j, j] = ljj
        for i in range(j + 1, p):
            t = H[i, j]
            for k in range(j):
                t -= H[i, k] * H[j, k]
            H[i, j] = t / ljj
    return True


@njit(inline="always")
def _cholesky_substitute(L: FloatArray, b: FloatArray, out: FloatArray) -> None:
    """Solve ``L Lᵀ out = b`` with the factor of :func:`_cholesky` (``out`` may be ``b``)."""
    p = L.shape[0]
    for i in range(p):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * out[k]
        out[i] = s / L[i, i]
    for i in range(p - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, p):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]


@njit(cache=True)
def cholesky_solve(A: FloatArray, b: FloatArray, delta: float) -> tuple[FloatArray, bool]:
    """Solve ``(A + δI) x = b`` for a symmetric positive definite ``A`` (small, dense).

    Args:
        A: Symmetric matrix, shape ``(p, p)`` (only its lower triangle is read; not modified).
        b: Right-hand side, shape ``(p,)``.
        delta: Shift ``δ ≥ 0`` added to the diagonal.

    Returns:
        ``(x, ok)``; ``ok`` is False (and ``x`` meaningless) if ``A + δI`` is not numerically
        positive definite.
    """
    L = A.copy()
    x = np.zeros(b.shape[0])
    if not _cholesky(L, delta, 0.0):
        return x, False
    _cholesky_substitute(L, b, x)
    return x, True


@njit(inline="always")
def _clip_integral(a: float, b: float, lo: float, hi: float) -> float:
    """``∫_a^b clip(s, lo, hi) ds`` computed piecewise (exact up to rounding of each piece)."""
    if a == b:
        return 0.0
    sign = 1.0
    if b < a:
        a, b = b, a
        sign = -1.0
    total = 0.0
    if a < lo:
        total += lo * (min(b, lo) - a)
    s0 = max(a, lo)
    s1 = min(b, hi)
    if s1 > s0:
        total += 0.5 * (s1 - s0) * (s1 + s0)
    if b > hi:
        total += hi * (b - max(a, hi))
    return sign * total


@njit(inline="always")
def _dual_point(
    C: FloatArray,
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    u: FloatArray,
    v: FloatArray,
    x: FloatArray,
    F: FloatArray,
    xa: FloatArray,
    want_su: bool = True,
) -> tuple[float, float, float]:
    """``v = Cᵀu``, ``x = clip(v)``, ``F = Cx − d`` (``xa`` is scratch of length ``n``).

    ``want_su = False`` skips the scale ``s_u`` (returned as 0): it is only needed when a
    step stalls, and the kernel then evaluates it again at the same point.

    Returns:
        ``(‖F‖_∞, s_x, s_u)``: the residual (inf if not finite) and two scales of its rounding
        error: ``s_x = max_j (|d_j| + Σ_i |C_ji x_i|)``, the size of the terms of ``Cx − d``,
        and ``s_u = max_j (|d_j| + Σ_i |C_ji| (|x_i| + [i free] Σ_k |C_ki u_k|))``, which adds
        the rounding error of ``(Cᵀu)_i`` carried by a free ``x_i`` (a clipped one is exact).
    """
    p, n = C.shape
    for i in range(n):
        v[i] = 0.0
        xa[i] = 0.0
    if want_su:
        for j in range(p):
            uj = u[j]
            for i in range(n):
                t = C[j, i] * uj
                v[i] += t
                xa[i] += abs(t)
    else:
        for j in range(p):
            uj = u[j]
            for i in range(n):
                v[i] += C[j, i] * uj
    for i in range(n):
        vi = v[i]
        if lower[i] < vi < upper[i]:
            x[i] = vi
        else:
            x[i] = min(max(vi, lower[i]), upper[i])
            xa[i] = 0.0
    fmax = 0.0
    sx = 0.0
    su = 0.0
    for j in range(p):
        s = -d[j]
        mx = abs(d[j])
        mu = 0.0
        for i in range(n):
            c = C[j, i]
            t = c * x[i]
            s += t
            mx += abs(t)
            if want_su:
                mu += abs(c) * xa[i]
        F[j] = s
        sx = max(sx, mx)
        su = max(su, mx + mu) if want_su else 0.0
        a = abs(s)
        if not a <= fmax:  # also catches NaN
            fmax = a if math.isfinite(a) else math.inf
    return fmax, sx, su


@njit(inline="always")
def _trial(
    C: FloatArray,
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    u: FloatArray,
    step: FloatArray,
    t: float,
    ut: FloatArray,
    vt: FloatArray,
    xt: FloatArray,
    Ft: FloatArray,
    xa: FloatArray,
) -> tuple[float, float]:
    """Evaluate ``u + tΔ``: fill ``ut, vt, xt, Ft``; return ``(‖Ft‖_∞, s_x)``.

    The scales are those of :func:`_dual_point`; φ's decrease is :func:`_decrease`.
    """
    for j in range(C.shape[0]):
        ut[j] = u[j] + t * step[j]
    ft, sx, _ = _dual_point(C, d, lower, upper, ut, vt, xt, Ft, xa, False)
    return ft, sx


@njit(inline="always")
def _decrease(
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    u: FloatArray,
    v: FloatArray,
    ut: FloatArray,
    vt: FloatArray,
) -> float:
    """``φ(u') − φ(u)`` for the trial point ``u' = ut`` of :func:`_trial` (``vt = Cᵀu'``).

    ``φ(u') − φ(u) = Σ_i ∫_{v_i}^{v'_i} clip_i(s) ds − (u' − u)ᵀd`` with ``v = Cᵀu``, since
    ``∂φ/∂v_i = clip_i(v_i)`` (``φ = −D``); computed so, it keeps its relative accuracy for
    small steps. Only needed when the trial point has not converged already.
    """
    dphi = 0.0
    for i in range(v.shape[0]):
        dphi += _clip_integral(v[i], vt[i], lower[i], upper[i])
    for j in range(u.shape[0]):
        dphi -= (ut[j] - u[j]) * d[j]
    return dphi


@njit(inline="always")
def _directional_slope(
    v: FloatArray, w: FloatArray, lower: FloatArray, upper: FloatArray, t: float, wd: float
) -> float:
    """``ψ'(t) = wᵀ clip(v + t w) − Δᵀd`` with ``ψ(t) = φ(u + tΔ)``, ``w = CᵀΔ``, ``wd = Δᵀd``."""
    s = -wd
    for i in range(v.shape[0]):
        wi = w[i]
        if wi != 0.0:
            s += wi * min(max(v[i] + t * wi, lower[i]), upper[i])
    return s


@njit(inline="always")
def _exact_line_search(
    v: FloatArray,
    w: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    wd: float,
    slope: float,
    breaks: FloatArray,
) -> tuple[float, float]:
    """Minimise the convex piecewise quadratic ``ψ(t) = φ(u + tΔ)`` over ``t > 0``.

    ``ψ'`` is continuous, nondecreasing and linear between the breakpoints
    ``t = (bound_i − v_i)/w_i``, so its first zero is found by walking the sorted breakpoints
    and interpolating linearly on the segment where it changes sign.

    Args:
        v: ``Cᵀu``, shape ``(n,)``.
        w: ``CᵀΔ``, shape ``(n,)``.
        lower: Lower bounds.
        upper: Upper bounds.
        wd: ``Δᵀd``.
        slope: ``ψ'(0) = Δᵀ F(u) < 0``.
        breaks: Scratch space of length ``≥ 2n``.

    Returns:
        ``(t, g)``: the minimiser ``t > 0`` and ``g = 0``; or, if ``ψ`` decreases without bound
        (then ``Δᵀ(Cx − d) ≤ g < 0`` for every ``x`` in the box: a certificate that ``Cx = d``
        is infeasible), ``t = inf`` and ``g = lim ψ'``.
    """
    n = v.shape[0]
    nb = 0
    for i in range(n):
        wi = w[i]
        if wi != 0.0:
            for bound in (lower[i], upper[i]):
                if math.isfinite(bound):
                    tb = (bound - v[i]) / wi
                    if tb > 0.0 and math.isfinite(tb):
                        # insertion sort: at most 2n ≤ 16 breakpoints
                        k = nb
                        while k > 0 and breaks[k - 1] > tb:
                            breaks[k] = breaks[k - 1]
                            k -= 1
                        breaks[k] = tb
                        nb += 1
    t_prev = 0.0
    g_prev = slope
    for k in range(nb):
        tk = breaks[k]
        if tk <= t_prev:
            continue
        gk = _directional_slope(v, w, lower, upper, tk, wd)
        if gk >= 0.0:
            return t_prev + (tk - t_prev) * (-g_prev / (gk - g_prev)), 0.0
        t_prev = tk
        g_prev = gk
    # Beyond the last breakpoint ψ' is linear with slope Σ w_i² over the i that stay free.
    curv = 0.0
    for i in range(n):
        wi = w[i]
        if (wi > 0.0 and upper[i] == math.inf) or (wi < 0.0 and lower[i] == -math.inf):
            curv += wi * wi
    if curv > 0.0:
        return t_prev - g_prev / curv, 0.0
    return math.inf, g_prev


@njit(inline="always")
def _certifies_infeasibility(
    v: FloatArray, u: FloatArray, d: FloatArray, lower: FloatArray, upper: FloatArray, thr: float
) -> bool:
    """Farkas test: ``max_{lower ≤ x ≤ upper} uᵀ(Cx − d) < −thr ‖u‖₁`` (``v = Cᵀu``).

    If it holds, no ``x`` in the box has ``‖Cx − d‖_∞ ≤ thr``. On an infeasible problem the
    dual iterates diverge along such a direction, so testing ``u`` itself costs no pass
    over ``C``.
    """
    g = 0.0
    for i in range(v.shape[0]):
        vi = v[i]
        if vi > 0.0:
            g += vi * upper[i]
        elif vi < 0.0:
            g += vi * lower[i]
    unorm = 0.0
    for j in range(u.shape[0]):
        g -= u[j] * d[j]
        unorm += abs(u[j])
    return g < -thr * unorm


@njit(inline="always")
def _free_hessian(
    C: FloatArray, lower: FloatArray, upper: FloatArray, v: FloatArray, H: FloatArray
) -> float:
    """Lower triangle of ``H = C_𝓕 C_𝓕ᵀ`` on the free set of ``v = Cᵀu``; return ``max H_jj``.

    Each ``H_ab`` is summed over the free ``i`` in increasing order (one free test per ``i``).
    """
    p, n = C.shape
    for a in range(p):
        for b in range(a + 1):
            H[a, b] = 0.0
    for i in range(n):
        if lower[i] < v[i] < upper[i]:
            for a in range(p):
                ca = C[a, i]
                for b in range(a + 1):
                    H[a, b] += ca * C[b, i]
    hmax = 0.0
    for a in range(p):
        hmax = max(hmax, H[a, a])
    return hmax


@njit(**LEAF)
def exact_kernel(
    C: FloatArray,
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    u: FloatArray,
    x: FloatArray,
    max_iterations: int,
    tol: float,
    work: FloatArray,
    H: FloatArray,
) -> tuple[int, float, int]:
    """Semismooth Newton iterations on ``F(u) = C clip(Cᵀu) − d = 0`` from ``u`` (in place).

    Each step solves ``(C_𝓕C_𝓕ᵀ + δI) Δ = −F`` (``δ = 0`` unless the Cholesky factorisation
    breaks down, then ``δ = 10⁻¹⁰ max_j H_jj``), takes the full step if it passes the Armijo
    test ``φ(u + Δ) ≤ φ(u) + σ Δᵀ∇φ`` (``σ = 10⁻⁴``) and otherwise the exact minimiser of
    ``φ`` along ``Δ`` (``φ`` is piecewise quadratic along a line: see
    :func:`_exact_line_search`). Infeasibility is detected by a Farkas test on ``u``.

    Args:
        C: Constraint matrix, shape ``(p, n)``, C-contiguous float64.
        d: Right-hand side, shape ``(p,)``.
        lower: Lower bounds of ``x``, shape ``(n,)``.
        upper: Upper bounds of ``x``, shape ``(n,)``.
        u: Multipliers, shape ``(p,)``: the warm start on entry, the last iterate on exit.
        x: Output, shape ``(n,)``: ``clip(Cᵀu, lower, upper)`` at the returned ``u`` (equal to
            the bound where ``lower_i = upper_i``).
        max_iterations: Maximum number of Newton steps.
        tol: Converged when ``‖F‖_∞ ≤ tol · s_x`` (see the module docstring).
        work: Vector workspace of :func:`make_exact_workspace` (length ``≥ 7n + 4p``).
        H: Matrix workspace, shape ``(p, p)``.

    Returns:
        ``(k, residual, status)``: Newton steps done, ``‖F(u)‖₂`` (the KKT residual of Eq. (26)
        at ``(x, u)``) and one of :data:`EXACT_CONVERGED`, :data:`EXACT_MAX_ITERATIONS`,
        :data:`EXACT_STALLED` (no decrease of ``φ`` could be made, ``F`` above the rounding
        level), :data:`EXACT_INFEASIBLE` (a certificate that no ``x`` of the box has
        ``‖Cx − d‖_∞ ≤ tol · s_x`` was found) or :data:`EXACT_NONFINITE` (``u`` overflowed;
        ``u`` and ``x`` are then set to ``0`` and ``clip(0)``).
    """
    p, n = C.shape
    v = work[0:n]
    vt = work[n : 2 * n]
    xt = work[2 * n : 3 * n]
    w = work[3 * n : 4 * n]
    breaks = work[4 * n : 6 * n]
    xa = work[6 * n : 7 * n]
    F = work[7 * n : 7 * n + p]
    Ft = work[7 * n + p : 7 * n + 2 * p]
    step = work[7 * n + 2 * p : 7 * n + 3 * p]
    ut = work[7 * n + 3 * p : 7 * n + 4 * p]

    fmax, sx, su = _dual_point(C, d, lower, upper, u, v, x, F, xa, False)
    status = EXACT_MAX_ITERATIONS
    k = 0
    while True:
        threshold = tol * sx
        if fmax <= threshold:
            status = EXACT_CONVERGED
            break
        if not math.isfinite(fmax):
            status = EXACT_NONFINITE
            break
        if k > 0 and _certifies_infeasibility(v, u, d, lower, upper, threshold):
            status = EXACT_INFEASIBLE
            break
        if k >= max_iterations:
            break
        # Newton direction: (C_F C_Fᵀ + δI) Δ = −F.
        hmax = _free_hessian(C, lower, upper, v, H)
        if not _cholesky(H, 0.0, _PIVOT_RTOL * hmax):
            hmax = _free_hessian(C, lower, upper, v, H)  # the failed attempt overwrote H
            delta = _LEVENBERG_RTOL * hmax if hmax > 0.0 else 1.0
            if not _cholesky(H, delta, 0.0):
                status = EXACT_NONFINITE
                break
        for j in range(p):
            Ft[j] = -F[j]
        _cholesky_substitute(H, Ft, step)
        slope = 0.0
        for j in range(p):
            slope += F[j] * step[j]
        if not slope < 0.0:  # rounding spoilt Δ: fall back on the steepest descent of φ
            slope = 0.0
            for j in range(p):
                step[j] = -F[j]
                slope -= F[j] * F[j]
        # The full step if it passes the Armijo test on φ = −D ...
        # (φ's decrease is only computed when the trial point has not converged)
        ft, sxt = _trial(C, d, lower, upper, u, step, 1.0, ut, vt, xt, Ft, xa)
        accepted = ft <= tol * sxt or _decrease(d, lower, upper, u, v, ut, vt) <= _ARMIJO * slope
        if not accepted:
            # ... otherwise the exact minimiser of φ along Δ.
            wd = 0.0
            for j in range(p):
                wd += step[j] * d[j]
            for i in range(n):
                s = 0.0
                for j in range(p):
                    s += C[j, i] * step[j]
                w[i] = s
            t, g_inf = _exact_line_search(v, w, lower, upper, wd, slope, breaks)
            if t < math.inf:
                ft, sxt = _trial(C, d, lower, upper, u, step, t, ut, vt, xt, Ft, xa)
                accepted = ft <= tol * sxt or _decrease(d, lower, upper, u, v, ut, vt) < 0.0
            else:
                wabs = 0.0
                for j in range(p):
                    wabs += abs(step[j])
                if g_inf < -threshold * wabs:
                    status = EXACT_INFEASIBLE
                    break
        if not accepted:
            # No decrease of φ is possible: converged if F is at the level of the rounding
            # error of x = clip(Cᵀu) (capped: at most 10⁴ times the plain scale).
            # s_u at the current point (skipped on the hot path): same v, x, F again
            _, _, su = _dual_point(C, d, lower, upper, u, v, x, F, xa, True)
            if fmax <= tol * min(su, _STALL_SCALE_CAP * sx):
                status = EXACT_CONVERGED
            else:
                status = EXACT_STALLED
            break
        for j in range(p):
            u[j] = ut[j]
            F[j] = Ft[j]
        for i in range(n):
            v[i] = vt[i]
            x[i] = xt[i]
        fmax = ft
        sx = sxt
        k += 1

    if status == EXACT_NONFINITE:
        for j in range(p):
            u[j] = 0.0
        _dual_point(C, d, lower, upper, u, v, x, F, xa)
    res = 0.0
    for j in range(p):
        res += F[j] * F[j]
    return k, math.sqrt(res), status


@njit(**LEAF)
def _exact_entry(
    C: FloatArray,
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    u: FloatArray,
    x: FloatArray,
    max_iterations: int,
    tol: float,
    work: FloatArray,
    H: FloatArray,
) -> tuple[int, int, float, int]:
    """:func:`check_problem_kernel` then :func:`exact_kernel`: one dispatch for the wrapper."""
    code = check_problem_kernel(C, d, lower, upper)
    if code != PROBLEM_OK:
        return code, 0, math.nan, EXACT_NONFINITE
    k, res, status = exact_kernel(C, d, lower, upper, u, x, max_iterations, tol, work, H)
    return PROBLEM_OK, k, res, status

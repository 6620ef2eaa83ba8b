"""The exact QP2 solver's line search, inlined into its kernels (:mod:`dmfftc.solver.exact_kernel`).

When the full Newton step fails the Armijo test, the step is the exact minimiser of
``ψ(t) = φ(u + tΔ)`` along ``Δ`` (a convex piecewise quadratic): :func:`exact_line_search`
walks its breakpoints, :func:`decrease` measures ``φ``'s change accurately for small steps.
The sizes are arguments, as in :mod:`dmfftc.solver.exact_parts`; only the loops
(:func:`~dmfftc.solver.exact_kernel.exact_kernel_loops`) take this path.

Hand-written on purpose (issue 12): these run inside the compiled (numba) control loop,
where no library solver can be called.
"""

from __future__ import annotations

import math

from numba import njit

from dmfftc.solver.base import FloatArray

__all__ = ["clip_integral", "decrease", "directional_slope", "exact_line_search"]


@njit(inline="always")
def clip_integral(a: float, b: float, lo: float, hi: float) -> float:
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
def decrease(
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    u: FloatArray,
    v: FloatArray,
    ut: FloatArray,
    vt: FloatArray,
    p: int,
    n: int,
) -> float:
    """``φ(u') − φ(u)`` for the trial point ``u' = ut`` of :func:`trial` (``vt = Cᵀu'``).

    ``φ(u') − φ(u) = Σ_i ∫_{v_i}^{v'_i} clip_i(s) ds − (u' − u)ᵀd`` with ``v = Cᵀu``, since
    ``∂φ/∂v_i = clip_i(v_i)`` (``φ = −D``); computed so, it keeps its relative accuracy for
    small steps. Only needed when the trial point has not converged already.
    """
    dphi = 0.0
    for i in range(n):
        dphi += clip_integral(v[i], vt[i], lower[i], upper[i])
    for j in range(p):
        dphi -= (ut[j] - u[j]) * d[j]
    return dphi


@njit(inline="always")
def directional_slope(
    v: FloatArray, w: FloatArray, lower: FloatArray, upper: FloatArray, t: float, wd: float, n: int
) -> float:
    """``ψ'(t) = wᵀ clip(v + t w) − Δᵀd`` with ``ψ(t) = φ(u + tΔ)``, ``w = CᵀΔ``, ``wd = Δᵀd``."""
    s = -wd
    for i in range(n):
        wi = w[i]
        if wi != 0.0:
            s += wi * min(max(v[i] + t * wi, lower[i]), upper[i])
    return s


@njit(inline="always")
def exact_line_search(
    v: FloatArray,
    w: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    wd: float,
    slope: float,
    breaks: FloatArray,
    n: int,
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
        gk = directional_slope(v, w, lower, upper, tk, wd, n)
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

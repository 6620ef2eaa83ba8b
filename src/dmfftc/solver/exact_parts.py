"""The inlined helpers of the exact QP2 solver's kernels (:mod:`dmfftc.solver.exact_kernel`).

Each takes the sizes ``p`` (rows of ``C``) and ``n`` (variables) as arguments instead of
reading them from the arrays' shapes: :func:`~dmfftc.solver.exact_kernel.exact_kernel_loops`
passes the shapes, and the unrolled fast path of :func:`~dmfftc.solver.exact_kernel.exact_kernel`
passes constants, so that LLVM sees fixed trip counts and unrolls the loops (numba inlines
these functions into the caller, ``inline="always"``, before LLVM runs). The arithmetic and
its order are the same either way.

Hand-written on purpose (issue 12): these run inside the compiled (numba) control loop,
where no library solver (scipy, qpsolvers) can be called.
"""

from __future__ import annotations

import math

from numba import njit

from dmfftc.kernel_options import LEAF
from dmfftc.solver.base import FloatArray

__all__ = [
    "certifies_infeasibility",
    "cholesky",
    "cholesky_substitute",
    "dual_point",
    "free_hessian",
    "newton_direction",
    "shifted_direction",
    "trial",
    "workspace",
]

_PIVOT_RTOL = 1e-13
_LEVENBERG_RTOL = 1e-10


@njit(inline="always")
def cholesky(H: FloatArray, delta: float, pivot_tol: float, p: int) -> bool:
    """Factor ``H + δI = L Lᵀ`` in place (``L`` in the lower triangle); False on breakdown."""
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
def cholesky_substitute(L: FloatArray, b: FloatArray, out: FloatArray, p: int) -> None:
    """Solve ``L Lᵀ out = b`` with the factor of :func:`cholesky` (``out`` may be ``b``)."""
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


@njit(inline="always")
def dual_point(
    C: FloatArray,
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    u: FloatArray,
    v: FloatArray,
    x: FloatArray,
    F: FloatArray,
    xa: FloatArray,
    want_su: bool,
    p: int,
    n: int,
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
def trial(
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
    p: int,
    n: int,
) -> tuple[float, float]:
    """Evaluate ``u + tΔ``: fill ``ut, vt, xt, Ft``; return ``(‖Ft‖_∞, s_x)``.

    The scales are those of :func:`dual_point`; φ's decrease is :func:`decrease`.
    """
    for j in range(p):
        ut[j] = u[j] + t * step[j]
    ft, sx, _ = dual_point(C, d, lower, upper, ut, vt, xt, Ft, xa, False, p, n)
    return ft, sx


@njit(inline="always")
def certifies_infeasibility(
    v: FloatArray,
    u: FloatArray,
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    thr: float,
    p: int,
    n: int,
) -> bool:
    """Farkas test: ``max_{lower ≤ x ≤ upper} uᵀ(Cx − d) < −thr ‖u‖₁`` (``v = Cᵀu``).

    If it holds, no ``x`` in the box has ``‖Cx − d‖_∞ ≤ thr``. On an infeasible problem the
    dual iterates diverge along such a direction, so testing ``u`` itself costs no pass
    over ``C``.
    """
    g = 0.0
    for i in range(n):
        vi = v[i]
        if vi > 0.0:
            g += vi * upper[i]
        elif vi < 0.0:
            g += vi * lower[i]
    unorm = 0.0
    for j in range(p):
        g -= u[j] * d[j]
        unorm += abs(u[j])
    return g < -thr * unorm


@njit(inline="always")
def free_hessian(
    C: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    v: FloatArray,
    H: FloatArray,
    p: int,
    n: int,
) -> float:
    """Lower triangle of ``H = C_𝓕 C_𝓕ᵀ`` on the free set of ``v = Cᵀu``; return ``max H_jj``.

    Each ``H_ab`` is summed over the free ``i`` in increasing order (one free test per ``i``).
    """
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


@njit(inline="always")
def newton_direction(
    C: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    v: FloatArray,
    F: FloatArray,
    H: FloatArray,
    rhs: FloatArray,
    step: FloatArray,
    p: int,
    n: int,
) -> tuple[bool, float]:
    """The Newton direction ``(C_𝓕C_𝓕ᵀ + δI) Δ = −F`` into ``step``, and ``ψ'(0) = Δᵀ F``.

    ``δ = 0`` unless the factorisation breaks down (a pivot below ``10⁻¹³ max_j H_jj``); then
    :func:`shifted_direction` (``δ = 10⁻¹⁰ max_j H_jj``). If rounding spoilt ``Δ``
    (``ΔᵀF ≥ 0``), the steepest descent ``Δ = −F``. ``rhs`` is scratch (``p``).

    Returns:
        ``(found, slope)``: ``found`` False if no direction (the shifted factorisation broke
        down too).
    """
    hmax = free_hessian(C, lower, upper, v, H, p, n)
    if not cholesky(H, 0.0, _PIVOT_RTOL * hmax, p):
        return shifted_direction(C, lower, upper, v, F, H, rhs, step)
    return _substitute_direction(F, H, rhs, step, p)


@njit(inline="always")
def _substitute_direction(
    F: FloatArray, L: FloatArray, rhs: FloatArray, step: FloatArray, p: int
) -> tuple[bool, float]:
    """``Δ`` from the factor ``L`` of :func:`cholesky`, or ``−F`` if rounding spoilt it."""
    for j in range(p):
        rhs[j] = -F[j]
    cholesky_substitute(L, rhs, step, p)
    slope = 0.0
    for j in range(p):
        slope += F[j] * step[j]
    if not slope < 0.0:  # rounding spoilt Δ: fall back on the steepest descent of φ
        slope = 0.0
        for j in range(p):
            step[j] = -F[j]
            slope -= F[j] * F[j]
    return True, slope


@njit(**LEAF)
def shifted_direction(
    C: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    v: FloatArray,
    F: FloatArray,
    H: FloatArray,
    rhs: FloatArray,
    step: FloatArray,
) -> tuple[bool, float]:
    """:func:`newton_direction` after a breakdown: ``δ = 10⁻¹⁰ max_j H_jj`` (``H`` overwritten).

    Not inlined, unlike the other helpers: the unrolled first step of
    :func:`~dmfftc.solver.exact_kernel.exact_kernel` takes this fall-back too, for each of
    its six sizes, and one compiled copy with the sizes read from ``C`` (the same arithmetic,
    so the same bits) compiles in far less time than six unrolled ones: ``exact_kernel``
    took 53 s to compile with it against 69 s with six inlined copies (one signature, an
    empty cache), for about 4 % more time on the QPs of lost sweep episodes.
    """
    p, n = C.shape
    hmax = free_hessian(C, lower, upper, v, H, p, n)  # the failed attempt overwrote H
    delta = _LEVENBERG_RTOL * hmax if hmax > 0.0 else 1.0
    if not cholesky(H, delta, 0.0, p):
        return False, 0.0
    return _substitute_direction(F, H, rhs, step, p)


@njit(inline="always")
def workspace(work: FloatArray, p: int, n: int) -> tuple[FloatArray, ...]:
    """The vectors in ``work`` (length ``≥ 7n + 4p``): ``v, vt, xt, w, breaks, xa`` (``n``
    each, ``breaks`` ``2n``) and ``F, Ft, step, ut`` (``p`` each)."""
    return (
        work[0:n],
        work[n : 2 * n],
        work[2 * n : 3 * n],
        work[3 * n : 4 * n],
        work[4 * n : 6 * n],
        work[6 * n : 7 * n],
        work[7 * n : 7 * n + p],
        work[7 * n + p : 7 * n + 2 * p],
        work[7 * n + 2 * p : 7 * n + 3 * p],
        work[7 * n + 3 * p : 7 * n + 4 * p],
    )

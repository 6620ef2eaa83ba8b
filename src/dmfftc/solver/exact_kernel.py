"""The numba kernels of the exact QP2 solver (semismooth Newton on the dual).

:class:`dmfftc.solver.exact.ExactSolver` documents the method; these are its
compiled parts, callable from other compiled loops (the fast engine).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.kernel_cache import refresh_kernel_cache
from dmfftc.kernel_options import LEAF
from dmfftc.solver.base import (
    PROBLEM_OK,
    FloatArray,
    check_problem_kernel,
)
from dmfftc.solver.exact_line_search import decrease, exact_line_search
from dmfftc.solver.exact_parts import (
    certifies_infeasibility,
    cholesky,
    cholesky_substitute,
    dual_point,
    newton_direction,
    trial,
    workspace,
)

__all__ = [
    "EXACT_CONVERGED",
    "EXACT_INFEASIBLE",
    "EXACT_MAX_ITERATIONS",
    "EXACT_NONFINITE",
    "EXACT_STALLED",
    "UNROLLED_SIZES",
    "cholesky_solve",
    "exact_kernel",
    "exact_kernel_loops",
    "make_exact_workspace",
    "refresh_exact_cache",
]


#: Status codes returned by :func:`exact_kernel`.
EXACT_CONVERGED = 0
EXACT_MAX_ITERATIONS = 1
EXACT_STALLED = 2
EXACT_NONFINITE = 3
EXACT_INFEASIBLE = 4

_ARMIJO = 1e-4
_STALL_SCALE_CAP = 1e4


#: ``(n, p)`` pairs whose common call :func:`exact_kernel` runs unrolled: 6- and 7-joint arms
#: on the position task (``m`` = 3) with 0, 1 or 2 locked joints (as the LVI kernels').
UNROLLED_SIZES: tuple[tuple[int, int], ...] = ((6, 3), (6, 4), (6, 5), (7, 3), (7, 4), (7, 5))


# Hand-written on purpose (issue 12): the exact QP runs inside the compiled (numba)
# control loop, where no library solver (scipy, qpsolvers) can be called. The helpers of
# the kernels are inlined into them (numba IR, the same arithmetic): a call of a compiled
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
    if not cholesky(L, delta, 0.0, L.shape[0]):
        return x, False
    cholesky_substitute(L, b, x, L.shape[0])
    return x, True


@njit(**LEAF)
def exact_kernel_loops(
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
    :func:`exact_line_search`). Infeasibility is detected by a Farkas test on ``u``.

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
    v, vt, xt, w, breaks, xa, F, Ft, step, ut = workspace(work, p, n)

    fmax, sx, su = dual_point(C, d, lower, upper, u, v, x, F, xa, False, p, n)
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
        if k > 0 and certifies_infeasibility(v, u, d, lower, upper, threshold, p, n):
            status = EXACT_INFEASIBLE
            break
        if k >= max_iterations:
            break
        # Newton direction: (C_F C_Fᵀ + δI) Δ = −F.
        found, slope = newton_direction(C, lower, upper, v, F, H, Ft, step, p, n)
        if not found:
            status = EXACT_NONFINITE
            break
        # The full step if it passes the Armijo test on φ = −D ...
        # (φ's decrease is only computed when the trial point has not converged)
        ft, sxt = trial(C, d, lower, upper, u, step, 1.0, ut, vt, xt, Ft, xa, p, n)
        accepted = (
            ft <= tol * sxt or decrease(d, lower, upper, u, v, ut, vt, p, n) <= _ARMIJO * slope
        )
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
            t, g_inf = exact_line_search(v, w, lower, upper, wd, slope, breaks, n)
            if t < math.inf:
                ft, sxt = trial(C, d, lower, upper, u, step, t, ut, vt, xt, Ft, xa, p, n)
                accepted = ft <= tol * sxt or decrease(d, lower, upper, u, v, ut, vt, p, n) < 0.0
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
            _, _, su = dual_point(C, d, lower, upper, u, v, x, F, xa, True, p, n)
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
        dual_point(C, d, lower, upper, u, v, x, F, xa, True, p, n)
    res = 0.0
    for j in range(p):
        res += F[j] * F[j]
    return k, math.sqrt(res), status


@njit(inline="always")
def _one_step(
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
    p: int,
    n: int,
) -> tuple[bool, int, float, int]:
    """The common calls of :func:`exact_kernel_loops`, for constant sizes ``p``, ``n``.

    It does what the loops do when the warm start has converged already, or when their first
    Newton step (its fall-backs included: the shifted factorisation, the steepest descent)
    passes the Armijo test in full and then converges (the active set did not change, the
    usual case in a control loop) or is followed by the certificate of infeasibility (the
    usual case once a QP has no solution: the call after a failed one starts from ``u = 0``).
    The same operations in the same order, so the same ``u``, ``x`` and residual. Anything
    else (a line search, a second step, no direction, no step allowed) returns
    ``done = False`` with ``u`` and ``x`` untouched, and the loops then run from the start.

    Returns:
        ``(done, k, residual, status)``, the last three as :func:`exact_kernel_loops` returns
        them when ``done``.
    """
    v, vt, xt, _, _, xa, F, Ft, step, ut = workspace(work, p, n)
    fmax, sx, _ = dual_point(C, d, lower, upper, u, v, xt, F, xa, False, p, n)
    k = 0
    status = EXACT_CONVERGED
    if not fmax <= tol * sx:  # not converged at the warm start: one Newton step (the loops')
        if not math.isfinite(fmax) or max_iterations < 1:
            return False, 0, 0.0, EXACT_NONFINITE
        found, slope = newton_direction(C, lower, upper, v, F, H, Ft, step, p, n)
        if not found:  # the shifted factorisation broke down too: the loops' NONFINITE
            return False, 0, 0.0, EXACT_NONFINITE
        ft, sxt = trial(C, d, lower, upper, u, step, 1.0, ut, vt, xt, Ft, xa, p, n)
        if not ft <= tol * sxt:  # not converged: the loops' Armijo test, then their next step's
            if not decrease(d, lower, upper, u, v, ut, vt, p, n) <= _ARMIJO * slope:
                return False, 0, 0.0, EXACT_NONFINITE
            threshold = tol * sxt
            if not math.isfinite(ft):
                return False, 0, 0.0, EXACT_NONFINITE
            if not certifies_infeasibility(vt, ut, d, lower, upper, threshold, p, n):
                return False, 0, 0.0, EXACT_NONFINITE
            status = EXACT_INFEASIBLE
        for j in range(p):
            u[j] = ut[j]
            F[j] = Ft[j]
        k = 1
    for i in range(n):
        x[i] = xt[i]
    res = 0.0
    for j in range(p):
        res += F[j] * F[j]
    return True, k, math.sqrt(res), status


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
    """QP2 (Eqs. (18)–(20)) by :func:`exact_kernel_loops`, its common call unrolled for the arms.

    Same arguments and results as :func:`exact_kernel_loops`, bit for bit. For the shapes of
    :data:`UNROLLED_SIZES` the common calls (converged at the warm start, or after one full
    Newton step, or certified infeasible after it) run in :func:`_one_step` with the sizes as
    constants, so that LLVM unrolls their loops (about 1.6× faster on paper-B's QPs:
    ``benchmarks/unrolled_kernels.py``); every other call runs the loops. Each branch is
    written out: numba makes a constant of a literal argument only.
    """
    p, n = C.shape
    done, k, res, status = False, 0, 0.0, EXACT_NONFINITE
    if n == 6:
        if p == 4:
            done, k, res, status = _one_step(C, d, lower, upper, u, x, max_iterations, tol,
                                             work, H, 4, 6)  # fmt: skip
        elif p == 3:
            done, k, res, status = _one_step(C, d, lower, upper, u, x, max_iterations, tol,
                                             work, H, 3, 6)  # fmt: skip
        elif p == 5:
            done, k, res, status = _one_step(C, d, lower, upper, u, x, max_iterations, tol,
                                             work, H, 5, 6)  # fmt: skip
    elif n == 7:
        if p == 4:
            done, k, res, status = _one_step(C, d, lower, upper, u, x, max_iterations, tol,
                                             work, H, 4, 7)  # fmt: skip
        elif p == 3:
            done, k, res, status = _one_step(C, d, lower, upper, u, x, max_iterations, tol,
                                             work, H, 3, 7)  # fmt: skip
        elif p == 5:
            done, k, res, status = _one_step(C, d, lower, upper, u, x, max_iterations, tol,
                                             work, H, 5, 7)  # fmt: skip
    if done:
        return k, res, status
    return exact_kernel_loops(C, d, lower, upper, u, x, max_iterations, tol, work, H)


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


def refresh_exact_cache() -> None:
    """Flush numba's cache of this module's kernels if their inlined helpers' modules changed.

    The helpers there are inlined into the kernels here, and numba invalidates a cached
    function only when its own file changes (:func:`dmfftc.kernel_cache.refresh_kernel_cache`;
    once per process).
    """
    kernels = (
        ("exact_kernel_loops", exact_kernel_loops),
        ("exact_kernel", exact_kernel),
        ("_exact_entry", _exact_entry),
    )
    refresh_kernel_cache(kernels, ("dmfftc.solver.exact_parts", "dmfftc.solver.exact_line_search"))

"""The paper's discrete projection (LVI) solver of QP2, Eqs. (26)-(29).

QP2 (Eqs. (18)-(20)) is written as the linear variational inequality of Eqs. (21)-(25) on
``y = [x; u] ∈ R^{n+p}`` with ``Q = [[I, −Cᵀ], [C, 0]]``, ``z = [0; −d]`` and the box
``Ω = {[lower; −∞] ≤ y ≤ [upper; +∞]}``. One iteration of the solver is::

    e(y)    = y − P_Ω(y − (Qy + z))                 (26)
    g(y)    = Qᵀ e(y) + (Qy + z)                    (27)
    y^{k+1} = P_Ω(y^k − ρ(y^k) g(y^k))              (28)
    ρ(y)    = ‖e(y)‖² / ‖(Qᵀ + I) e(y)‖²            (29)

and the distance ``‖y^k − y*‖`` to any solution ``y*`` does not increase (Eq. (30)).

``Q`` is never formed: with ``w = Qy + z = [x − Cᵀu; Cx − d]``,

* ``e = [x − clip(Cᵀu); Cx − d]``,
* ``Qᵀe = [e_x + Cᵀe_u; −C e_x]``, ``g = Qᵀe + w``, ``(Qᵀ + I)e = [2e_x + Cᵀe_u; e_u − C e_x]``,

so an iteration costs two passes over ``C`` (each fusing a product with ``C`` and one with
``Cᵀ``) and a few vector loops. :func:`lvi_kernel_loops` writes them as loops for any size,
working in place on ``y`` with a preallocated workspace (:func:`make_lvi_workspace`).
:func:`lvi_kernel` is the kernel every caller uses (:class:`LVISolver`, the thin Python
wrapper with the warm start, and the compiled control loop): for the arms' sizes (``n`` = 6
or 7, ``p`` = 3 to 5: :data:`dmfftc.solver.lvi_codegen.SIZES`) it runs the same operations
in the same order unrolled, every value in a register (:mod:`dmfftc.solver.lvi_unrolled`:
the same iterates, about 2× faster), for any other size the loops.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from dmfftc.errors import ConfigError
from dmfftc.kernel_options import LEAF
from dmfftc.solver.base import (
    PROBLEM_OK,
    FloatArray,
    Solver,
    as_arrays,
    check_problem_kernel,
    kkt_residual_kernel,
    raise_for_problem_code,
)
from dmfftc.solver.lvi_unrolled import lvi_fixed

__all__ = ["LVISolver", "lvi_kernel", "lvi_kernel_loops", "make_lvi_workspace"]


@njit(cache=True)
def make_lvi_workspace(n: int, p: int) -> FloatArray:
    """Workspace of :func:`lvi_kernel` for ``n`` variables and ``p`` equality constraints.

    Args:
        n: Number of variables (joints).
        p: Number of rows of ``C``.

    Returns:
        An uninitialised float64 array of length ``3n + 2p``.
    """
    return np.empty(3 * n + 2 * p)


@njit(**LEAF)
def _lvi_error(
    C: FloatArray,
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    y: FloatArray,
    wx: FloatArray,
    ex: FloatArray,
    eu: FloatArray,
) -> float:
    """Compute ``w_x = x − Cᵀu``, ``e(y)`` of Eq. (26) in ``(ex, eu)``; return ``‖e‖²``.

    ``e_u = (Qy + z)_u = Cx − d`` because the ``u`` part of ``Ω`` is unbounded.
    """
    p, n = C.shape
    for i in range(n):
        wx[i] = 0.0
    for j in range(p):
        uj = y[n + j]
        s = -d[j]
        for i in range(n):
            c = C[j, i]
            wx[i] += c * uj
            s += c * y[i]
        eu[j] = s
    ee = 0.0
    for j in range(p):
        ee += eu[j] * eu[j]
    for i in range(n):
        ctu = wx[i]
        xi = y[i]
        ex[i] = xi - min(max(ctu, lower[i]), upper[i])
        wx[i] = xi - ctu
        ee += ex[i] * ex[i]
    return ee


@njit(**LEAF)
def lvi_kernel_loops(
    C: FloatArray,
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    y: FloatArray,
    iterations: int,
    tol: float,
    work: FloatArray,
) -> tuple[int, float, bool]:
    """Run up to ``iterations`` steps of Eq. (28) from ``y`` (updated in place).

    Stops early when ``‖e(y)‖₂ ≤ tol`` (``tol = 0``: only if ``e`` is exactly zero, so all
    iterations run) or when ``‖(Qᵀ + I)e‖ = 0`` (then ``e = 0``: ``Qᵀ + I`` is nonsingular since
    its symmetric part ``diag(2I, I)`` is positive definite).

    Args:
        C: Constraint matrix, shape ``(p, n)``, C-contiguous float64.
        d: Right-hand side, shape ``(p,)``.
        lower: Lower bounds of ``x``, shape ``(n,)``.
        upper: Upper bounds of ``x``, shape ``(n,)``.
        y: State ``[x; u]``, shape ``(n + p,)``; the initial point on entry, the last iterate on
            exit. It is first projected onto ``Ω`` (``x`` clipped into the box), which changes
            nothing for an iterate of Eq. (28) and makes the returned ``x`` feasible for the
            box even when no step is taken (``y⁰ = 0`` outside the box, or a warm start after
            the bounds moved).
        iterations: Maximum number of steps of Eq. (28).
        tol: Stopping tolerance on ``‖e(y)‖₂``.
        work: Workspace from :func:`make_lvi_workspace` (length ``≥ 3n + 2p``).

    Returns:
        ``(k, residual, finite)``: the number of steps done, ``‖e(y)‖₂`` at the returned ``y``
        and whether ``y`` is finite.
    """
    p, n = C.shape
    wx = work[0:n]
    ex = work[n : 2 * n]
    cte = work[2 * n : 3 * n]
    eu = work[3 * n : 3 * n + p]
    ce = work[3 * n + p : 3 * n + 2 * p]
    tol2 = tol * tol
    for i in range(n):  # y ← P_Ω(y): a no-op on any iterate of Eq. (28)
        y[i] = min(max(y[i], lower[i]), upper[i])
    ee = _lvi_error(C, d, lower, upper, y, wx, ex, eu)
    k = 0
    while k < iterations and ee > tol2:
        # Cᵀ e_u and C e_x in one pass over C.
        for i in range(n):
            cte[i] = 0.0
        for j in range(p):
            euj = eu[j]
            s = 0.0
            for i in range(n):
                c = C[j, i]
                cte[i] += c * euj
                s += c * ex[i]
            ce[j] = s
        # ‖(Qᵀ + I) e‖², Eq. (29).
        den = 0.0
        for i in range(n):
            t = 2.0 * ex[i] + cte[i]
            den += t * t
        for j in range(p):
            t = eu[j] - ce[j]
            den += t * t
        if not den > 0.0:
            break
        rho = ee / den
        # y ← P_Ω(y − ρ g), g = Qᵀe + (Qy + z), Eqs. (27)-(28).
        for i in range(n):
            v = y[i] - rho * (ex[i] + cte[i] + wx[i])
            y[i] = min(max(v, lower[i]), upper[i])
        for j in range(p):
            y[n + j] -= rho * (eu[j] - ce[j])  # (Qᵀe)_u = −C e_x, (Qy + z)_u = e_u
        k += 1
        ee = _lvi_error(C, d, lower, upper, y, wx, ex, eu)
    finite = True
    for i in range(n + p):
        if not math.isfinite(y[i]):
            finite = False
    return k, math.sqrt(ee), finite


@njit(**LEAF)
def lvi_kernel(
    C: FloatArray,
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    y: FloatArray,
    iterations: int,
    tol: float,
    work: FloatArray,
) -> tuple[int, float, bool]:
    """Eqs. (26)-(29): :func:`lvi_kernel_loops`, unrolled for the arms' sizes.

    Same arguments and results as :func:`lvi_kernel_loops`. For a shape of ``C`` in
    :data:`dmfftc.solver.lvi_codegen.SIZES` the kernel of :mod:`dmfftc.solver.lvi_unrolled`
    runs instead: the same floating-point operations in the same order, so the same iterates
    (equal entry by entry; only the sign of a zero may differ), and ``work`` is not used.
    """
    done, k, res, finite = lvi_fixed(C, d, lower, upper, y, iterations, tol)
    if done:
        return k, res, finite
    return lvi_kernel_loops(C, d, lower, upper, y, iterations, tol, work)


@njit(**LEAF)
def _lvi_entry(
    C: FloatArray,
    d: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    y: FloatArray,
    iterations: int,
    tol: float,
    work: FloatArray,
) -> tuple[int, int, float, bool]:
    """:func:`check_problem_kernel` then :func:`lvi_kernel`: one dispatch for the wrapper."""
    code = check_problem_kernel(C, d, lower, upper)
    if code != PROBLEM_OK:
        return code, 0, math.nan, True
    k, res, finite = lvi_kernel(C, d, lower, upper, y, iterations, tol, work)
    return PROBLEM_OK, k, res, finite


class LVISolver(Solver):
    """The paper's discrete projection solver, Eqs. (26)-(29), with a warm start.

    Each call runs ``iterations`` steps of Eq. (28) (fewer if ``‖e(y)‖₂ ≤ tol`` first). With
    ``warm_start`` the state ``y = [x; u]`` returned by a call is the initial state of the next;
    if the number ``p`` of rows of ``C`` changed (a locked joint added or removed a row of ``A``)
    ``x`` is kept and ``u`` restarts from 0, as the paper's initial ``u``. The very first state
    is ``y = 0``. The initial state is projected onto ``Ω`` (see :func:`lvi_kernel`), so the
    returned ``x`` is always inside the box.

    Attributes:
        name: ``"lvi"``.
        iterations_per_call: Maximum steps of Eq. (28) per call.
        tol: Early-stop tolerance on ``‖e(y)‖₂`` (0: always run all steps).
        warm_start: Whether to start from the previous call's state.

    The statistics of the last call: :attr:`iterations` is the number of steps done,
    :attr:`residual` is ``‖e(y)‖₂`` at the returned ``y`` and :attr:`converged` is
    ``residual ≤ tol`` (so with ``tol = 0`` it is True only at an exact solution: look at
    :attr:`residual`). If the state ever became non-finite (only possible with absurd data) it
    is reset to 0, the returned ``x`` is ``clip(0, lower, upper)`` and ``converged`` is False.
    """

    name: ClassVar[str] = "lvi"

    def __init__(self, iterations: int = 50, tol: float = 0.0, warm_start: bool = True) -> None:
        """Create the solver.

        Args:
            iterations: Steps of Eq. (28) per call, an int ≥ 1.
            tol: Early-stop tolerance on ``‖e(y)‖₂``, finite and ≥ 0.
            warm_start: Start each call from the previous call's ``y``.

        Raises:
            ConfigError: If ``iterations`` or ``tol`` is invalid (the message names
                ``solver.iterations`` / ``solver.tol``).
        """
        super().__init__()
        if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer):
            raise ConfigError(f"solver.iterations must be an int ≥ 1; got {iterations!r}")
        if iterations < 1:
            raise ConfigError(f"solver.iterations must be an int ≥ 1; got {iterations}")
        if isinstance(tol, bool) or not isinstance(tol, int | float | np.floating | np.integer):
            raise ConfigError(f"solver.tol must be a finite number ≥ 0; got {tol!r}")
        if not (math.isfinite(tol) and tol >= 0.0):
            raise ConfigError(f"solver.tol must be a finite number ≥ 0; got {tol!r}")
        self.iterations_per_call = int(iterations)
        self.tol = float(tol)
        self.warm_start = bool(warm_start)
        self._y: FloatArray = np.zeros(0)
        self._n = -1
        self._p = -1
        self._work: FloatArray = np.zeros(0)

    def reset(self) -> None:
        """Forget the warm start: the next call starts from ``y = 0``."""
        super().reset()
        self._y = np.zeros(0)
        self._n = -1
        self._p = -1

    def solve(self, C: ArrayLike, d: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> FloatArray:
        """Run the iterations of Eq. (28) on QP2 and return ``x``.

        Args:
            C: Constraint matrix ``[J; A]``, shape ``(p, n)``.
            d: Right-hand side, shape ``(p,)``.
            lower: Lower bounds of ``x``, shape ``(n,)``.
            upper: Upper bounds of ``x``, shape ``(n,)``.

        Returns:
            ``x = y[:n]`` after the iterations (a new, finite array).

        Raises:
            ValueError: If the problem is malformed (see :func:`~dmfftc.solver.base.as_problem`).
        """
        C, d, lower, upper = as_arrays(C, d, lower, upper)
        p, n = C.shape
        if n != self._n or not self.warm_start:
            self._y = np.zeros(n + p)
            self._work = make_lvi_workspace(n, p)
        elif p != self._p:
            y = np.zeros(n + p)
            y[:n] = self._y[:n]
            self._y = y
            self._work = make_lvi_workspace(n, p)
        self._n = n
        self._p = p
        y = self._y
        code, k, res, finite = _lvi_entry(
            C, d, lower, upper, y, self.iterations_per_call, self.tol, self._work
        )
        raise_for_problem_code(code)
        self._iterations = int(k)
        if not finite:
            y[:] = 0.0
            y[:n] = np.clip(y[:n], lower, upper)
            self._u = y[n:].copy()
            self._residual = float(kkt_residual_kernel(C, d, lower, upper, y[:n], y[n:]))
            self._converged = False
            return y[:n].copy()
        self._residual = float(res)
        self._converged = self._residual <= self.tol
        self._u = y[n:].copy()
        return y[:n].copy()

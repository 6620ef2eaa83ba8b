"""Exact solution of QP2 by a semismooth Newton method on its dual.

QP2 (Eqs. (18)-(20)) is ``min ½‖x‖²`` s.t. ``C x = d``, ``lower ≤ x ≤ upper``. Its dual
function, for multipliers ``u ∈ R^p`` of ``C x = d``, is::

    D(u) = min_{lower ≤ x ≤ upper} ½‖x‖² − uᵀ(Cx − d)
         = ½‖x(u)‖² − (Cᵀu)ᵀ x(u) + uᵀd,          x(u) = clip(Cᵀu, lower, upper),

a concave, continuously differentiable, piecewise quadratic function with
``∇D(u) = d − C x(u)``. We minimise ``φ = −D``, i.e. solve::

    F(u) = C clip(Cᵀu, lower, upper) − d = 0

and return ``x = clip(Cᵀu)``; then ``(x, u)`` satisfies Eq. (24) (``e(y) = [0; F(u)]`` in
Eq. (26)), so :attr:`~dmfftc.solver.base.Solver.residual` is ``‖F(u)‖₂``.

Newton step: with the free set ``𝓕 = {i : lower_i < (Cᵀu)_i < upper_i}`` a generalised Hessian
of ``φ`` is ``H = C_𝓕 C_𝓕ᵀ`` and the step solves ``(H + δI) Δ = −F`` by a dense Cholesky
factorisation, with ``δ = 0`` unless the factorisation breaks down (a pivot below
``10⁻¹³ max_j H_jj``: ``H`` singular or numerically so, which locked *and* clipped or pinned
joints make common), then a tiny Levenberg term ``δ = 10⁻¹⁰ max_j H_jj``.

Step length: the full step is taken if it passes the Armijo test
``φ(u + Δ) ≤ φ(u) + σ Δᵀ∇φ(u)`` (``σ = 10⁻⁴``), where ``φ(u + tΔ) − φ(u)`` is computed per
coordinate as ``∫ clip`` over ``[(Cᵀu)_i, (Cᵀ(u + tΔ))_i]`` minus ``t Δᵀd`` so that it keeps
its relative accuracy for small steps. Otherwise, instead of halving ``t``, the step is the
exact minimiser of ``ψ(t) = φ(u + tΔ)``: ``ψ`` is a convex piecewise quadratic whose
derivative is linear between the at most ``2n`` breakpoints where a ``(Cᵀ(u + tΔ))_i``
crosses a bound, so its minimiser is found by a walk over the sorted breakpoints. (Plain
backtracking makes no progress after a regularised step, whose length along the null space
of ``H`` is arbitrary.) Once the free set is that of the solution one full step ends the
iteration, hence a KKT residual at rounding level (~1e-14): cold, a problem with ``n ≤ 8``
takes 1 to 6 Newton steps; warm started from the previous ``u``, a control step usually
takes 0 or 1.

Converged when ``‖F(u)‖_∞ ≤ tol · s_x`` with ``s_x = max_j (|d_j| + Σ_i |C_ji x_i|)``, the
size of the terms of ``Cx − d`` (for the unit-scale ``C`` and ``d`` of a robot arm this is
``tol · max(1, ‖d‖_∞)`` up to a factor of order one; unlike that test it is invariant under
a scaling of ``C`` and ``d``); if no decrease of ``φ`` is possible any more, also when
``‖F‖_∞`` is at the level of the rounding error of ``Cᵀu`` (ill-conditioned ``C``, large
``u``; at most ``10⁴ tol · s_x``).

Infeasibility: when QP2 has no solution (``C x = d`` cannot be met inside the box, or ``C``
is rank-deficient with ``d`` outside its range) ``φ`` is unbounded below and ``u`` diverges
along a Farkas direction: once ``max_{lower ≤ x ≤ upper} uᵀ(Cx − d) < −tol · s_x ‖u‖₁``, no
``x`` of the box has ``‖Cx − d‖_∞ ≤ tol · s_x`` and the method stops (usually after 1 to 3
steps); it also stops after ``max_iterations``. The clipped ``x = clip(Cᵀu)`` is then
returned with ``converged = False`` (or :class:`InfeasibleError` is raised when ``strict``).

:func:`exact_kernel` is a plain ``numba.njit`` function on float64 arrays with a preallocated
workspace (:func:`make_exact_workspace`) so that a numba control loop can call it directly.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from dmfftc.errors import ConfigError, InfeasibleError
from dmfftc.solver.base import (
    FloatArray,
    Solver,
    as_arrays,
    raise_for_problem_code,
)
from dmfftc.solver.exact_kernel import (
    EXACT_CONVERGED,
    EXACT_INFEASIBLE,
    EXACT_MAX_ITERATIONS,
    EXACT_NONFINITE,
    EXACT_STALLED,
    _exact_entry,
    cholesky_solve,
    exact_kernel,
    make_exact_workspace,
    refresh_exact_cache,
)

__all__ = [
    "EXACT_CONVERGED",
    "EXACT_INFEASIBLE",
    "EXACT_MAX_ITERATIONS",
    "EXACT_NONFINITE",
    "EXACT_STALLED",
    "ExactSolver",
    "cholesky_solve",
    "exact_kernel",
    "make_exact_workspace",
]


class ExactSolver(Solver):
    """Exact QP2 solver: semismooth Newton on the dual, warm-started from the previous ``u``.

    Attributes:
        name: ``"exact"``.
        tol: Converged when ``‖C x − d‖_∞ ≤ tol · max_j (|d_j| + Σ_i |C_ji x_i|)``.
        max_iterations: Maximum Newton steps per call.
        strict: Raise :class:`~dmfftc.errors.InfeasibleError` instead of returning an
            unconverged ``x``.

    After a call, :attr:`iterations` is the number of Newton steps, :attr:`residual` is
    ``‖e(y)‖₂ = ‖C x − d‖₂`` (Eq. (26): the ``x`` part of ``e`` is 0 because
    ``x = clip(Cᵀu)``) and :attr:`converged` tells whether the test above was met. If not (no
    solution), the returned ``x`` is ``clip(Cᵀu)`` at the last ``u`` (``clip(0)`` if ``u``
    overflowed) and the next call starts from ``u = 0``.
    """

    name: ClassVar[str] = "exact"

    def __init__(self, tol: float = 1e-13, max_iterations: int = 50, strict: bool = False) -> None:
        """Create the solver.

        Args:
            tol: Relative tolerance on ``‖F(u)‖_∞``, finite and ≥ 0.
            max_iterations: Maximum Newton steps per call, an int ≥ 1.
            strict: Raise :class:`~dmfftc.errors.InfeasibleError` when not converged.

        Raises:
            ConfigError: If ``tol`` or ``max_iterations`` is invalid (naming
                ``solver.tol`` / ``solver.max_iterations``).
        """
        super().__init__()
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, int | np.integer):
            raise ConfigError(f"solver.max_iterations must be an int ≥ 1; got {max_iterations!r}")
        if max_iterations < 1:
            raise ConfigError(f"solver.max_iterations must be an int ≥ 1; got {max_iterations}")
        if isinstance(tol, bool) or not isinstance(tol, int | float | np.floating | np.integer):
            raise ConfigError(f"solver.tol must be a finite number ≥ 0; got {tol!r}")
        if not (math.isfinite(tol) and tol >= 0.0):
            raise ConfigError(f"solver.tol must be a finite number ≥ 0; got {tol!r}")
        self.tol = float(tol)
        self.max_iterations = int(max_iterations)
        self.strict = bool(strict)
        self._n = -1
        refresh_exact_cache()  # before the first call loads the kernels (once per process)
        self._work: FloatArray = np.zeros(0)
        self._H: FloatArray = np.zeros((0, 0))

    def reset(self) -> None:
        """Forget the warm start: the next call starts from ``u = 0``."""
        super().reset()
        self._n = -1

    def workspace(self, p: int, n: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The warm start ``u`` (p,) and the workspace ``(work, H)`` of a ``p × n`` call.

        The previous call's ``u`` when the shape is the same and that call converged, else
        ``u = 0`` (and a new workspace for a new shape). For a caller that runs
        :func:`~dmfftc.solver.exact_kernel.exact_kernel` itself inside a compiled step
        (:mod:`dmfftc.controller_step`), then hands its outcome to :meth:`record`.
        """
        if n != self._n or p != self._u.shape[0]:
            self._u = np.zeros(p)
            self._work, self._H = make_exact_workspace(n, p)
            self._n = n
        return self._u, self._work, self._H

    def record(self, code: int, k: int, res: float, status: int) -> None:
        """Take the outcome of a call on :meth:`workspace`'s arrays, as :meth:`solve` does.

        Args:
            code: :func:`~dmfftc.solver.base.check_problem_kernel`'s code of the problem.
            k: Newton steps done. res: ``‖Cx − d‖₂``. status: the kernel's status.

        Raises:
            ValueError: If the problem was malformed (``code``).
            InfeasibleError: If ``strict`` and the method did not converge.
        """
        raise_for_problem_code(code)
        self._iterations = int(k)
        self._residual = float(res)
        self._converged = status == EXACT_CONVERGED
        if not self._converged:
            self._n = -1  # do not warm-start the next call from a diverging u
            if self.strict:
                reason = {
                    EXACT_MAX_ITERATIONS: f"no convergence in {k} Newton steps",
                    EXACT_STALLED: f"line search stalled after {k} Newton steps",
                    EXACT_NONFINITE: "the multipliers overflowed",
                    EXACT_INFEASIBLE: f"infeasibility certified after {k} Newton steps",
                }[int(status)]
                raise InfeasibleError(
                    f"QP has no solution ({reason}, ‖Cx − d‖₂ = {res:.3g}): the task cannot be "
                    "met within the joint-velocity bounds with the locked joints; relax the task "
                    "or the bounds"
                )

    def solve(self, C: ArrayLike, d: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> FloatArray:
        """Solve QP2 exactly and return ``x = clip(Cᵀu, lower, upper)``.

        Args:
            C: Constraint matrix ``[J; A]``, shape ``(p, n)``.
            d: Right-hand side, shape ``(p,)``.
            lower: Lower bounds of ``x``, shape ``(n,)``.
            upper: Upper bounds of ``x``, shape ``(n,)``.

        Returns:
            ``x`` (a new, finite array inside the box).

        Raises:
            ValueError: If the problem is malformed (see :func:`~dmfftc.solver.base.as_problem`).
            InfeasibleError: If ``strict`` and the method did not converge.
        """
        C, d, lower, upper = as_arrays(C, d, lower, upper)
        p, n = C.shape
        u, work, H = self.workspace(p, n)
        x = np.empty(n)
        code, k, res, status = _exact_entry(
            C, d, lower, upper, u, x, self.max_iterations, self.tol, work, H
        )
        self.record(code, k, res, status)
        return x

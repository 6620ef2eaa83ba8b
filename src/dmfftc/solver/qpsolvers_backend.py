"""QP2 solved by an external QP solver through ``qpsolvers`` (optional extra ``dmfftc[qp]``).

QP2 (Eqs. (18)-(20)) is passed as ``qpsolvers.Problem(P=I, q=0, A=C, b=d, lb=lower, ub=upper)``.
``qpsolvers`` is imported only when a solver is created, so that this module (and the
registry in :mod:`dmfftc.solver`) import without it; a missing ``qpsolvers`` or backend raises
:class:`~dmfftc.errors.BackendNotInstalledError` with the ``pip install 'dmfftc[qp]'`` hint.

The multipliers ``u`` of Eq. (21) (``x = clip(Cᵀu)``) are ``u = −y`` from the backend's
equality duals ``y`` (``qpsolvers`` writes stationarity as ``Px + q + Aᵀy + z_box = 0``); if
the backend gives none, ``u`` is the least-squares solution of ``C_𝓕ᵀ u = x_𝓕`` on the free
variables. :attr:`~dmfftc.solver.base.Solver.residual` is then ``‖e(y)‖₂`` of Eq. (26) by
:func:`~dmfftc.solver.base.kkt_residual`.
"""

from __future__ import annotations

import importlib
import math
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from dmfftc.errors import BackendNotInstalledError, InfeasibleError
from dmfftc.solver.base import FloatArray, Solver, as_problem, kkt_residual_kernel

__all__ = ["QPSOLVERS_BACKENDS", "QpsolversSolver", "backend_available"]

#: Backends registered as ``"qpsolvers:<backend>"`` in :data:`dmfftc.solver.SOLVERS`.
QPSOLVERS_BACKENDS: tuple[str, ...] = ("daqp", "osqp", "proxqp", "quadprog")

_PIP_HINT = "pip install 'dmfftc[qp]'"

#: Tight accuracy settings for the first-order backends (their defaults are ~1e-3 to 1e-5).
_BACKEND_OPTIONS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10, "polish": True, "max_iter": 100_000},
    "proxqp": {"eps_abs": 1e-12, "eps_rel": 0.0},
}

_CLASSES: dict[str, type[QpsolversSolver]] = {}


def _import_qpsolvers() -> Any:
    """Import ``qpsolvers`` or raise :class:`BackendNotInstalledError`."""
    try:
        return importlib.import_module("qpsolvers")
    except ImportError as exc:
        raise BackendNotInstalledError(
            f"QP backends need the optional package qpsolvers, which is not installed: {_PIP_HINT}"
        ) from exc


def backend_available(backend: str) -> bool:
    """Whether ``qpsolvers`` and its ``backend`` are importable (never raises).

    Args:
        backend: A ``qpsolvers`` solver name such as ``"daqp"``.

    Returns:
        True if ``QpsolversSolver(backend)`` can be created.
    """
    try:
        qpsolvers = _import_qpsolvers()
    except BackendNotInstalledError:
        return False
    return backend in qpsolvers.available_solvers


def _backend_class(backend: str) -> type[QpsolversSolver]:
    """The subclass of :class:`QpsolversSolver` whose ``name`` is ``"qpsolvers:<backend>"``."""
    cls = _CLASSES.get(backend)
    if cls is None:
        cls = type(
            f"QpsolversSolver_{backend}",
            (QpsolversSolver,),
            {"name": f"qpsolvers:{backend}", "__module__": __name__},
        )
        _CLASSES[backend] = cls
    return cls


class QpsolversSolver(Solver):
    """QP2 by ``qpsolvers.solve_problem(..., solver=backend)``; no warm start.

    ``QpsolversSolver("daqp")`` is an instance of a per-backend subclass whose :attr:`name` is
    ``"qpsolvers:daqp"``, the registry name.

    Attributes:
        backend: The ``qpsolvers`` solver name.
        strict: Raise :class:`~dmfftc.errors.InfeasibleError` when the backend finds no
            solution instead of returning ``clip(0, lower, upper)`` with ``converged = False``.

    After a call, :attr:`converged` is whether the backend reported a solution,
    :attr:`iterations` is 1 (one call of the backend; 0 if it failed) and :attr:`residual` is
    ``‖e(y)‖₂`` of Eq. (26) at the returned ``x`` (clipped into the box) and ``u``.
    """

    name: ClassVar[str] = "qpsolvers"

    def __new__(cls, backend: str | None = None, strict: bool = False) -> QpsolversSolver:
        # QpsolversSolver("daqp") is made an instance of the subclass named "qpsolvers:daqp";
        # without a backend (copy, pickle) the class is kept.
        return super().__new__(cls if backend is None else _backend_class(backend))

    def __init__(self, backend: str, strict: bool = False) -> None:
        """Create the solver.

        Args:
            backend: A ``qpsolvers`` solver name (``"daqp"``, ``"quadprog"``, ``"proxqp"``,
                ``"osqp"``, ...).
            strict: Raise :class:`~dmfftc.errors.InfeasibleError` when no solution is found.

        Raises:
            BackendNotInstalledError: If ``qpsolvers`` or the backend is not installed.
        """
        super().__init__()
        qpsolvers = _import_qpsolvers()
        if backend not in qpsolvers.available_solvers:
            raise BackendNotInstalledError(
                f"solver 'qpsolvers:{backend}' needs the QP backend {backend!r}, which is not "
                f"installed: {_PIP_HINT}"
            )
        self.backend = backend
        self.strict = bool(strict)
        self._options = dict(_BACKEND_OPTIONS.get(backend, {}))

    def solve(self, C: ArrayLike, d: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> FloatArray:
        """Solve QP2 with the backend and return ``x``.

        Args:
            C: Constraint matrix ``[J; A]``, shape ``(p, n)``.
            d: Right-hand side, shape ``(p,)``.
            lower: Lower bounds of ``x``, shape ``(n,)``.
            upper: Upper bounds of ``x``, shape ``(n,)``.

        Returns:
            ``x`` clipped into the box (a new, finite array; ``clip(0)`` if the backend
            failed).

        Raises:
            ValueError: If the problem is malformed (see :func:`~dmfftc.solver.base.as_problem`).
            InfeasibleError: If ``strict`` and the backend found no solution.
        """
        C, d, lower, upper = as_problem(C, d, lower, upper)
        p, n = C.shape
        qps = _import_qpsolvers()  # already imported by __init__: a sys.modules look-up
        problem = qps.Problem(
            np.eye(n),
            np.zeros(n),
            A=C if p else None,
            b=d if p else None,
            lb=lower,
            ub=upper,
        )
        try:
            sol = qps.solve_problem(problem, solver=self.backend, **self._options)
        except Exception:  # a backend may raise on infeasible or degenerate problems
            sol = None
        x = None if sol is None or not sol.found or sol.x is None else np.asarray(sol.x, float)
        if x is None or x.shape != (n,) or not np.all(np.isfinite(x)):
            x = np.clip(np.zeros(n), lower, upper)
            self._u = np.zeros(p)
            self._iterations = 0
            self._converged = False
            self._residual = float(kkt_residual_kernel(C, d, lower, upper, x, self._u))
            if self.strict:
                raise InfeasibleError(
                    f"QP has no solution (backend {self.backend!r} found none): the task cannot "
                    "be met within the joint-velocity bounds with the locked joints; relax the "
                    "task or the bounds"
                )
            return x
        x = np.clip(x, lower, upper)
        u = self._multipliers(sol, C, lower, upper, x)
        self._u = u
        self._iterations = 1
        self._converged = True
        res = float(kkt_residual_kernel(C, d, lower, upper, x, u))
        self._residual = res if math.isfinite(res) else math.inf
        return x

    @staticmethod
    def _multipliers(
        sol: Any, C: FloatArray, lower: FloatArray, upper: FloatArray, x: FloatArray
    ) -> FloatArray:
        """``u`` of Eq. (21): ``−y`` of the backend, else least squares on the free set."""
        p = C.shape[0]
        y = getattr(sol, "y", None)
        if y is not None:
            u = -np.asarray(y, dtype=float).reshape(-1)
            if u.shape == (p,) and np.all(np.isfinite(u)):
                return u
        if p == 0:
            return np.zeros(0)
        scale = np.maximum(1.0, np.abs(x))
        free = (x > lower + 1e-9 * scale) & (x < upper - 1e-9 * scale)
        if not np.any(free):
            return np.zeros(p)
        u, *_ = np.linalg.lstsq(C[:, free].T, x[free], rcond=None)
        return np.asarray(u, dtype=float)

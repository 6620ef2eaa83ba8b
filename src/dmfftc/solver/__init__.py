"""Solvers of the velocity-level QP2 of the paper, Eqs. (18)-(20), and their registry.

QP2 is ``minimize ½ xᵀx`` subject to ``C x = d`` and ``lower ≤ x ≤ upper`` with
``C = [J; A]``. Every solver is a :class:`~dmfftc.solver.base.Solver` made by name, like
``qpsolvers.solve_qp(..., solver=name)``::

    from dmfftc.solver import available_solvers, make_solver

    solver = make_solver("lvi", iterations=50)     # the paper's projection solver, Eq. (28)
    x = solver.solve(C, d, lower, upper)
    solver.residual, solver.iterations, solver.converged

Registered names:

* ``"lvi"``: :class:`~dmfftc.solver.lvi.LVISolver`, Eqs. (26)-(29), a fixed number of
  iterations per call (options ``iterations``, ``tol``, ``warm_start``);
* ``"exact"``: :class:`~dmfftc.solver.exact.ExactSolver`, semismooth Newton on the dual
  (options ``tol``, ``max_iterations``, ``strict``);
* ``"qpsolvers:daqp"``, ``"qpsolvers:osqp"``, ``"qpsolvers:proxqp"``, ``"qpsolvers:quadprog"``:
  :class:`~dmfftc.solver.qpsolvers_backend.QpsolversSolver` (option ``strict``); they need the
  optional extra ``pip install 'dmfftc[qp]'`` and raise
  :class:`~dmfftc.errors.BackendNotInstalledError` without it.

Extension point: :func:`register_solver` adds a name with a factory (any callable taking the
solver's keyword options, typically the class) and, for a backend that needs an optional
dependency, an ``available`` probe used by :func:`available_solvers`; the factory itself
raises :class:`~dmfftc.errors.BackendNotInstalledError` when the dependency is missing.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any

from dmfftc.errors import ConfigError, UnknownNameError
from dmfftc.solver.base import Solver, kkt_residual
from dmfftc.solver.exact import ExactSolver
from dmfftc.solver.lvi import LVISolver
from dmfftc.solver.qpsolvers_backend import QPSOLVERS_BACKENDS, QpsolversSolver, backend_available

__all__ = [
    "SOLVERS",
    "ExactSolver",
    "LVISolver",
    "QpsolversSolver",
    "Solver",
    "available_solvers",
    "kkt_residual",
    "make_solver",
    "register_solver",
    "solver_options",
]

SolverFactory = Callable[..., Solver]

#: Registered solver names → factories (called with the keyword options of :func:`make_solver`).
SOLVERS: dict[str, SolverFactory] = {}

#: Availability probes of the registered names that need an optional dependency.
_AVAILABLE: dict[str, Callable[[], bool]] = {}


def register_solver(
    name: str, factory: SolverFactory, *, available: Callable[[], bool] | None = None
) -> None:
    """Register a solver under ``name`` (replacing an existing entry).

    Args:
        name: Registry name, e.g. ``"qpsolvers:daqp"``.
        factory: Callable taking the solver's options as keywords and returning a
            :class:`Solver`; its signature defines the allowed options.
        available: For a backend with an optional dependency: returns whether it is installed
            (never raising). ``None``: always available.
    """
    SOLVERS[name] = factory
    if available is None:
        _AVAILABLE.pop(name, None)
    else:
        _AVAILABLE[name] = available


def solver_options(name: str) -> list[str]:
    """The keyword options accepted by solver ``name``.

    Args:
        name: A registered solver name.

    Returns:
        The option names, in the factory's order.

    Raises:
        UnknownNameError: If ``name`` is not registered.
    """
    factory = _factory(name)
    params = inspect.signature(factory).parameters.values()
    return [
        p.name
        for p in params
        if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    ]


def available_solvers() -> list[str]:
    """Names of the registered solvers that can be made here, sorted.

    Returns:
        The names whose optional dependencies (if any) are installed.
    """
    return sorted(name for name in SOLVERS if name not in _AVAILABLE or _AVAILABLE[name]())


def make_solver(name: str, **options: Any) -> Solver:
    """Create the solver registered as ``name``.

    Args:
        name: A registered name (see :data:`SOLVERS`), e.g. ``"lvi"`` or ``"exact"``.
        **options: The solver's keyword options (see :func:`solver_options`).

    Returns:
        A new solver.

    Raises:
        UnknownNameError: If ``name`` is not registered (the message lists the valid names).
        ConfigError: If an option is not accepted by the solver or has an invalid value.
        BackendNotInstalledError: If the solver needs an optional dependency that is missing.
    """
    factory = _factory(name)
    allowed = solver_options(name)
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ConfigError(
            f"solver {name!r} has no option {', '.join(map(repr, unknown))}; "
            f"allowed: {', '.join(allowed) if allowed else '(none)'}"
        )
    return factory(**options)


def _factory(name: str) -> SolverFactory:
    """The factory of ``name`` or :class:`UnknownNameError` listing the valid names."""
    try:
        return SOLVERS[name]
    except (KeyError, TypeError):
        raise UnknownNameError(
            f"solver {name!r} is unknown; valid: {', '.join(sorted(SOLVERS))}"
        ) from None


def _qpsolvers_factory(backend: str) -> SolverFactory:
    """Factory of ``"qpsolvers:<backend>"`` (options: ``strict``)."""

    def factory(*, strict: bool = False) -> Solver:
        return QpsolversSolver(backend, strict=strict)

    factory.__name__ = f"qpsolvers_{backend}"
    return factory


register_solver("exact", ExactSolver)
register_solver("lvi", LVISolver)
for _backend in QPSOLVERS_BACKENDS:
    register_solver(
        f"qpsolvers:{_backend}",
        _qpsolvers_factory(_backend),
        available=functools.partial(backend_available, _backend),
    )
del _backend

"""Objectives of QP2 beyond the paper's min-norm, solved by the unchanged QP kernels.

QP2 (Eqs. (12)–(20)) minimises ``½‖θ̇‖²``. An :class:`Objective` replaces that by

.. math::

    \\min_{\\dot\\theta} \\tfrac12 \\|S^{-1}(\\dot\\theta - p)\\|^2
    \\quad\\text{s.t.}\\quad C\\dot\\theta = d,\\ \\xi^- \\le \\dot\\theta \\le \\xi^+

with a preferred velocity ``p`` [rad/s] and a positive diagonal scale ``S`` [rad/s]
(both chosen by the objective at each instant, from measured joint angles only: no
model). Substituting ``θ̇ = p + S y`` gives the paper's QP in ``y``:
``min ½‖y‖²`` s.t. ``(C S) y = d − C p``, ``(ξ⁻ − p)/S ≤ y ≤ (ξ⁺ − p)/S``, which every
solver of :mod:`dmfftc.solver` (and the numba kernels) already solves.
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import numpy as np

from dmfftc.errors import ConfigError

__all__ = ["OBJECTIVES", "Objective", "make_objective", "register", "solve_with_objective"]

#: Objective name -> class (see :func:`register`).
OBJECTIVES: dict[str, type[Objective]] = {}


class Objective(abc.ABC):
    """Chooses ``p`` and ``S`` of ``min ½‖S⁻¹(θ̇ − p)‖²`` at each control instant.

    Args:
        lower, upper: joint-angle limits θ± [rad] (±inf for none).
        velocity_limit: joint-speed limits θ̇⁺ [rad/s] (inf for none).
        dt: sampling gap φ [s].
    """

    name: ClassVar[str] = ""

    def __init__(
        self, lower: np.ndarray, upper: np.ndarray, velocity_limit: np.ndarray, dt: float
    ) -> None:
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.vmax = np.asarray(velocity_limit, dtype=float)
        self.dt = float(dt)
        self.k = 0  # control instants served so far (t = k φ)

    @abc.abstractmethod
    def preference(
        self, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``(p, S)`` at joint angles ``theta`` [rad] with bounds ``ξ±`` [rad/s] (None: 0, 1)."""

    def solved(self, command: np.ndarray) -> None:  # noqa: B027 (optional hook)
        """Called with the command [rad/s] the QP returned (default: nothing)."""


def register(cls: type[Objective]) -> type[Objective]:
    """Class decorator: make ``cls`` selectable by ``cls.name``."""
    OBJECTIVES[cls.name] = cls
    return cls


def make_objective(name: str, **kwargs: Any) -> Objective | None:
    """The objective called ``name`` (``None`` for the paper's ``min-norm``).

    Raises:
        ConfigError: unknown name (the message lists the valid ones).
    """
    if name == "min-norm":
        return None
    if name not in OBJECTIVES:
        valid = ", ".join(["min-norm", *sorted(OBJECTIVES)])
        raise ConfigError(f"controller.objective: '{name}' is unknown; valid: {valid}")
    return OBJECTIVES[name](**kwargs)


def solve_with_objective(controller: Any, theta: np.ndarray) -> np.ndarray:
    """QP2 of ``controller`` (as assembled in ``_C``, ``_d``, ``_lo``, ``_hi``) under its objective.

    The substitution ``θ̇ = p + S y`` of the module docstring; ``p`` is clipped into
    ``[ξ⁻, ξ⁺]`` and zero on locked joints, so that ``y = 0`` is within the bounds. The
    substitution is :func:`~dmfftc.objective.kernels.objective_problem` and
    :func:`~dmfftc.objective.kernels.objective_command`, the kernels the fast engine runs.
    """
    from dmfftc.objective.kernels import objective_command, objective_problem

    obj: Objective = controller.objective
    C, d, lo, hi = controller._C, controller._d, controller._lo, controller._hi
    p, s = obj.preference(theta, lo, hi)
    obj.k += 1
    n = theta.shape[0]
    p = np.zeros(n) if p is None else np.array(p, dtype=float)  # a copy: clipped in place
    s = np.ones(n) if s is None else np.ascontiguousarray(s, dtype=float)
    q = d.shape[0]
    shapes = (p.shape, s.shape, lo.shape, hi.shape)
    if C.shape != (q, n) or any(shape != (n,) for shape in shapes):
        raise ConfigError(
            f"objective {type(obj).__name__}: preference() must return p and S of shape ({n},) "
            f"for a QP of C ({q}, {n}) and bounds ({n},); got p {p.shape}, S {s.shape}, C "
            f"{C.shape}, bounds {lo.shape} and {hi.shape}"
        )
    locked = np.zeros(n, dtype=bool)
    locked[controller._locked_idx] = True
    Cs, ds = np.empty_like(C), np.empty_like(d)
    los, his = np.empty(n), np.empty(n)
    objective_problem(C, d, lo, hi, p, s, locked, Cs, ds, los, his)
    y = controller.solver.solve(Cs, ds, los, his)
    x = np.empty(n)
    objective_command(p, s, np.asarray(y, dtype=float), x)
    obj.solved(x)
    return x

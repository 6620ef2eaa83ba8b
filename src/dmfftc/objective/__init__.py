"""QP2 objectives selectable by name (``controller.objective``); ``min-norm`` is the paper's."""

from dmfftc.objective import builtin as _builtin  # noqa: F401 (registers the built-ins)
from dmfftc.objective.base import (
    OBJECTIVES,
    Objective,
    make_objective,
    register,
    solve_with_objective,
)

__all__ = [
    "OBJECTIVES",
    "Objective",
    "make_objective",
    "objective_names",
    "register",
    "solve_with_objective",
]


def objective_names() -> list[str]:
    """Every valid ``controller.objective`` (``min-norm`` first)."""
    return ["min-norm", *sorted(OBJECTIVES)]

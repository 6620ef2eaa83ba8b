"""Which scenarios the fast engine (:mod:`dmfftc.engine`) runs, and why not the others.

:func:`unsupported_reason` names the first component of a scenario that the compiled loop
does not mirror (a one-line message that ends by pointing to the readable loop); the
readable loop (:func:`dmfftc.simulation.simulate`) runs every scenario, and
:func:`dmfftc.engine.run` with ``engine = "auto"`` chooses between the two by it.
"""

from __future__ import annotations

from dmfftc.estimator import resolve_estimator
from dmfftc.objective import OBJECTIVES, Objective
from dmfftc.objective.builtin import CompiledObjective
from dmfftc.plant.kinematic import INTEGRATORS
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.solver import SOLVERS
from dmfftc.solver.exact import ExactSolver
from dmfftc.solver.lvi import LVISolver

__all__ = ["supports", "unsupported_reason"]

#: Solver names the engine mirrors, with the class each must be registered as.
_SOLVERS = {"exact": ExactSolver, "lvi": LVISolver}
#: Estimator names the engine mirrors (``ZeroingEstimator``, ``BroydenEstimator``,
#: ``RLSEstimator``, ``KalmanEstimator`` and ``FusedEstimator``: :mod:`dmfftc.engine_estimator`).
_ESTIMATORS = ("ds1", "ds2", "broyden", "rls", "kalman", "fused")
#: Those the engine runs behind the prefilter ``estimator.filter_tau`` (all but ``fused``).
_PREFILTERED = tuple(k for k in _ESTIMATORS if k != "fused")


def unsupported_reason(config: ScenarioConfig) -> str | None:
    """Why :func:`dmfftc.engine.simulate_fast` cannot run ``config``, or ``None`` if it can.

    Args:
        config: A scenario.

    Returns:
        A one-line message naming the unsupported component, or ``None``.
    """
    solver = config.controller.solver
    kind = resolve_estimator(config.estimator.kind, config.sensors)
    hint = "; run this scenario with dmfftc.simulate"
    objective = config.controller.objective
    if objective != "min-norm" and not issubclass(
        OBJECTIVES.get(objective, Objective), CompiledObjective
    ):
        return f"the fast engine runs the built-in objectives only, not {objective!r}{hint}"
    if config.plant.kind != "kinematic":
        return f"the fast engine runs the kinematic plant only, not {config.plant.kind!r}{hint}"
    # the baselines use their model's Jacobian, not the [estimator] (model-based and the
    # pseudoinverse), and the pseudoinverse solves no QP: settings they ignore refuse nothing
    own_estimator = config.controller.kind == "model-free"
    if config.controller.kind != "pseudoinverse" and SOLVERS.get(solver) is not _SOLVERS.get(
        solver, False
    ):
        return f"the fast engine supports the solvers {', '.join(_SOLVERS)}, not {solver!r}{hint}"
    if own_estimator and config.estimator.filter_tau > 0 and kind not in _PREFILTERED:
        names = ", ".join(_PREFILTERED)
        return f"the fast engine runs a prefilter (filter_tau > 0) before {names} only{hint}"
    if own_estimator and kind not in _ESTIMATORS:
        names = ", ".join(_ESTIMATORS)
        return f"the fast engine supports the estimators {names}, not {kind!r}{hint}"
    if config.integrator not in INTEGRATORS:
        names = ", ".join(INTEGRATORS)
        return f"the fast engine supports the integrators {names}, not {config.integrator!r}"
    return None


def supports(config: ScenarioConfig) -> bool:
    """Whether :func:`dmfftc.engine.simulate_fast` can run ``config``: no unsupported_reason."""
    return unsupported_reason(config) is None

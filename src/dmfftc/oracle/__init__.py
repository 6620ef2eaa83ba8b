"""Feasibility oracle: could any controller with the true model have tracked this episode?

See docs/oracle.md for the method and its limits. :func:`feasibility` returns a
:class:`Verdict`: ``feasible`` is ``True`` only with a witness (a joint trajectory
integrated at the controller's rate, within every limit, whose true tracking RMSE is
at most the success threshold), ``False`` only with a certificate (too few free
joints for the task), otherwise ``None`` (unknown: the optimiser found no witness).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from dmfftc.oracle.problem import TrackingProblem, tracking_problem
from dmfftc.oracle.scp import knot_problem, optimise
from dmfftc.oracle.witness import check_witness
from dmfftc.scenario.config import ScenarioConfig

__all__ = [
    "TrackingProblem",
    "Verdict",
    "check_witness",
    "feasibility",
    "tracking_problem",
    "within_limits",
]


@dataclass(frozen=True)
class Verdict:
    """The oracle's answer for one episode.

    Attributes:
        feasible: True (witness found), False (certified impossible), None (unknown).
        rmse_mm: RMSE of the best trajectory checked at the controller's rate [mm]
            (an upper bound on the best achievable RMSE); nan if none was checked.
        reason: one line: which witness, or why infeasible / unknown.
        witness: the best trajectory (N+1, n) [rad] on the controller's grid, or None.
        tried: RMSE [mm] at the controller's rate of every candidate, by name.
    """

    feasible: bool | None
    rmse_mm: float
    reason: str
    witness: np.ndarray | None = None
    tried: dict[str, float] = field(default_factory=dict)


def within_limits(p: TrackingProblem, theta: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether a trajectory on the controller's grid keeps every limit of the episode.

    Speeds ``|θ_{k+1} − θ_k|/φ`` within the bound of ``[t_k, t_{k+1})`` (0 when locked)
    and angles within ``θ±``, or moving only back towards the range, with a relative
    tolerance ``tol``.
    """
    if not np.all(np.isfinite(theta)):
        return False
    rate = np.diff(theta, axis=0) / p.config.dt
    bound = p.speed[:-1]
    if np.any(np.abs(rate) > bound * (1 + tol) + tol):
        return False
    lo, hi = p.lower, p.upper
    outside_hi = theta[1:] > hi + tol
    outside_lo = theta[1:] < lo - tol
    worse_hi = outside_hi & (rate > 0)
    worse_lo = outside_lo & (rate < 0)
    return not (worse_hi.any() or worse_lo.any())


def feasibility(
    config: ScenarioConfig,
    threshold_mm: float,
    initial: Sequence[tuple[str, np.ndarray]] = (),
    h: float = 0.2,
    starts: int = 2,
    check_within: float = float("inf"),
) -> Verdict:
    """Decide whether ``config``'s path can be tracked within ``threshold_mm`` RMSE.

    Args:
        config: the episode (its robot's DH table is the true model).
        threshold_mm: the success threshold [mm].
        initial: named joint trajectories on the controller's grid (N+1, n) [rad], e.g.
            the true-model and the model-free controllers' own runs: each is a witness
            if its RMSE is within the threshold, and an initialisation of the optimiser.
        h: knot gap of the trajectory optimisation [s].
        starts: optimiser starts: 2 (from the first given run and from holding still)
            or 1 (the first given run, or holding still when none is given).
        check_within: check the optimised trajectory at the controller's rate only when
            its knot RMSE is at most this multiple of ``threshold_mm`` (a check costs a
            whole run; a trajectory that misses the path at its own knots by far more
            than the threshold is not a witness candidate). Skipping a check can only
            leave an episode ``unknown``, never make one ``yes``.
    """
    p = tracking_problem(config)
    n_free = (~p.locked).sum(axis=1).min()
    if n_free < p.r_d.shape[1]:
        return Verdict(False, float("nan"), f"only {n_free} free joint(s) for a 3-D task")
    tried: dict[str, float] = {}
    best: tuple[float, np.ndarray | None, str] = (float("inf"), None, "")
    inits: list[tuple[str, np.ndarray]] = []
    for name, theta in initial:
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (len(p.times), p.robot.n) or not within_limits(p, theta):
            continue
        rmse = float(np.sqrt(np.mean(p.error_mm(theta) ** 2)))
        tried[name] = rmse
        if rmse < best[0]:
            best = (rmse, theta, name)
        if rmse <= threshold_mm:
            return Verdict(True, rmse, f"witness: the {name} run", theta, tried)
        inits.append((name, theta))
    kp = knot_problem(p, h)
    hold = np.repeat(p.theta_start[None, :], len(kp.tau), axis=0)
    # the optimiser starts from the first given run (the true-model controller's) and from
    # holding still; more starts found no more witnesses in trials and cost their time
    begin = [(f"scp from {name}", th[kp.index]) for name, th in inits[:1]]
    begin.append(("scp from hold", hold))
    begin = begin[: max(1, starts)]
    results = [(name, optimise(p, kp, init, iterations=30)) for name, init in begin]
    results.sort(key=lambda r: r[1].knot_rmse_mm)
    for name, res in results[:1]:  # check the best optimised trajectory
        if res.knot_rmse_mm > check_within * threshold_mm:
            break
        rmse, theta = check_witness(p, res.tau, res.theta)
        if not within_limits(p, theta):
            continue
        tried[name] = rmse
        if rmse < best[0]:
            best = (rmse, theta, name)
        if rmse <= threshold_mm:
            return Verdict(True, rmse, f"witness: {name}", theta, tried)
    knot = results[0][1].knot_rmse_mm
    return Verdict(
        None,
        best[0],
        f"unknown: no witness (best {best[2]}, {best[0]:.3g} mm; best knot RMSE {knot:.3g} mm)",
        best[1],
        tried,
    )

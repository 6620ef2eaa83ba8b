"""Resource limits checked before a run: the memory of its time series and its work.

A run keeps its time series in memory (θ, r_e, the Jacobian estimate, the command,
...: :func:`estimate` counts them), and its work grows with the control steps, the
``lvi`` iterations per step, the MuJoCo substeps and the motor-babbling probes.
:func:`check_resources` refuses up front what exceeds the limits, saying the limit
and how to raise it (environment variables ``DMFFTC_MAX_MEMORY`` [bytes] and
``DMFFTC_MAX_WORK`` [inner steps]).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

from dmfftc.errors import ConfigError

if TYPE_CHECKING:
    from dmfftc.scenario.config import ScenarioConfig

__all__ = ["DEFAULT_MAX_MEMORY", "DEFAULT_MAX_WORK", "Estimate", "check_resources", "estimate"]

#: Default limit of the time series' memory [bytes] (4 GiB).
DEFAULT_MAX_MEMORY = 4 * 2**30
#: Default limit of the work [inner steps: solver iterations, physics substeps, probes].
DEFAULT_MAX_WORK = 2 * 10**9


@dataclass(frozen=True)
class Estimate:
    """What a run needs.

    Attributes:
        steps: control steps.
        memory: bytes of the recorded time series.
        work: inner steps (solver iterations + physics substeps + babbling probe steps).
    """

    steps: float
    memory: float
    work: float


def estimate(cfg: ScenarioConfig) -> Estimate:
    """The steps, series memory [bytes] and work [inner steps] of a run of ``cfg``."""
    from dmfftc.task import task_dim

    n, m = cfg.robot.n, task_dim(cfg.task)
    steps = cfg.duration / cfg.dt
    # θ, command, r_e, r_d, ṙ_d, the Jacobian estimate, the residual and a time stamp,
    # float64, and a copy when the result is assembled; under health.on_loss = "stop" the
    # fast engine keeps a copy of the run's start too, and a lost run runs twice
    stop = cfg.health.on_loss == "stop"
    per_step = 8.0 * (2 * n + 3 * m + m * n + 2) * (3 if stop else 2)
    iterations = cfg.controller.iterations if cfg.controller.solver == "lvi" else 1
    substeps = max(cfg.dt / cfg.plant.timestep, 1.0) if cfg.plant.kind == "mujoco" else 1.0
    vmax = min(cfg.robot.velocity_limit)
    probe = cfg.estimator.babble_step / (vmax * cfg.dt) if math.isfinite(vmax) else 1.0
    babble = n * (2 if cfg.estimator.babble_scheme == "central" else 1) * max(probe, 1.0)
    work = steps * (iterations + substeps) * (2 if stop else 1) + babble * substeps
    return Estimate(steps=steps, memory=(steps + 1) * per_step, work=work)


def _limit(name: str, default: float) -> float:
    text = os.environ.get(name)
    if not text:
        return default
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"{name} must be a number, got {text!r}") from None
    if not value > 0:
        raise ConfigError(f"{name} must be > 0, got {text!r}")
    return value


def _size(n: float) -> str:
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n / 1024:.3g} KiB"


def check_resources(cfg: ScenarioConfig) -> Estimate:
    """Refuse a run whose series do not fit the memory limit or whose work exceeds its limit.

    Raises:
        ConfigError: one line with the estimate, the limit and how to raise it.
    """
    est = estimate(cfg)
    max_mem = _limit("DMFFTC_MAX_MEMORY", DEFAULT_MAX_MEMORY)
    if est.memory > max_mem:
        raise ConfigError(
            f"duration / dt = {est.steps:.3g} control steps need about {_size(est.memory)} "
            f"for the time series; the limit is {_size(max_mem)}: shorten duration, raise dt, "
            f"or raise the limit with DMFFTC_MAX_MEMORY=<bytes>"
        )
    max_work = _limit("DMFFTC_MAX_WORK", DEFAULT_MAX_WORK)
    if est.work > max_work:
        raise ConfigError(
            f"the run needs about {est.work:.3g} inner steps ({est.steps:.3g} control steps "
            f"x solver iterations, physics substeps and babbling probes); the limit is "
            f"{max_work:.3g}: shorten duration, lower controller.iterations or "
            f"estimator.babble_step, or raise the limit with DMFFTC_MAX_WORK=<steps>"
        )
    return est

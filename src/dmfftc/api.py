"""The public entry point: :func:`simulate` runs a scenario on the fastest loop that can.

``dmfftc.simulate(config)`` and ``dmfftc run`` take the same path
(:func:`dmfftc.engine.run` with ``engine="auto"``): the fused numba engine when it
supports the scenario (:func:`dmfftc.engine.unsupported_reason`), else the readable
loop :func:`dmfftc.simulation.simulate`. Both give the same result (to 1e-9, tested in
``tests/test_engine.py``); only the wall time differs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from dmfftc.errors import ConfigError

if TYPE_CHECKING:
    from dmfftc.plant.base import Plant
    from dmfftc.result import Result
    from dmfftc.scenario.config import ScenarioConfig

__all__ = ["simulate"]


def simulate(config: ScenarioConfig, plant: Plant | None = None, *, engine: str = "auto") -> Result:
    """Run ``config`` to the end and return its :class:`~dmfftc.result.Result`.

    Args:
        config: the scenario.
        plant: a robot to drive instead of the scenario's own (``make_plant(config)``);
            only the readable loop drives an external plant, so it is chosen then.
        engine: ``auto`` (default: the fast engine when it supports the scenario, else
            the readable loop, as ``dmfftc run`` does), ``fast`` (ConfigError naming the
            reason if it cannot run the scenario) or ``readable``.

    Raises:
        ConfigError: unknown ``engine``, or ``fast`` for a scenario (or an external
            plant) the fast engine cannot run.
        InfeasibleError: the faults leave a task the free joints cannot serve.
    """
    from dmfftc.engine import ENGINES, run
    from dmfftc.simulation import simulate as simulate_readable

    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if plant is not None:
        if engine == "fast":
            raise ConfigError(
                "engine 'fast' drives its own kinematic plant; pass plant=None or "
                "engine='auto' to drive the given plant with the readable loop"
            )
        return simulate_readable(config, plant)
    return run(config, engine)

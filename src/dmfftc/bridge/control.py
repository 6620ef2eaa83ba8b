"""The bridge's controller side: a thin adapter onto the streaming runtime.

The node needs ``start(measurement)``, ``step(measurement, target) -> command``,
``state``, ``health`` (``status``, ``reason``) and ``events`` only. The public runtime
``dmfftc.Controller`` provides them; until it lands the interim stand-in
(:mod:`dmfftc.bridge.interim`) does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dmfftc.scenario.config import ScenarioConfig

__all__ = ["make_controller", "make_target"]


def make_controller(scenario: ScenarioConfig) -> Any:
    """The controller for ``scenario``'s limits and controller/estimator/observer settings."""
    from dmfftc.bridge.interim import InterimController

    warm_up(scenario)
    return InterimController(scenario)


def warm_up(scenario: ScenarioConfig, steps: int = 5) -> None:
    """Run a throwaway controller offline on the scenario's DH robot (kinematic plant).

    Compiles (or loads from numba's cache) the solver kernels before the first real
    measurement arrives: a first call that takes a second would otherwise leave the
    robot without commands mid-babbling.
    """
    from dmfftc.bridge.interim import InterimController
    from dmfftc.plant.kinematic import KinematicPlant

    plant = KinematicPlant(scenario.robot, scenario.integrator, task=scenario.task)
    meas = plant.reset(np.array(scenario.theta0))
    ctrl = InterimController(scenario)
    ctrl.start(meas)
    budget = 10 * scenario.robot.n * 10 + steps
    while budget > 0 and not (ctrl.state == "tracking" and steps <= 0):
        if ctrl.state == "tracking":
            steps -= 1
        cmd = ctrl.step(meas, make_target(meas.position, np.zeros_like(meas.position)))
        meas = plant.step(cmd, scenario.dt)
        budget -= 1


def make_target(position: np.ndarray, velocity: np.ndarray) -> Any:
    """A target: desired end-effector position [m] and velocity [m/s]."""
    from dmfftc.bridge.interim import Target

    return Target(np.asarray(position, dtype=float), np.asarray(velocity, dtype=float))

"""The bridge's controller side: a thin adapter onto the streaming runtime.

The node drives :class:`dmfftc.Controller` through ``start(measurement)``,
``step(measurement, target) -> command``, ``state``, ``health`` and ``events`` only: the
runtime owns every decision (babbling, the measurement gate, detection, QP2, the safety
clamp, health); the bridge only moves data between topics and it.
"""

from __future__ import annotations

import numpy as np

from dmfftc.runtime.config import JointLimits
from dmfftc.runtime.controller import Controller
from dmfftc.runtime.target import Target
from dmfftc.scenario.config import ScenarioConfig

__all__ = ["make_controller", "make_target", "warm_up"]


def make_controller(scenario: ScenarioConfig, limits: JointLimits | None = None) -> Controller:
    """The runtime for ``scenario``'s controller/estimator/observer settings.

    Args:
        scenario: the settings (and, without ``limits``, its robot's joint limits).
        limits: the arm's joints and limits (e.g. from its URDF, ``[model]``).
    """
    from dmfftc.simulation import build_runtime

    warm_up(scenario)
    return build_runtime(scenario, 3, limits)  # safety, health and sensors included


def make_target(position: np.ndarray, velocity: np.ndarray) -> Target:
    """A target: desired end-effector position [m] and velocity [m/s]."""
    return Target(np.asarray(position, dtype=float), np.asarray(velocity, dtype=float))


def warm_up(scenario: ScenarioConfig, steps: int = 5) -> None:
    """Run a throwaway runtime offline on the scenario's DH robot (kinematic plant).

    Compiles (or loads from numba's cache) the kernels before the first real measurement
    arrives: a first call that takes a second would leave the robot without commands
    mid-babbling.
    """
    from dmfftc.plant.kinematic import KinematicPlant
    from dmfftc.simulation import build_runtime

    plant = KinematicPlant(scenario.robot, scenario.integrator, task=scenario.task)
    meas = plant.reset(np.array(scenario.theta0))
    ctrl = build_runtime(scenario, 3)
    ctrl.start(meas)
    budget = 100 * scenario.robot.n + steps
    while budget > 0 and not (ctrl.state == "tracking" and steps <= 0):
        if ctrl.state == "tracking":
            steps -= 1
        cmd = ctrl.step(meas, make_target(meas.position, np.zeros_like(meas.position)))
        meas = plant.step(cmd, scenario.dt)
        budget -= 1
    if scenario.detect:  # the paths a detected lock takes (a new locked set, probes)
        n = scenario.robot.n
        plant.set_faults(np.arange(n) == 0, np.full(n, np.inf))
        goal = meas.position + np.array([0.01, 0.0, 0.0])
        for _ in range(int(1.0 / scenario.dt)):
            cmd = ctrl.step(meas, make_target(goal, np.zeros(3)))
            meas = plant.step(cmd, scenario.dt)
            if ctrl.events or ctrl.state != "tracking":
                break

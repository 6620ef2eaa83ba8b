"""dmfftc: discrete model-free fault-tolerant tracking control of redundant manipulators.

An implementation of the DMFFTC scheme (a velocity-level QP with fault
constraints ``A θ̇ = 0`` and joint limits, solved by a discrete projection
solver, on a Jacobian learned online from measured motion) with the paper's
simulations as named scenarios.

Quick start::

    import dmfftc
    result = dmfftc.simulate(dmfftc.get_scenario("paper-B"))  # the loop `dmfftc run` uses
    print(result.summary())
    result.plot("out/")  # the figures of `dmfftc run --out out/`

In one's own loop (docs/runtime.md)::

    ctrl = dmfftc.Controller(dmfftc.JointLimits(names, lower, upper, velocity), dt=1e-3)
    ctrl.start(measurement)                      # babbles first, then tracks
    cmd = ctrl.step(measurement, dmfftc.Target(r_d, rd_dot))
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from dmfftc.errors import (
    BackendNotInstalledError,
    ConfigError,
    DmfftcError,
    EstimatorDivergedError,
    InfeasibleError,
    MeasurementError,
    UnknownNameError,
)

if TYPE_CHECKING:  # the names below are imported on first use (module __getattr__)
    from dmfftc.api import simulate
    from dmfftc.faults import Fault, FaultSchedule
    from dmfftc.plant.base import Measurement, Plant
    from dmfftc.plant.kinematic import KinematicPlant
    from dmfftc.robot import DHRobot, jaco2, make_robot
    from dmfftc.runtime.config import HealthConfig, JointLimits, SafetyConfig
    from dmfftc.runtime.controller import Controller
    from dmfftc.runtime.health import Health
    from dmfftc.runtime.target import Target
    from dmfftc.scenario import (
        ControllerConfig,
        EstimatorConfig,
        ScenarioConfig,
        available_scenarios,
        get_scenario,
        load_scenario,
    )
    from dmfftc.scenario.parts import ObserverConfig
    from dmfftc.sensors import SensedPlant, SensorConfig

#: Where each lazily imported public name lives: ``import dmfftc`` stays light (no numba,
#: pydantic, scipy or matplotlib) and the first use of a name imports its module.
_LAZY = {
    "simulate": "dmfftc.api",
    "Fault": "dmfftc.faults",
    "FaultSchedule": "dmfftc.faults",
    "Measurement": "dmfftc.plant.base",
    "Plant": "dmfftc.plant.base",
    "KinematicPlant": "dmfftc.plant.kinematic",
    "DHRobot": "dmfftc.robot",
    "jaco2": "dmfftc.robot",
    "make_robot": "dmfftc.robot",
    "HealthConfig": "dmfftc.runtime.config",
    "JointLimits": "dmfftc.runtime.config",
    "SafetyConfig": "dmfftc.runtime.config",
    "Controller": "dmfftc.runtime.controller",
    "Health": "dmfftc.runtime.health",
    "Target": "dmfftc.runtime.target",
    "ControllerConfig": "dmfftc.scenario",
    "EstimatorConfig": "dmfftc.scenario",
    "ScenarioConfig": "dmfftc.scenario",
    "available_scenarios": "dmfftc.scenario",
    "get_scenario": "dmfftc.scenario",
    "load_scenario": "dmfftc.scenario",
    "ObserverConfig": "dmfftc.scenario.parts",
    "SensedPlant": "dmfftc.sensors",
    "SensorConfig": "dmfftc.sensors",
}


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (PEP 562) and keep the name here."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'dmfftc' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__version__ = "0.1.0"

__all__ = [
    "BackendNotInstalledError",
    "ConfigError",
    "Controller",
    "ControllerConfig",
    "DHRobot",
    "DmfftcError",
    "EstimatorConfig",
    "EstimatorDivergedError",
    "Fault",
    "FaultSchedule",
    "Health",
    "HealthConfig",
    "InfeasibleError",
    "JointLimits",
    "KinematicPlant",
    "Measurement",
    "MeasurementError",
    "ObserverConfig",
    "Plant",
    "SafetyConfig",
    "ScenarioConfig",
    "SensedPlant",
    "SensorConfig",
    "Target",
    "UnknownNameError",
    "__version__",
    "available_scenarios",
    "get_scenario",
    "jaco2",
    "load_scenario",
    "make_robot",
    "simulate",
]

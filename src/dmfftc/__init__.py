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

from dmfftc.api import simulate
from dmfftc.errors import (
    BackendNotInstalledError,
    ConfigError,
    DmfftcError,
    EstimatorDivergedError,
    InfeasibleError,
    MeasurementError,
    UnknownNameError,
)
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

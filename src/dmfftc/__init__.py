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
"""

from dmfftc.api import simulate
from dmfftc.errors import (
    BackendNotInstalledError,
    ConfigError,
    DmfftcError,
    InfeasibleError,
    MeasurementError,
    UnknownNameError,
)
from dmfftc.faults import Fault, FaultSchedule
from dmfftc.robot import DHRobot, jaco2, make_robot
from dmfftc.scenario import (
    ControllerConfig,
    EstimatorConfig,
    ScenarioConfig,
    available_scenarios,
    get_scenario,
    load_scenario,
)

__version__ = "0.1.0"

__all__ = [
    "BackendNotInstalledError",
    "ConfigError",
    "ControllerConfig",
    "DHRobot",
    "DmfftcError",
    "EstimatorConfig",
    "Fault",
    "FaultSchedule",
    "InfeasibleError",
    "MeasurementError",
    "ScenarioConfig",
    "UnknownNameError",
    "__version__",
    "available_scenarios",
    "get_scenario",
    "jaco2",
    "load_scenario",
    "make_robot",
    "simulate",
]

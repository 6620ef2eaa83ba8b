"""Plants: the robots the controller drives.

``KinematicPlant`` integrates the commands as the paper's simulations do;
``MujocoPlant`` (the ``mujoco`` extra, imported on first use) adds dynamics,
velocity servos and physical joint locks; ``dmfftc.sensors.SensedPlant`` wraps
any plant with encoder and camera models.
"""

from typing import Any

from dmfftc.plant.base import Measurement, Plant
from dmfftc.plant.kinematic import INTEGRATORS, KinematicPlant

__all__ = ["INTEGRATORS", "KinematicPlant", "Measurement", "MujocoPlant", "Plant"]


def __getattr__(name: str) -> Any:
    if name == "MujocoPlant":  # keeps `import dmfftc.plant` free of MuJoCo
        from dmfftc.plant.mujoco import MujocoPlant

        return MujocoPlant
    raise AttributeError(f"module 'dmfftc.plant' has no attribute {name!r}")

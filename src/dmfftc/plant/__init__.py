"""Plants: the robots the controller drives (simulated kinematics; later physics and hardware)."""

from dmfftc.plant.base import Measurement, Plant
from dmfftc.plant.kinematic import INTEGRATORS, KinematicPlant

__all__ = ["INTEGRATORS", "KinematicPlant", "Measurement", "Plant"]

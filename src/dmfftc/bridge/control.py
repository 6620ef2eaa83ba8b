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

    return InterimController(scenario)


def make_target(position: np.ndarray, velocity: np.ndarray) -> Any:
    """A target: desired end-effector position [m] and velocity [m/s]."""
    from dmfftc.bridge.interim import Target

    return Target(np.asarray(position, dtype=float), np.asarray(velocity, dtype=float))

"""What the runtime is asked to track at one control instant."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Target"]


@dataclass(frozen=True, slots=True)
class Target:
    """The desired task point now.

    Attributes:
        position: desired r_d (m,): the position [m] for the position task; for the pose
            task ``[p [m]; o]``, ``o`` the rotation vector of ``R_d R_0ᵀ`` [rad]
            (see :mod:`dmfftc.task`).
        velocity: desired ṙ_d (m,) [m/s] (and [rad/s] for the pose task's last three);
            ``None``: zero (a set point).
    """

    position: np.ndarray
    velocity: np.ndarray | None = None

    @staticmethod
    def hold(position: np.ndarray) -> Target:
        """A set point at ``position``."""
        return Target(np.asarray(position, dtype=float), None)

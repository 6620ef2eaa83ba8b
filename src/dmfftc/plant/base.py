"""The plant interface: what a robot (simulated or real) offers the controller.

A plant is given a joint-velocity command for one sampling gap and returns what
its sensors measure: joint angles and end-effector position. That is all the
model-free controller ever sees. Physical faults (a locked joint, a joint that
only reaches part of its commanded speed) are properties of the plant.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

__all__ = ["Measurement", "Plant"]


@dataclass(frozen=True, slots=True)
class Measurement:
    """One sensor reading.

    Attributes:
        theta: measured joint angles θ_r [rad], shape (n,).
        position: measured end-effector position r_e [m], shape (m,).
        t: time the joint angles were sampled [s] (``None``: the reader's clock, one
            sampling gap after the previous measurement).
        position_t: time the end-effector sample was taken [s]; earlier than ``t`` for a
            late camera, and unchanged while a slow camera holds its last sample
            (``None``: taken with the joint angles).
    """

    theta: np.ndarray
    position: np.ndarray
    t: float | None = None
    position_t: float | None = None


class Plant(abc.ABC):
    """A robot driven by joint-velocity commands over sampling gaps."""

    @property
    @abc.abstractmethod
    def n_joints(self) -> int:
        """Number of joints n."""

    @property
    @abc.abstractmethod
    def task_dim(self) -> int:
        """Dimension m of the measured task vector r_e."""

    @abc.abstractmethod
    def reset(self, theta0: np.ndarray) -> Measurement:
        """Put the robot at joint angles ``theta0`` [rad] (healthy) and measure."""

    @abc.abstractmethod
    def step(self, command: np.ndarray, dt: float) -> Measurement:
        """Apply joint-velocity ``command`` [rad/s] for ``dt`` [s] and measure."""

    @abc.abstractmethod
    def set_faults(
        self, locked: np.ndarray, speed_limit: np.ndarray, effectiveness: np.ndarray | None = None
    ) -> None:
        """Set the physical joint condition from now on.

        Args:
            locked: boolean mask (n,): the joint does not move whatever it is told.
            speed_limit: (n,) largest speed the joint can reach [rad/s] (``inf`` for none).
            effectiveness: (n,) fraction of the command the joint follows (1 = healthy).
        """

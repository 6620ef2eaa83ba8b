"""The estimator interface: learn the task Jacobian online from measured motion."""

from __future__ import annotations

import abc
from typing import ClassVar

import numpy as np

__all__ = ["Estimator"]


class Estimator(abc.ABC):
    """A model-free estimate of the Jacobian ``J`` (m×n) of ``r_e = f(θ)``.

    The estimator sees measured joint angles and end-effector positions only.
    It is reset with an initial guess ``J0`` (motor babbling, Sec. IV-B) and
    updated once per sampling gap.
    """

    name: ClassVar[str]

    @abc.abstractmethod
    def reset(self, J0: np.ndarray, theta0: np.ndarray, r0: np.ndarray) -> None:
        """Start from ``J0`` at the measured pose ``(theta0, r0)``."""

    @abc.abstractmethod
    def update(self, theta: np.ndarray, r_e: np.ndarray) -> np.ndarray:
        """Take one new measurement and return the current estimate (m×n, not a copy)."""

    @abc.abstractmethod
    def restart_differences(self, theta: np.ndarray, r_e: np.ndarray) -> None:
        """Forget the finite-difference history (after a missing or rejected sample)."""

    @property
    @abc.abstractmethod
    def J(self) -> np.ndarray:
        """The current estimate (m×n)."""

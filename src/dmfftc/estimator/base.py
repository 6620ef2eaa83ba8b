"""The estimator interface: learn the task Jacobian online from measured motion."""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING, ClassVar

import numpy as np

if TYPE_CHECKING:
    from dmfftc.plant.base import Measurement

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

    def observe(self, measurement: Measurement) -> np.ndarray:
        """Take one measurement with its time stamps and return the current estimate.

        The controller calls this once per sampling gap. The default ignores the stamps
        and calls :meth:`update`; an estimator that uses them (a late or slow camera, see
        :class:`~dmfftc.plant.base.Measurement`) overrides it.
        """
        return self.update(measurement.theta, measurement.position)

    def commanded(self, command: np.ndarray, dt: float) -> None:  # noqa: B027
        """Take the joint-velocity command [rad/s] sent for the coming gap ``dt`` [s].

        The runtime calls this after every command it sends; the default ignores it (an
        estimator that predicts the joints with it, ``fused``, overrides it).
        """

    @property
    def position(self) -> np.ndarray | None:
        """The estimator's own estimate of the end-effector position now [m], or ``None``.

        ``None`` (the default): the controller uses the measured ``r_e``. An estimator that
        fuses the end-effector samples with the encoders returns its fused estimate, which
        the controller then tracks instead of the raw sample.
        """
        return None

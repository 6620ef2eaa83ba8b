"""A Jacobian from a kinematic model: what a *model-based* controller uses.

Not model-free: it is the baseline the paper compares against (Sec. VI-D, its
reference [2]). The model may be biased (a miscalibrated DH table), which is
the point of the comparison.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from dmfftc.errors import ConfigError
from dmfftc.estimator.base import Estimator
from dmfftc.robot import DHRobot, dh_position, dh_position_jacobian

__all__ = ["ModelJacobian", "check_model_task"]


def check_model_task(kind: str, task_dim: int) -> None:
    """Refuse a controller that uses :class:`ModelJacobian` on a task other than the 3-D
    position task (its model Jacobian is 3×n).

    Raises:
        ConfigError: ``task_dim`` is not 3.
    """
    if task_dim != 3:
        raise ConfigError(
            f'controller.kind = "{kind}" supports task = "position" only '
            f"(its model's Jacobian is 3×n); the pose task needs the model-free controller"
        )


class ModelJacobian(Estimator):
    """``J = ∂f_model/∂θ`` at the measured joint angles (Eq. (2) of the model).

    Args:
        model: the kinematic model given to the controller.
    """

    name: ClassVar[str] = "model"

    def __init__(self, model: DHRobot) -> None:
        self.model = model
        self._dh = model.dh_arrays
        self._J = np.zeros((3, model.n))
        self._frames = np.empty((model.n + 1, 4, 4))

    def reset(self, J0: np.ndarray, theta0: np.ndarray, r0: np.ndarray) -> None:
        self.update(theta0, r0)

    def update(self, theta: np.ndarray, r_e: np.ndarray) -> np.ndarray:
        dh_position_jacobian(theta, *self._dh, self._frames, self._J)
        return self._J

    def restart_differences(self, theta: np.ndarray, r_e: np.ndarray) -> None:
        self.update(theta, r_e)

    def position_at(self, theta: np.ndarray) -> np.ndarray:
        """The model's end-effector position ``f_model(θ)`` [m] (open-loop feedback).

        (Named so as not to shadow :attr:`Estimator.position`, the fused estimate, which
        is ``None`` here: the model-based controller uses the measured ``r_e``.)
        """
        out = np.empty(3)
        dh_position(theta, *self._dh, out)
        return out

    @property
    def J(self) -> np.ndarray:
        return self._J

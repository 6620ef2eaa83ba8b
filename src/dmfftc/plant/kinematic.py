"""The kinematic plant of the paper's simulations (Sec. VI).

The joint angles are integrated from the commanded velocity, Eq. (41),

.. math:: \\theta_{k+1} = \\theta_k + \\phi\\, \\dot\\theta_k ,

or, as DS-II's Eq. (48) prints it, with the Taylor–Zhang formula
``θ_{k+1} = 3/2 θ_k − θ_{k−1} + 1/2 θ_{k−2} + φ θ̇_k`` (``integrator="taylor-zhang"``).
Eq. (41) is the default: it is what a velocity command held for one gap does.
The end-effector position is the forward kinematics ``f(θ)`` of a DH robot.
A locked joint keeps its angle exactly (bit for bit) under either integrator.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from dmfftc.errors import ConfigError, DmfftcError
from dmfftc.plant.base import Measurement, Plant
from dmfftc.robot import DHRobot, dh_frames, dh_position
from dmfftc.task import CHART_SINGULAR, pose_vector, task_dim

__all__ = ["INTEGRATORS", "KinematicPlant", "kinematic_step"]

INTEGRATORS = ("euler", "taylor-zhang")

FloatArray = npt.NDArray[np.float64]


@njit(cache=True)
def kinematic_step(
    theta: FloatArray,
    hist: FloatArray,
    command: FloatArray,
    gain: FloatArray,
    limit: FloatArray,
    locked: npt.NDArray[np.bool_],
    dt: float,
    taylor_zhang: bool,
    k: int,
) -> bool:
    """Advance ``theta`` in place by one gap; ``hist`` holds θ_{k−1}, θ_{k−2}.

    The actuator output is ``clip(gain · command, ±limit)``, zero for a locked joint,
    integrated by Eq. (41) (or Eq. (48) once three samples exist). A locked joint
    keeps its angle bit for bit. Returns False (and changes nothing) when the
    command is not finite.
    """
    n = theta.shape[0]
    for i in range(n):
        if not math.isfinite(command[i]):
            return False
    for i in range(n):
        v = min(max(command[i] * gain[i], -limit[i]), limit[i])
        old = theta[i]
        if locked[i]:
            new = old
        elif taylor_zhang and k >= 2:
            new = 1.5 * old - hist[0, i] + 0.5 * hist[1, i] + dt * v  # Eq. (48)
        else:
            new = old + dt * v  # Eq. (41), and Eq. (47) for the first steps
        hist[1, i] = hist[0, i]
        hist[0, i] = old
        theta[i] = new
    return True


class KinematicPlant(Plant):
    """A DH robot whose joints follow velocity commands exactly (up to faults).

    Args:
        robot: the robot (the plant's truth; the controller never sees it).
        integrator: ``"euler"`` (Eq. (41), default) or ``"taylor-zhang"`` (Eq. (48)).
    """

    def __init__(self, robot: DHRobot, integrator: str = "euler", task: str = "position") -> None:
        if integrator not in INTEGRATORS:
            raise ConfigError(
                f"plant.integrator must be one of {', '.join(INTEGRATORS)}, got '{integrator}'"
            )
        self.robot = robot
        self.integrator = integrator
        self.task = task
        self._m = task_dim(task)
        self._frames = np.empty((robot.n + 1, 4, 4))
        self._R0 = np.eye(3)
        self._rot = np.empty((3, 3))  # scratch: R R0ᵀ
        n = robot.n
        self._dh = robot.dh_arrays
        self._theta = np.zeros(n)
        self._hist = np.zeros((2, n))  # θ_{k-1}, θ_{k-2}
        self._k = 0
        self._locked = np.zeros(n, dtype=bool)
        self._limit = np.full(n, math.inf)
        self._gain = np.ones(n)

    @property
    def n_joints(self) -> int:
        return self.robot.n

    @property
    def task_dim(self) -> int:
        return self._m

    @property
    def theta(self) -> np.ndarray:
        """True joint angles [rad] (for tests and evaluation; a copy)."""
        return self._theta.copy()

    def _measure(self) -> Measurement:
        if self._m == 3:
            pos = np.empty(3)
            dh_position(self._theta, *self._dh, pos)
            return Measurement(self._theta.copy(), pos)
        dh_frames(self._theta, *self._dh, self._frames)  # pose task: [p; log(R R0ᵀ)]
        pos = np.empty(6)
        if not pose_vector(self._frames[-1], self._R0, self._rot, pos):
            raise ConfigError(CHART_SINGULAR)
        return Measurement(self._theta.copy(), pos)

    def reset(self, theta0: np.ndarray) -> Measurement:
        theta0 = np.asarray(theta0, dtype=float)
        if theta0.shape != (self.robot.n,) or not np.all(np.isfinite(theta0)):
            raise ConfigError(
                f"theta0 must be {self.robot.n} finite joint angles [rad], got {theta0.tolist()}"
            )
        self._theta = theta0.copy()
        self._hist[:] = theta0
        self._k = 0
        self._locked[:] = False
        self._limit[:] = math.inf
        self._gain[:] = 1.0
        if self._m == 6:
            dh_frames(self._theta, *self._dh, self._frames)
            self._R0 = self._frames[-1, :3, :3].copy()
        return self._measure()

    def set_faults(
        self, locked: np.ndarray, speed_limit: np.ndarray, effectiveness: np.ndarray | None = None
    ) -> None:
        self._locked[:] = locked
        self._limit[:] = speed_limit
        self._gain[:] = 1.0 if effectiveness is None else effectiveness

    def step(self, command: np.ndarray, dt: float) -> Measurement:
        u = np.asarray(command, dtype=float)
        ok = u.shape == (self.robot.n,) and kinematic_step(
            self._theta,
            self._hist,
            u,
            self._gain,
            self._limit,
            self._locked,
            dt,
            self.integrator == "taylor-zhang",
            self._k,
        )
        if not ok:
            raise DmfftcError(
                f"plant: joint-velocity command must be {self.robot.n} finite "
                f"numbers [rad/s], got {u.tolist()}"
            )
        self._k += 1
        return self._measure()

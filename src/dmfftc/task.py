"""Tasks: what the end-effector must do, and the task vector ``r_e`` the sensors give.

* ``position`` (the paper's, m = 3): ``r_e = p`` [m].
* ``pose`` (m = 6): ``r_e = [p; o]`` with ``o = log(R R₀ᵀ)`` [rad] the rotation
  vector of the end-effector orientation ``R`` relative to its orientation ``R₀`` at
  the start. ``f(θ) = [p; log(R(θ) R₀ᵀ)]`` is a smooth map of θ (for rotations below
  π from the start), so the model-free estimator learns its 6×n Jacobian like any
  other, the QP of Eqs. (12)–(20) is unchanged with m = 6, and the tracking error of
  Eq. (9) is taken in the same coordinates. The orientation error reported is the
  exact angle of ``R_d R_eᵀ`` [deg].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np
from numba import njit

from dmfftc.errors import ConfigError
from dmfftc.kernel_options import LEAF
from dmfftc.trajectory import Trajectory

__all__ = [
    "CHART_SINGULAR",
    "TASKS",
    "PoseTrajectory",
    "matrix_from_rotvec",
    "pose_vector",
    "rotation_angle",
    "rotvec_from_matrix",
    "rotvec_kernel",
    "task_dim",
]

TASKS = ("position", "pose")


def task_dim(task: str) -> int:
    """m of a task name."""
    if task not in TASKS:
        raise ConfigError(f"task must be one of {', '.join(TASKS)}, got {task!r}")
    return 3 if task == "position" else 6


#: What the pose task's plant raises when the orientation reaches the chart's singularity.
CHART_SINGULAR = (
    "pose task: the orientation has turned by π from the start; the "
    "rotation-vector chart is singular there"
)


# Hand-written on purpose (issue 12): the two kernels below run once per control step in the
# plant (``KinematicPlant`` and the fast engine's compiled loop), where neither scipy nor a
# Python function can be called (a scipy Rotation per call costs ~30x more: 3.5 µs vs 100 µs,
# loaded machine); batch metrics over a whole run use scipy.spatial.transform
# (Result.orientation_error_deg). test_task.py cross-checks them against scipy.
@njit(**LEAF)
def rotvec_kernel(R: np.ndarray, out: np.ndarray) -> bool:
    """``out`` (3,) = the rotation vector (axis × angle, angle in [0, π)) of ``R`` [rad].

    Returns False (``out`` then unset) within 1e-6 rad of angle π, where the chart is
    singular.
    """
    c = max(-1.0, min(1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    angle = math.acos(c)
    w0, w1, w2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    if angle < 1e-6:  # first order: R ≈ I + [o]×
        out[0], out[1], out[2] = 0.5 * w0, 0.5 * w1, 0.5 * w2
        return True
    if math.pi - angle < 1e-6:
        return False
    f = angle / (2.0 * math.sin(angle))
    out[0], out[1], out[2] = f * w0, f * w1, f * w2
    return True


@njit(**LEAF)
def pose_vector(T: np.ndarray, R0: np.ndarray, R: np.ndarray, out: np.ndarray) -> bool:
    """The pose task vector ``out`` (6,) = ``[p; log(R_T R₀ᵀ)]`` [m, rad] of the frame ``T``.

    Args:
        T: the end-effector frame (4×4): rotation ``R_T`` and position ``p`` [m].
        R0: the end-effector rotation at the start (3×3).
        R: scratch (3×3): ``R_T R₀ᵀ`` on return.
        out: output (6,).

    Returns:
        False at the chart's singularity (:func:`rotvec_kernel`).
    """
    for i in range(3):
        out[i] = T[i, 3]
        for j in range(3):
            R[i, j] = T[i, 0] * R0[j, 0] + T[i, 1] * R0[j, 1] + T[i, 2] * R0[j, 2]
    return rotvec_kernel(R, out[3:])


def rotvec_from_matrix(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis × angle, angle in [0, π)) of a rotation matrix [rad].

    Raises:
        ValueError: ``R`` is not a finite 3×3 array (the kernel has no bounds checks).
        ConfigError: the angle is within 1e-6 rad of π (:data:`CHART_SINGULAR`).
    """
    M = np.ascontiguousarray(R, dtype=float)
    if M.shape != (3, 3) or not np.isfinite(M).all():
        raise ValueError(f"R must be a finite 3×3 rotation matrix, got shape {np.shape(R)}")
    out = np.empty(3)
    if not rotvec_kernel(M, out):
        raise ConfigError(CHART_SINGULAR)
    return out


def matrix_from_rotvec(v: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: the rotation matrix of a rotation vector [rad]."""
    angle = float(np.linalg.norm(v))
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    if angle < 1e-12:
        return np.eye(3) + K
    K /= angle
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def rotation_angle(o_a: np.ndarray, o_b: np.ndarray) -> float:
    """Angle [rad] of ``R_a R_bᵀ`` for two orientations given as rotation vectors."""
    R = matrix_from_rotvec(o_a) @ matrix_from_rotvec(o_b).T
    # atan2(sin, cos) keeps full precision near 0 and π (acos of the trace alone resolves
    # no angle below √(2ε) ≈ 2e-8 rad)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return math.atan2(0.5 * float(np.linalg.norm(w)), 0.5 * (float(np.trace(R)) - 1.0))


@dataclass(frozen=True)
class PoseTrajectory(Trajectory):
    """A position path with an oscillating orientation, for the ``pose`` task (m = 6).

    ``o_d(t) = amplitude · sin(2π t / period)`` [rad] in the chart ``log(R R₀ᵀ)``, so the
    end-effector starts at its start orientation and rocks about a fixed axis.

    Args:
        path: the position path (any :class:`~dmfftc.trajectory.Trajectory`).
        amplitude: orientation amplitude per axis [rad].
        period: orientation period [s].
    """

    kind: ClassVar[str] = "pose"
    path: Trajectory = field(default_factory=lambda: _default_path())
    amplitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    period: float = 10.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.path, Trajectory):
            raise ConfigError("trajectory.path must be a trajectory table")
        amp = tuple(float(a) for a in self.amplitude)
        if len(amp) != 3 or not all(math.isfinite(a) for a in amp):
            raise ConfigError(
                f"trajectory.amplitude must be 3 finite numbers [rad], got {self.amplitude!r}"
            )
        if max(abs(a) for a in amp) >= 1.0:
            raise ConfigError("trajectory.amplitude must stay below 1 rad per axis")
        object.__setattr__(self, "amplitude", amp)
        if not (math.isfinite(self.period) and self.period > 0):
            raise ConfigError(f"trajectory.period must be > 0 [s], got {self.period}")
        object.__setattr__(self, "path", self.path.anchored(self.origin))

    @property
    def nominal_duration(self) -> float:
        return max(self.path.nominal_duration, self.period)

    def anchored(self, origin: Any) -> PoseTrajectory:
        origin = tuple(float(v) for v in origin)[:3]
        return replace(self, origin=origin, path=self.path.anchored(origin))

    def _evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, v, a = (
            self.path.position(t),
            self.path.velocity(t),
            self.path.acceleration(t),
        )
        w = 2.0 * math.pi / self.period
        amp = np.array(self.amplitude)
        o = amp * math.sin(w * t)
        do = amp * w * math.cos(w * t)
        ddo = -amp * w * w * math.sin(w * t)
        return np.concatenate([p, o]), np.concatenate([v, do]), np.concatenate([a, ddo])

    def _evaluate_pv(self, t: float) -> np.ndarray:
        p, v, _ = self._evaluate(t)
        return np.stack((p, v))

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Task vectors and their rates at ``times`` [s], arrays of shape (N, 6)."""
        ts = np.atleast_1d(np.asarray(times, dtype=float))
        out = np.array([self._evaluate_pv(float(t)) for t in ts])
        return out[:, 0, :].copy(), out[:, 1, :].copy()


def _default_path() -> Trajectory:
    from dmfftc.trajectory import Circle

    return Circle()


def pose_from_config(params: dict[str, Any]) -> PoseTrajectory:
    """``[trajectory] kind = "pose"`` with a ``[trajectory.path]`` table."""
    from dmfftc.trajectory import trajectory_from_config

    allowed = ("kind", "path", "amplitude", "period")
    for key in params:
        if key not in allowed:
            raise ConfigError(
                f"trajectory: unknown key '{key}' for kind 'pose'; allowed: "
                f"{', '.join(allowed[1:])}"
            )
    pos = params.get("path")
    if not isinstance(pos, dict):
        raise ConfigError(
            "trajectory.path must be a table with its own kind, e.g. "
            '{ kind = "circle", radius = 0.03 }'
        )
    return PoseTrajectory(
        path=trajectory_from_config(pos),
        amplitude=tuple(params.get("amplitude", (0.0, 0.0, 0.0))),
        period=float(params.get("period", 10.0)),
    )

"""The inputs of the compiled loop that are the scenario's, not the controller's (Python side).

The path's samples and the fault timeline at the loop's instants (kept across a campaign's
episodes, which share them), the arguments of QP2's objective, and the plant that babbles
before the loop and hands its state over (:class:`RecordingPlant`). :mod:`dmfftc.engine`
builds the rest of the kernel's arguments.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from dmfftc.errors import ConfigError
from dmfftc.faults import FaultSchedule
from dmfftc.objective import Objective
from dmfftc.objective.builtin import CompiledObjective
from dmfftc.plant.base import Measurement
from dmfftc.plant.kinematic import KinematicPlant
from dmfftc.trajectory.base import Trajectory
from dmfftc.trajectory.paper import Paper67

__all__ = ["RecordingPlant", "fault_timeline", "objective_arguments", "path_samples"]


@functools.lru_cache(maxsize=16)
def fault_timeline(schedule: FaultSchedule, N: int, dt: float) -> tuple[np.ndarray, ...]:
    """``schedule.timeline_changes`` at ``k dt``, k = 0..N (kept: a campaign repeats it)."""
    return schedule.timeline_changes(np.arange(N + 1) * dt)


@functools.lru_cache(maxsize=16)
def _origin_free_samples(traj: Paper67, N: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``traj.sample`` at ``k dt``, k = 0..N, for ``traj`` at origin 0 (kept for campaigns)."""
    return traj.sample(np.arange(N + 1) * dt)


def path_samples(traj: Trajectory, N: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``traj.sample`` at ``k dt``, k = 0..N; Eq. (67) from the kept origin-free samples.

    Eq. (67) is ``r f(u(t)) + origin`` term by term, and ``r f + 0.0 + x0`` rounds as
    ``r f + x0``, so adding the origin to the samples at origin 0 gives the same bits as
    sampling the moved path (the episodes of a campaign differ only in their start).
    """
    if type(traj) is Paper67:
        P0, V0 = _origin_free_samples(dataclasses.replace(traj, origin=(0.0, 0.0, 0.0)), N, dt)
        return P0 + np.array(traj.origin), V0.copy()
    return traj.sample(np.arange(N + 1) * dt)


def objective_arguments(objective: Objective | None, n: int) -> tuple[np.ndarray, ...]:
    """The ``ob`` argument of the kernel for QP2's objective (None: the paper's min-norm).

    Raises:
        ConfigError: ``objective`` is not one the compiled loop mirrors.
    """
    if objective is None:
        zeros = np.zeros(n)
        return (np.zeros(2, dtype=np.int64), np.zeros(4), np.ones(1), zeros, zeros, zeros, zeros)
    if not isinstance(objective, CompiledObjective):
        raise ConfigError(
            f"the fast engine mirrors the built-in objectives only, not {objective.name!r}; "
            "use dmfftc.simulate"
        )
    code, par, freqs = objective.kernel_arguments()
    state = np.array([code, objective.k], dtype=np.int64)
    limits = (objective.lower.copy(), objective.upper.copy(), objective.vmax.copy())
    return (state, par, freqs, *limits, objective.last.copy())


class RecordingPlant(KinematicPlant):
    """The kinematic plant, remembering the angles it went through (to hand its state over)."""

    def reset(self, theta0: np.ndarray) -> Measurement:
        meas = super().reset(theta0)
        self.thetas = [meas.theta]
        return meas

    def step(self, command: np.ndarray, dt: float) -> Measurement:
        meas = super().step(command, dt)
        self.thetas.append(meas.theta)
        return meas

    def pose_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The pose task's frames (n + 1, 4, 4) and ``[R₀; scratch]`` (2, 3, 3) for the kernel's
        plant step (small placeholders of the same types on the position task)."""
        if self.task_dim == 3:
            return np.empty((1, 4, 4)), np.empty((2, 3, 3))
        return np.empty((self.n_joints + 1, 4, 4)), np.array([self._R0, np.eye(3)])

    def history(self) -> tuple[np.ndarray, int]:
        """``(θ_{k−1}; θ_{k−2})`` [rad] as a (2, n) array and the steps ``k`` since the reset."""
        th, k = self.thetas, len(self.thetas) - 1
        return np.array([th[max(k - 1, 0)], th[max(k - 2, 0)]]), k

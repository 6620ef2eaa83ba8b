"""One episode's tracking problem as the oracle sees it: true model, path and limits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dmfftc.estimator import motor_babbling
from dmfftc.plant.kinematic import KinematicPlant
from dmfftc.robot import DHRobot
from dmfftc.scenario.config import ScenarioConfig

__all__ = ["TrackingProblem", "tracking_problem"]


@dataclass(frozen=True)
class TrackingProblem:
    """What any controller of the episode must do, on the controller's time grid.

    Attributes:
        config: the episode's scenario.
        robot: the true robot (its DH table: the oracle is model-based).
        theta_start: joint angles at t = 0, after the motor babbling [rad].
        times: control instants t_k = k φ [s], (N+1,).
        r_d, rd_dot: desired position [m] and velocity [m/s] at ``times``, (N+1, 3).
        locked: joints locked over [t_k, t_{k+1}), (N+1, n).
        speed: speed bound per joint over [t_k, t_{k+1}) [rad/s] (0 when locked), (N+1, n).
    """

    config: ScenarioConfig
    robot: DHRobot
    theta_start: np.ndarray
    times: np.ndarray
    r_d: np.ndarray
    rd_dot: np.ndarray
    locked: np.ndarray
    speed: np.ndarray

    @property
    def lower(self) -> np.ndarray:
        """Joint-angle lower limits θ⁻ [rad]."""
        return np.array(self.robot.lower)

    @property
    def upper(self) -> np.ndarray:
        """Joint-angle upper limits θ⁺ [rad]."""
        return np.array(self.robot.upper)

    def positions(self, theta: np.ndarray) -> np.ndarray:
        """True forward kinematics of each row of ``theta`` (K, n) -> (K, 3) [m]."""
        return np.array([self.robot.position(q) for q in theta])

    def error_mm(self, theta: np.ndarray) -> np.ndarray:
        """‖f(θ_k) − r_d(t_k)‖ [mm] for a trajectory on the controller's grid (N+1, n)."""
        return 1e3 * np.linalg.norm(self.positions(theta) - self.r_d, axis=1)


def tracking_problem(config: ScenarioConfig) -> TrackingProblem:
    """The episode's problem, with the start pose and path exactly as the simulation sets them.

    The motor babbling runs on a kinematic plant as in :func:`dmfftc.simulation.simulate`
    (before the fault timeline starts), and the path is anchored where it ends.
    """
    robot = config.robot
    plant = KinematicPlant(robot, config.integrator, task=config.task)
    meas = plant.reset(np.array(config.theta0))
    est = config.estimator
    vmax = np.array(robot.velocity_limit)
    _, meas = motor_babbling(plant, meas, config.dt, est.babble_step, vmax, est.babble_scheme)
    traj = (
        config.trajectory.anchored(meas.position) if config.anchor_at_start else config.trajectory
    )
    times = np.arange(config.steps + 1) * config.dt
    r_d, rd_dot = traj.sample(times)
    locked, limit, gain, _ = config.schedule().timeline_changes(times)
    speed = np.minimum(limit, vmax[None, :]) * gain
    speed[locked] = 0.0
    return TrackingProblem(
        config, robot, meas.theta.copy(), times, r_d, rd_dot, locked.astype(bool), speed
    )

"""Checking a witness at the controller's rate: integrate it and measure the true FK error."""

from __future__ import annotations

import numpy as np

from dmfftc.objective.builtin import ReferenceTracking
from dmfftc.oracle.problem import TrackingProblem
from dmfftc.plant.kinematic import KinematicPlant
from dmfftc.simulation import build_controller

__all__ = ["check_witness"]


def check_witness(
    p: TrackingProblem, tau: np.ndarray, knots: np.ndarray
) -> tuple[float, np.ndarray]:
    """Run the true-model QP2 along the knot trajectory; return (RMSE [mm], θ (N+1, n)).

    At every control instant the true-model controller (the episode's μ1, β, limits,
    locks) solves QP2 with the :class:`~dmfftc.objective.builtin.ReferenceTracking`
    objective (prefer ``θ̇_ref + K(θ_ref − θ)``, the knots interpolated linearly), so
    the task equality of Eq. (13) closes the gap between knots; the joint motion is
    integrated by the episode's kinematic plant and the error is the true
    ``‖f(θ_k) − r_d(t_k)‖`` at every sample, as an episode's RMSE is measured.
    """
    cfg = p.config.with_overrides(controller="model-based", objective="min-norm")
    robot = p.robot
    n = robot.n
    plant = KinematicPlant(robot, cfg.integrator, task=cfg.task)
    meas = plant.reset(p.theta_start)
    ctrl = build_controller(cfg, n, plant.task_dim)
    ctrl.objective = ReferenceTracking(
        np.array(robot.lower),
        np.array(robot.upper),
        np.array(robot.velocity_limit),
        cfg.dt,
        reference=(tau, knots),
    )
    ctrl.reset(meas, robot.jacobian(meas.theta))
    N = len(p.times) - 1
    theta = np.empty((N + 1, n))
    limit = np.where(p.locked, np.inf, p.speed)
    changed = np.ones(N + 1, dtype=bool)
    changed[1:] = np.any(p.locked[1:] != p.locked[:-1], axis=1) | np.any(
        limit[1:] != limit[:-1], axis=1
    )
    for k in range(N + 1):
        theta[k] = meas.theta
        if k == N:
            break
        if changed[k]:
            plant.set_faults(p.locked[k], limit[k])
        cmd = ctrl.step(meas, p.r_d[k], p.rd_dot[k], p.locked[k], limit[k])
        meas = plant.step(cmd, cfg.dt)
    err = p.error_mm(theta)
    return float(np.sqrt(np.mean(err**2))), theta

"""Run a scenario: plant, babbling, estimator, QP solver and controller in the loop."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from dmfftc.controller import DMFFTCController, PseudoinverseController
from dmfftc.errors import ConfigError
from dmfftc.estimator import make_estimator, motor_babbling
from dmfftc.estimator.filtered import FilteredEstimator
from dmfftc.estimator.model import ModelJacobian
from dmfftc.plant.base import Plant
from dmfftc.plant.kinematic import KinematicPlant
from dmfftc.result import Result
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.sensors import SensedPlant
from dmfftc.solver import make_solver

__all__ = ["build_controller", "simulate"]


def build_controller(config: ScenarioConfig, n_joints: int, task_dim: int) -> DMFFTCController:
    """The DMFFTC controller of a scenario (solver and estimator by name).

    The model-free controller is given the robot's datasheet limits only, never its DH
    table; the model-based baselines get ``config.model`` (default: the true table).
    """
    robot = config.robot
    ctrl = config.controller
    common: dict[str, Any] = dict(
        n_joints=n_joints,
        task_dim=task_dim,
        dt=config.dt,
        mu1=ctrl.mu1,
        beta=ctrl.beta,
        joint_lower=np.array(robot.lower),
        joint_upper=np.array(robot.upper),
        velocity_limit=np.array(robot.velocity_limit),
    )
    if ctrl.kind == "model-free":
        estimator = make_estimator(config.estimator.kind, config.dt, **config.estimator.options())
        if config.estimator.filter_tau > 0:
            estimator = FilteredEstimator(estimator, config.dt, config.estimator.filter_tau)
        return DMFFTCController(
            solver=make_solver(ctrl.solver, **ctrl.solver_options()), estimator=estimator, **common
        )
    # the baselines are given a kinematic model (the paper's Sec. VI-D comparison)
    model = ModelJacobian(config.model if config.model is not None else robot)
    if ctrl.feedback == "model":
        common["position_model"] = model.position
    if ctrl.kind == "pseudoinverse":
        return PseudoinverseController(damping=ctrl.damping, estimator=model, **common)
    return DMFFTCController(
        solver=make_solver(ctrl.solver, **ctrl.solver_options()), estimator=model, **common
    )


def make_plant(config: ScenarioConfig) -> Plant:
    """The scenario's robot: kinematic or MuJoCo, seen through its sensors."""
    pc = config.plant
    plant: Plant
    if pc.kind == "kinematic":
        plant = KinematicPlant(config.robot, config.integrator, task=config.task)
    else:
        from dmfftc.plant.mujoco import MujocoPlant

        if config.task != "position":
            raise ConfigError('plant.kind = "mujoco" supports the position task only')
        options: dict[str, Any] = dict(
            timestep=pc.timestep,
            servo_time_constant=pc.servo_time_constant,
            lock_damping=pc.lock_damping,
        )
        if pc.model == "dh":
            plant = MujocoPlant.from_dh(config.robot, **options)
        elif pc.model == "dm-control-jaco":
            plant = MujocoPlant.from_dm_control_jaco(tool_length=pc.tool_length, **options)
        else:
            if not pc.joints:
                raise ConfigError(
                    f"plant.joints must name the arm's joints of the MJCF file {pc.model}"
                )
            plant = MujocoPlant.from_file(pc.model, joints=pc.joints, site=pc.site, **options)
        if plant.n_joints != config.robot.n:
            raise ConfigError(
                f"plant: the MuJoCo model has {plant.n_joints} joints, the "
                f"scenario's robot {config.robot.n}"
            )
    if not config.sensors.ideal:
        plant = SensedPlant(plant, config.sensors, seed=config.seed)
    return plant


def simulate(config: ScenarioConfig, plant: Plant | None = None) -> Result:
    """Run ``config`` to the end and return its :class:`~dmfftc.result.Result`.

    The loop at control instant ``t_k = k φ``: the joint condition of the fault
    schedule at ``t_k`` is applied to the plant and, unless ``config.detect``, given to
    the controller, which turns the measurement of ``t_k`` into the command for
    ``[t_k, t_{k+1})``. With ``config.detect`` the controller is told nothing: the
    joint-state observer (Sec. V) compares the command sent over the last gap with
    the measured joint motion, and its detector's belief gives the locked joints
    (rows of ``A``) and the tightened speed bounds; a joint believed degraded to an
    effectiveness s gets its command divided by s (and a bound of s·θ̇⁺), and a joint
    believed locked receives small recovery probes.

    Args:
        config: the scenario.
        plant: the robot to drive (default: the kinematic plant of ``config.robot``).

    Raises:
        InfeasibleError: the faults leave a task the free joints cannot serve.
    """
    robot = config.robot
    plant = plant if plant is not None else make_plant(config)
    sensed = plant if isinstance(plant, SensedPlant) else None
    n, m = plant.n_joints, plant.task_dim
    dt, N = config.dt, config.steps
    times = np.arange(N + 1) * dt
    schedule = config.schedule()
    locked_tl, limit_tl, gain_tl, changes = schedule.timeline_changes(times)

    meas = plant.reset(np.array(config.theta0))
    est = config.estimator
    J0, meas = motor_babbling(
        plant, meas, dt, est.babble_step, np.array(robot.velocity_limit), est.babble_scheme
    )
    traj = (
        config.trajectory.anchored(meas.position) if config.anchor_at_start else config.trajectory
    )
    controller = build_controller(config, n, m)
    controller.reset(meas, J0)
    detector = None
    if config.detect:
        detector = config.observer.build(n, dt, config.sensors.joint_noise)
        detector.reset(meas.theta, t0=0.0)
        sigma = np.ones((N + 1, n))
        y_tilde = np.zeros((N + 1, n))
        lambda_tilde = np.zeros((N + 1, n))
        believed = np.zeros((N + 1, n), dtype=bool)
        vmax = np.array(robot.velocity_limit)

    r_d, rd_dot = traj.sample(times)  # the whole path once (vectorised for the paper's)
    theta = np.empty((N + 1, n))
    r_e = np.empty((N + 1, m))
    theta_meas = np.empty((N + 1, n)) if sensed is not None else theta
    r_meas = np.empty((N + 1, m)) if sensed is not None else r_e
    command = np.zeros((N + 1, n))
    J_est = np.empty((N + 1, m, n))
    residual = np.zeros(N + 1)
    J_est[0] = J0
    start = time.perf_counter()
    for k in range(N + 1):
        pd, vd = r_d[k], rd_dot[k]
        if sensed is not None:  # log the truth and what the controller saw
            truth = sensed.true_measurement
            assert truth is not None
            theta[k] = truth.theta
            r_e[k] = truth.position
        theta_meas[k] = meas.theta
        r_meas[k] = meas.position
        if k == N:
            break
        if changes[k]:
            plant.set_faults(locked_tl[k], limit_tl[k], gain_tl[k])
        if detector is None:
            cmd = controller.step(meas, pd, vd, locked_tl[k], limit_tl[k])
        else:
            if k > 0:  # θ_k against what the joints were sent over [t_{k-1}, t_k)
                detector.update(meas.theta, command[k - 1], t=times[k])
            obs = detector.observer
            sigma[k], y_tilde[k], lambda_tilde[k] = obs.sigma_hat, obs.y_tilde, obs.lambda_tilde
            # a joint may have recovered unseen: the oldest lock beliefs are given up
            # while the task is infeasible (or, under noise, ill-conditioned) with them
            lock = detector.settle(controller.feasible, controller.J, times[k])
            believed[k] = lock
            scale = detector.speed_scale()
            degraded = (scale < 1.0) & ~lock
            bound = np.where(degraded, scale * vmax, np.inf)
            cmd = controller.step(meas, pd, vd, lock, bound)
            if degraded.any():
                cmd[degraded] /= scale[degraded]
            cmd = cmd + detector.probe_command(times[k])
        command[k] = cmd
        residual[k] = controller.residual
        J_est[k + 1] = controller.J
        meas = plant.step(cmd, dt)
    loop_seconds = time.perf_counter() - start
    detection: dict[str, Any] = {}
    if detector is not None:
        obs = detector.observer
        sigma[N], y_tilde[N], lambda_tilde[N] = obs.sigma_hat, obs.y_tilde, obs.lambda_tilde
        believed[N] = detector.locked_mask()
        detection = dict(
            sigma_hat=sigma,
            y_tilde=y_tilde,
            lambda_tilde=lambda_tilde,
            believed_locked=believed,
            detections=[
                e.with_onset(schedule.onset(e.joint, e.kind, e.detected_s)) for e in detector.events
            ],
        )
    return Result(
        config=config,
        t=times,
        theta=theta,
        command=command,
        r_d=r_d,
        rd_dot=rd_dot,
        r_e=r_e,
        J_est=J_est,
        J0=J0,
        residual=residual,
        locked=locked_tl,
        speed_limit=limit_tl,
        loop_seconds=loop_seconds,
        rejected_measurements=controller.rejected_measurements,
        estimator_failures=controller.estimator_failures,
        theta_measured=theta_meas,
        r_measured=r_meas,
        **detection,
    )

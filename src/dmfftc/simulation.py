"""Run a scenario: plant, babbling, estimator, QP solver and controller in the loop."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from dmfftc.controller import DMFFTCController
from dmfftc.errors import ConfigError
from dmfftc.estimator.babbling import babble_samples, motor_babbling
from dmfftc.plant.base import Plant
from dmfftc.plant.kinematic import KinematicPlant
from dmfftc.result import Result
from dmfftc.runtime.config import JointLimits
from dmfftc.runtime.controller import Controller
from dmfftc.runtime.core import build_core
from dmfftc.runtime.target import Target
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.sensors import SensedPlant

__all__ = ["build_controller", "build_runtime", "simulate"]


def build_controller(config: ScenarioConfig, n_joints: int, task_dim: int) -> DMFFTCController:
    """The DMFFTC controller core of a scenario (solver and estimator by name).

    The model-free controller is given the robot's datasheet limits only, never its DH
    table; the model-based baselines get ``config.model`` (default: the true table).
    See :func:`dmfftc.runtime.core.build_core`.
    """
    return build_core(
        JointLimits.from_robot(config.robot),
        config.dt,
        task_dim,
        config.controller,
        config.estimator,
        config.model if config.model is not None else config.robot,
        config.sensors,
    )


def build_runtime(
    config: ScenarioConfig, task_dim: int, limits: JointLimits | None = None
) -> Controller:
    """The streaming runtime of a scenario: the one control path of :func:`simulate`.

    ``limits``: the arm's joints and limits when they are not the scenario robot's (an
    arm from its URDF/MJCF, the ROS 2 bridge); every other setting is the scenario's.
    """
    return Controller(
        JointLimits.from_robot(config.robot) if limits is None else limits,
        config.dt,
        task_dim,
        controller=config.controller,
        estimator=config.estimator,
        observer=config.observer if config.detect else None,
        safety=config.safety,
        health=config.health,
        sensors=config.sensors,
        model=config.model if config.model is not None else config.robot,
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

    Motor babbling (:func:`~dmfftc.estimator.motor_babbling`) gives ``J0``; then, at each
    control instant ``t_k = k φ``, the joint condition of the fault schedule at ``t_k`` is
    applied to the plant and, unless ``config.detect``, told to the runtime
    (:meth:`dmfftc.Controller.set_known_faults`), whose :meth:`~dmfftc.Controller.step`
    turns the measurement of ``t_k`` into the command for ``[t_k, t_{k+1})``: the same
    control path as on a real robot (gate, detection, QP, safety clamp, health monitor;
    see docs/runtime.md). With ``config.detect`` the runtime is told nothing: its
    joint-state observer (Sec. V) finds the faults online.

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
    sensors = config.sensors
    samples = babble_samples(
        est.babble_samples, sensors.joint_noise, sensors.position_noise, sensors.camera_rate is None
    )
    J0, meas = motor_babbling(
        plant, meas, dt, est.babble_step, np.array(robot.velocity_limit), est.babble_scheme, samples
    )
    traj = (
        config.trajectory.anchored(meas.position) if config.anchor_at_start else config.trajectory
    )
    runtime = build_runtime(config, m)
    runtime.start(meas, J0)
    detector = runtime.detector
    if detector is not None:
        sigma = np.ones((N + 1, n))
        y_tilde = np.zeros((N + 1, n))
        lambda_tilde = np.zeros((N + 1, n))
        believed = np.zeros((N + 1, n), dtype=bool)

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
            if detector is None:  # the controller is told the faults unless it detects them
                runtime.set_known_faults(locked_tl[k], limit_tl[k])
        cmd = runtime.step(meas, Target(r_d[k], rd_dot[k]))
        if detector is not None:
            obs = detector.observer
            sigma[k], y_tilde[k], lambda_tilde[k] = obs.sigma_hat, obs.y_tilde, obs.lambda_tilde
            believed[k] = runtime.believed_locked
        command[k] = cmd
        residual[k] = runtime.residual
        J_est[k + 1] = runtime.J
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
    counts = runtime.counts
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
        rejected_measurements=counts["nonfinite"],
        estimator_failures=counts["estimator_failures"],
        theta_measured=theta_meas,
        r_measured=r_meas,
        outlier_measurements=counts["outlier"],
        stale_measurements=counts["stale"],
        runtime_health=runtime.health,
        **detection,
    )

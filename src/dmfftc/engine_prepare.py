"""The ``sense`` arguments of the compiled loop: sensors, gate and clamp state (Python side).

:func:`sense_arguments` hands over the state a :class:`~dmfftc.sensors.SensedPlant` has
after motor babbling (its control time, camera schedule, frames in the pipeline, the held
frame) and draws the loop's noise from the plant's own ``numpy.random.Generator`` streams,
all at once: one ``standard_normal((N, n))`` gives the same numbers as ``N`` calls of
``standard_normal(n)`` (tested), so the compiled loop sees the readable loop's noise. More
camera noise than the loop uses may be drawn; the streams are not used afterwards. The
gate's settings are those of the runtime's :class:`~dmfftc.runtime.guard.MeasurementGate`.
"""

from __future__ import annotations

import math

import numpy as np

from dmfftc.engine_sensors import (
    F_CLOCK,
    F_EE_SPEED,
    F_GATE_T,
    F_HELD_T,
    F_JOINT_TOL,
    F_LATENCY,
    F_R_TIME,
    F_R_TOL0,
    F_RATE,
    F_SLACK,
    F_STALE_AFTER,
    F_TIME,
    F_TOL,
    S_CAM,
    S_ENC,
    S_HAS_RATE,
    S_HEAD,
    S_LAT_SAMPLES,
    S_LEN,
    S_NEXT,
    S_REACQUIRE,
    S_SENSED,
)
from dmfftc.plant.base import Measurement
from dmfftc.robot import DHRobot
from dmfftc.runtime.guard import MeasurementGate
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.sensors import _TIME_TOL, SensedPlant

__all__ = ["sense_arguments"]


def sense_arguments(
    config: ScenarioConfig, sensed: SensedPlant | None, meas: Measurement, N: int
) -> tuple[np.ndarray, ...]:
    """The ``sense`` tuple of :func:`dmfftc.engine_kernel._episode_kernel`.

    Args:
        config: the scenario.
        sensed: its sensed plant after babbling (``None``: ideal sensors).
        meas: the measurement the loop starts from (what babbling ended on).
        N: the loop's steps.
    """
    robot: DHRobot = config.robot
    n, m = robot.n, meas.position.shape[0]  # 3, or 6 on the pose task
    sensors = config.sensors
    si = np.zeros(16, dtype=np.int64)
    sf = np.zeros(14)
    velocity = np.array(robot.velocity_limit, dtype=float)
    gate = MeasurementGate(
        config.dt, velocity, sensors.joint_noise, sensors.position_noise, config.safety
    )
    safety = config.safety
    sf[F_JOINT_TOL] = gate.joint_tol
    sf[F_SLACK] = safety.motion_slack
    sf[F_R_TOL0] = safety.outlier_sigmas * math.sqrt(2.0 * m) * gate.position_noise
    sf[F_EE_SPEED] = safety.max_ee_speed
    st = safety.stale_after  # as dmfftc.Controller
    sf[F_STALE_AFTER] = st if st > 0 else 10 * config.dt
    sf[F_GATE_T] = math.nan  # Controller.start: the reference sample has no stamp
    sf[F_R_TIME] = sf[F_CLOCK] = 0.0
    si[S_REACQUIRE] = safety.reacquire_after
    enc = np.zeros((0, n))
    cam = np.zeros((0, m))
    L = 1
    pend_t, pend_v = np.zeros(L), np.zeros((L, m))
    held = np.zeros(m)
    if sensed is not None:
        si[S_SENSED] = 1
        rate = sensors.camera_rate
        lat_k = sensors.camera_latency_samples
        if sensors.joint_noise > 0:
            si[S_ENC] = 1
            enc = sensors.joint_noise * sensed._rng_joint.standard_normal((N, n))
        if rate is None:
            frames = N
        else:
            frames = min(N, math.ceil(N * config.dt * rate) + 2)
            si[S_HAS_RATE] = 1
            sf[F_RATE] = rate
        if sensors.position_noise > 0:
            si[S_CAM] = 1
            cam = sensors.position_noise * sensed._rng_camera.standard_normal((frames, m))
        # a frame is taken at most once a step: at most latency / dt + k + 2 wait at once
        pending = list(sensed._pending)
        L = len(pending) + lat_k + math.ceil(sensors.camera_latency / config.dt) + 4
        pend_t, pend_v = np.zeros(L), np.zeros((L, m))
        for i, (t, v) in enumerate(pending):
            pend_t[i], pend_v[i] = t, v
        si[S_LEN] = len(pending)
        si[S_HEAD] = 0
        si[S_LAT_SAMPLES] = lat_k
        si[S_NEXT] = sensed._next_sample
        sf[F_TIME] = sensed.time
        sf[F_HELD_T] = sensed._held_t
        sf[F_LATENCY] = sensors.camera_latency
        sf[F_TOL] = _TIME_TOL
        held = sensed._held.copy()
    mtheta = np.array(meas.theta, dtype=float)
    mpos = np.array(meas.position, dtype=float)
    return (
        enc,
        cam,
        si,
        sf,
        pend_t,
        pend_v,
        held,
        mtheta.copy(),
        mpos.copy(),
        mtheta.copy(),  # the gate's reference sample (Controller.start)
        mpos.copy(),
        np.zeros(n),  # the gate's |commanded motion| since the reference
        np.zeros(n),  # and the commanded motion
        gate.speed.copy(),
        mtheta.copy(),  # the clamp's last accepted sample
        np.zeros(n, dtype=bool),  # the known faults
        np.full(n, np.inf),
        np.empty((N + 1, n)) if sensed is not None else np.empty((0, n)),
        np.empty((N + 1, m)) if sensed is not None else np.empty((0, m)),
        np.full(N + 1, np.nan),  # the gap [s] before each late accepted sample
        np.zeros(N + 1, dtype=np.bool_),  # whether each sample passed the gate
        np.full(N + 1 if sensed is not None else 0, np.nan),  # its stamps: Measurement.t
        np.full(N + 1 if sensed is not None else 0, np.nan),  # and .position_t [s]
    )

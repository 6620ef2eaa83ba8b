"""Motor babbling: the initial Jacobian ``J0`` from small probing moves (Sec. IV-B).

Each joint i in turn is moved by a small ``Δθ_i`` and back, and the measured
end-effector displacement gives column i: ``J0[:, i] = Δr_e / Δθ_i``. The
moves go through the plant like any command (so they respect the joint-speed
limits and work on a real robot) and use only measurements.
"""

from __future__ import annotations

import math

import numpy as np

from dmfftc.errors import ConfigError, MeasurementError
from dmfftc.plant.base import Measurement, Plant

__all__ = ["motor_babbling"]


def motor_babbling(
    plant: Plant,
    start: Measurement,
    dt: float,
    step: float = 1e-3,
    velocity_limit: np.ndarray | None = None,
    scheme: str = "forward",
) -> tuple[np.ndarray, Measurement]:
    """Estimate ``J0`` by probing each joint, and return the robot to its start.

    Args:
        plant: the robot.
        start: the measurement at the start pose.
        dt: sampling gap φ [s] of the probing commands.
        step: probe size Δθ [rad].
        velocity_limit: joint-speed limits [rad/s]; a probe is spread over as many
            gaps as needed to stay below them.
        scheme: ``"forward"`` (the paper's ``Δr_e/Δθ``) or ``"central"``
            (±Δθ, second-order accurate).

    Returns:
        ``(J0, measurement back at the start pose)``.
    """
    if not (math.isfinite(step) and step > 0):
        raise ConfigError(f"estimator.babble_step must be > 0 [rad], got {step}")
    if scheme not in ("forward", "central"):
        raise ConfigError(f"estimator.babble_scheme must be 'forward' or 'central', got '{scheme}'")
    n = plant.n_joints
    vmax = np.full(n, math.inf) if velocity_limit is None else np.asarray(velocity_limit, float)
    J0 = np.zeros((plant.task_dim, n))
    meas = start

    def move(i: int, delta: float) -> Measurement:
        nonlocal meas
        gaps = max(1, math.ceil(abs(delta) / (0.9 * vmax[i] * dt))) if math.isfinite(vmax[i]) else 1
        cmd = np.zeros(n)
        cmd[i] = delta / (gaps * dt)
        for _ in range(gaps):
            meas = plant.step(cmd, dt)
        if not (np.all(np.isfinite(meas.theta)) and np.all(np.isfinite(meas.position))):
            raise MeasurementError("motor babbling: the plant returned a non-finite measurement")
        return meas

    for i in range(n):
        if scheme == "forward":
            m1 = move(i, step)
            dq = m1.theta[i] - start.theta[i]
            dr = m1.position - start.position
            move(i, -step)
        else:
            m1 = move(i, step)
            m2 = move(i, -2 * step)
            dq = m1.theta[i] - m2.theta[i]
            dr = m1.position - m2.position
            move(i, step)
        # measured joint displacement; a joint that did not move (locked) gives a zero column
        J0[:, i] = dr / dq if abs(dq) > 0.5 * step else 0.0
    return J0, meas

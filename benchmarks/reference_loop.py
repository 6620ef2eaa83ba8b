"""A plain, untuned numba loop of paper-B: the reference the fast engine is measured against.

Forward kinematics (Eq. (1)), DS-I (Eq. (42)), the minimum-norm solution of
``[Ĵ; A] θ̇ = d`` (Eqs. (13), (19): ``θ̇ = Cᵀ (C Cᵀ)⁻¹ d``, no joint bounds) and the Euler
plant (Eq. (41)), written the straightforward way: NumPy expressions inside ``@njit``, a few
small arrays allocated per step, no workspaces, no warm starts. It is not the engine's
mathematics (no speed or angle bounds, so it is not a QP) and nothing of it is tuned; it is
the "how fast is a plain numba loop of this problem" yardstick that ``benchmarks/run.py``
runs beside the engine and divides by.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from numba import njit

from dmfftc.estimator import motor_babbling
from dmfftc.plant.kinematic import KinematicPlant
from dmfftc.scenario import ScenarioConfig

__all__ = ["reference_loop", "reference_seconds"]


@njit(cache=True)
def _fk(q, a, twist, d, offset, sign):  # type: ignore[no-untyped-def]
    """End-effector position of the DH chain, by 4×4 homogeneous products (Eq. (1))."""
    T = np.eye(4)
    for i in range(q.shape[0]):
        th = sign[i] * q[i] + offset[i]
        ct, st, ca, sa = np.cos(th), np.sin(th), twist[0, i], twist[1, i]
        A = np.array(
            [
                [ct, -st * ca, st * sa, a[i] * ct],
                [st, ct * ca, -ct * sa, a[i] * st],
                [0.0, sa, ca, d[i]],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        T = T @ A
    return T[:3, 3].copy()


@njit(cache=True)
def reference_loop(dh, theta0, J0, P, V, locked, dt, mu1, mu2, out_theta):  # type: ignore[no-untyped-def]
    """Run ``P.shape[0] − 1`` steps; the angles [rad] go into ``out_theta`` (N+1, n)."""
    a, twist, d, offset, sign = dh
    n = theta0.shape[0]
    idx = np.flatnonzero(locked)
    theta = theta0.copy()
    r = _fk(theta, a, twist, d, offset, sign)
    J = J0.copy()
    out_theta[0] = theta
    for k in range(P.shape[0] - 1):
        C = np.zeros((3 + idx.shape[0], n))
        C[:3] = J
        for i in range(idx.shape[0]):
            C[3 + i, idx[i]] = 1.0
        rhs = np.zeros(C.shape[0])
        rhs[:3] = V[k] + mu1 * (P[k] - r)
        u = np.linalg.solve(C @ C.T, rhs)
        cmd = C.T @ u
        new_theta = theta + dt * cmd
        new_r = _fk(new_theta, a, twist, d, offset, sign)
        dq = (new_theta - theta) / dt
        dr = (new_r - r) / dt
        vv = dq @ dq
        if vv > 0.0:
            J = J + dt * mu2 * np.outer(dr - J @ dq, dq) / vv
        theta, r = new_theta, new_r
        out_theta[k + 1] = theta
    return r


def reference_seconds(
    config: ScenarioConfig, repeats: int, clock: Callable[[], float] = time.perf_counter
) -> tuple[float, float]:
    """Median loop time [s] of :func:`reference_loop` on ``config``, and its final error [m].

    Babbling and path sampling (as the engine does them) are outside the timed call; one
    unmeasured call compiles the loop (or loads it from numba's cache). ``clock`` is the
    timer (``time.thread_time``: the CPU time of this thread, which a loaded machine inflates
    less than the wall time).
    """
    robot = config.robot
    plant = KinematicPlant(robot, config.integrator)
    meas = plant.reset(np.array(config.theta0))
    est = config.estimator
    vmax = np.array(robot.velocity_limit)
    J0, meas = motor_babbling(plant, meas, config.dt, est.babble_step, vmax, est.babble_scheme)
    times = np.arange(config.steps + 1) * config.dt
    P, V = config.trajectory.anchored(meas.position).sample(times)
    locked, _, _ = config.schedule().timeline(times)
    out = np.empty((config.steps + 1, robot.n))
    args = (robot.dh_arrays, meas.theta.copy(), J0, P, V, locked[-1].copy(), config.dt,
            config.controller.mu1, config.estimator.mu2, out)  # fmt: skip
    reference_loop(*args)
    times_s = []
    r = np.zeros(3)
    for _ in range(repeats):
        start = clock()
        r = reference_loop(*args)
        times_s.append(clock() - start)
    return float(np.median(times_s)), float(np.linalg.norm(r - P[-1]))

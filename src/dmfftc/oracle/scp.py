"""Sequential convex programming over the whole path (the oracle's trajectory optimiser).

On a coarse grid of knots ``τ_0 = 0 < τ_1 < … < τ_K = T`` (gap ``h`` [s]) the joint
trajectory is piecewise linear, ``θ(τ_0)`` is the episode's start. Each iteration solves
the convex QP, linearised around the current knots ``θ̄_k``,

.. math::

    \\min_{\\delta} \\sum_k \\|f(\\bar\\theta_k) - r_d(\\tau_k) + J(\\bar\\theta_k)\\delta_k\\|^2
      + \\lambda \\|\\delta_k\\|^2
    \\quad\\text{s.t.}\\quad |\\bar\\theta_{k+1} + \\delta_{k+1} - \\bar\\theta_k - \\delta_k|
      \\le (1-m_v)\\, h\\, \\bar v_k,\\;
      \\theta^- + m_\\theta \\le \\bar\\theta_k + \\delta_k \\le \\theta^+ - m_\\theta,\\;
      |\\delta_k| \\le \\rho

(``f``: the true forward kinematics, ``J``: its Jacobian, ``v̄_k``: the smallest speed
bound over ``[τ_k, τ_{k+1})``, 0 for a locked joint; margins ``m_v``, ``m_θ`` leave the
controller-rate witness room to correct between knots). A step is kept when the true
(nonlinear) cost falls, else the trust region ``ρ`` halves (Levenberg–Marquardt style).
The QP is sparse (banded) and solved by OSQP through :mod:`qpsolvers`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dmfftc.oracle.problem import TrackingProblem

__all__ = ["ScpResult", "knot_problem", "optimise", "project_feasible"]


@dataclass(frozen=True)
class KnotProblem:
    """The problem sampled at the knots: times [s], r_d [m], speed bounds [rad/s], angle box."""

    tau: np.ndarray
    index: np.ndarray
    r_d: np.ndarray
    step: np.ndarray  # (K, n) largest |θ_{k+1} − θ_k| [rad]
    lo: np.ndarray
    hi: np.ndarray


@dataclass(frozen=True)
class ScpResult:
    """Knots ``theta`` (K+1, n) [rad] at ``tau`` [s] and their RMS knot error [mm]."""

    tau: np.ndarray
    theta: np.ndarray
    knot_rmse_mm: float
    iterations: int


def knot_problem(
    p: TrackingProblem, h: float, speed_margin: float = 0.1, angle_margin: float = 0.08
) -> KnotProblem:
    """Sample ``p`` at knots ``h`` [s] apart (on the controller's grid)."""
    stride = max(1, round(h / p.config.dt))
    index = np.arange(0, len(p.times), stride)
    if index[-1] != len(p.times) - 1:
        index = np.append(index, len(p.times) - 1)
    tau = p.times[index]
    step = np.empty((len(index) - 1, p.robot.n))
    for k in range(len(index) - 1):
        seg = p.speed[index[k] : index[k + 1] + 1]
        step[k] = (1.0 - speed_margin) * (tau[k + 1] - tau[k]) * seg.min(axis=0)
    lo = np.where(np.isfinite(p.lower), p.lower + angle_margin, -np.inf)
    hi = np.where(np.isfinite(p.upper), p.upper - angle_margin, np.inf)
    return KnotProblem(tau, index, p.r_d[index], step, lo, hi)


def project_feasible(kp: KnotProblem, theta: np.ndarray) -> np.ndarray:
    """A knot trajectory meeting the speed and angle bounds, close to ``theta`` (K+1, n).

    Increments are clipped to the speed bound in time order, then angles to the box
    (the start, knot 0, is kept; a start outside the box is moved only inwards).
    """
    out = np.array(theta, dtype=float)
    for k in range(1, len(out)):
        prev, s = out[k - 1], kp.step[k - 1]
        lo = np.maximum(prev - s, np.minimum(kp.lo, prev))  # a start outside the box
        hi = np.minimum(prev + s, np.maximum(kp.hi, prev))  # may only move inwards
        out[k] = np.clip(out[k], lo, hi)
    return out


def _cost(p: TrackingProblem, kp: KnotProblem, theta: np.ndarray) -> tuple[float, np.ndarray]:
    e = p.positions(theta) - kp.r_d
    return float(np.sum(e * e)), e


def optimise(
    p: TrackingProblem,
    kp: KnotProblem,
    init: np.ndarray,
    iterations: int = 60,
    limit_weight: float = 10.0,
) -> ScpResult:
    """Optimise the knots from ``init`` (K+1, n) [rad] (made feasible first).

    The knots are parametrised by their increments ``u_k = θ_{k+1} − θ_k``, so the
    speed bounds are box bounds ``|u_k| ≤ (1 − m_v) h v̄_k`` (increments bounded to 0,
    locked joints, are removed); the angle limits (with margin) enter as a penalty
    ``w·max(0, θ − θ⁺ + m_θ)`` (and below), exact when it is zero. The bounded nonlinear
    least squares (trust-region reflective, :func:`scipy.optimize.least_squares`) is the
    SCP of the module docstring: each iteration solves the problem linearised in ``u``
    (``∂f(θ_k)/∂u_i = J(θ_k)`` for ``i < k``) within a trust region.
    """
    from scipy.optimize import least_squares

    n = p.robot.n
    K = len(kp.tau) - 1
    init = np.array(init, dtype=float)
    init[0] = p.theta_start  # every trajectory starts where the episode does
    theta0 = project_feasible(kp, init)
    u0 = np.diff(theta0, axis=0)  # (K, n)
    free = kp.step > 0
    idx = np.flatnonzero(free.ravel())
    ub = kp.step.ravel()[idx]
    x0 = np.clip(u0.ravel()[idx], -ub * (1 - 1e-9), ub * (1 - 1e-9))
    lo_f, hi_f = np.isfinite(kp.lo), np.isfinite(kp.hi)

    def knots(x: np.ndarray) -> np.ndarray:
        u = np.zeros(K * n)
        u[idx] = x
        th = np.empty((K + 1, n))
        th[0] = theta0[0]
        th[1:] = theta0[0] + np.cumsum(u.reshape(K, n), axis=0)
        return th

    def residual(x: np.ndarray) -> np.ndarray:
        th = knots(x)[1:]
        e = (p.positions(th) - kp.r_d[1:]).ravel()
        over = np.where(hi_f, np.maximum(th - kp.hi, 0.0), 0.0)
        under = np.where(lo_f, np.minimum(th - kp.lo, 0.0), 0.0)
        return np.concatenate([e, limit_weight * (over + under).ravel()])

    def jacobian(x: np.ndarray) -> np.ndarray:
        th = knots(x)[1:]
        Jf = np.zeros((3 * K, K * n))
        Jl = np.zeros((K * n, K * n))
        tri = np.tril(np.ones((K, K)))  # θ_k (k = 1..K) depends on u_0..u_{k-1}
        for k in range(K):
            Jk = p.robot.jacobian(th[k])
            Jf[3 * k : 3 * k + 3] = np.repeat(tri[k], n)[None, :] * np.tile(Jk, K)
            act = (hi_f & (th[k] > kp.hi)) | (lo_f & (th[k] < kp.lo))
            for j in np.flatnonzero(act):
                Jl[k * n + j, j : (k + 1) * n : n] = limit_weight
        return np.vstack([Jf, Jl])[:, idx]

    sol = least_squares(
        residual,
        x0,
        jac=jacobian,
        bounds=(-ub, ub),
        method="trf",
        x_scale="jac",
        tr_solver="lsmr",
        ftol=1e-12,
        xtol=1e-12,
        gtol=1e-12,
        max_nfev=iterations,
    )
    theta = knots(sol.x)
    e = p.positions(theta) - kp.r_d
    rmse = 1e3 * float(np.sqrt(np.mean(np.sum(e * e, axis=1))))
    return ScpResult(kp.tau, theta, rmse, int(sol.nfev))

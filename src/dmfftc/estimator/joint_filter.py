"""The fused filter's joint-angle filter (Eq. (F0), docs/estimators.md, "fused").

With encoder noise σθ, a Jacobian regressed on measured increments is biased (the
reading's error is in the regressor and in the innovation: errors-in-variables). The
runtime knows what it commanded, so per joint a scalar Kalman filter predicts the next
reading with the command sent and corrects it with the encoder; the Jacobian filter
then runs on the increments of θ̂, whose error is small and slowly varying.

The step is one compiled kernel, :func:`joint_filter_step`, which the class calls and the
fast engine's loop (:mod:`dmfftc.engine_fused`) calls on its own arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dmfftc.errors import MeasurementError
from dmfftc.kernel_options import LEAF

__all__ = ["JOINT_FLOOR", "JOINT_GATE", "JointAngleFilter", "joint_filter_step", "mean_variance"]

#: A joint reading this many σ off the prediction re-anchors θ̂ to it.
JOINT_GATE = 4.0
#: Floor of the process variance per step, as a fraction of σθ².
JOINT_FLOOR = 1e-4


class JointAngleFilter:
    """θ̂ ← θ̂ + φu, corrected by the encoders (Eq. (F0)).

    Args:
        theta_var: encoder noise σθ² [rad²] (0: θ̂ is the reading).
        slip: share of a commanded move a joint may miss (servo lag, a degraded joint):
            the process variance per step is ``(slip·φ|u_j|)² + JOINT_FLOOR·σθ²`` [rad²].
    """

    def __init__(self, theta_var: float, slip: float) -> None:
        self.theta_var = theta_var
        self.slip = slip
        self.theta = np.zeros(0)
        self.var = np.zeros(0)

    def reset(self, theta0: np.ndarray) -> None:
        """Start at the reading ``theta0`` [rad] (variance σθ²)."""
        self.theta = np.array(theta0, dtype=float)
        self.var = np.full(self.theta.shape, self.theta_var)

    def step(self, theta: np.ndarray, move: np.ndarray | None) -> np.ndarray:
        """Take the reading ``theta`` [rad] after the commanded move ``φu`` [rad] (or None).

        :func:`joint_filter_step` on the filter's arrays. Returns θ̂ (the filter's own
        array).

        Raises:
            MeasurementError: ``theta`` or ``move`` is not of the reset's shape (n,) (the
                kernel does not check bounds).
        """
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        moved = move is not None
        step = np.ascontiguousarray(move, dtype=np.float64) if moved else self.theta
        if theta.shape != self.theta.shape or step.shape != self.theta.shape:
            raise MeasurementError(
                f"JointAngleFilter.step: theta and move must have shape {self.theta.shape} "
                f"(the reset's), got {theta.shape} and {step.shape}"
            )
        joint_filter_step(self.theta, self.var, theta, step, moved, self.theta_var, self.slip)
        return self.theta

    @property
    def mean_var(self) -> float:
        """The mean of the per-joint variances [rad²] (:func:`mean_variance`)."""
        return float(mean_variance(self.var))


@njit(**LEAF)
def joint_filter_step(theta_hat, var, theta, move, moved, theta_var, slip):  # type: ignore[no-untyped-def]
    """Eq. (F0) in place on θ̂ ``theta_hat`` and its variances ``var`` (n,) [rad, rad²].

    Per joint: ``P += (slip·φ|u|)² + JOINT_FLOOR·σθ²``, ``K = P/(P + σθ²)``,
    ``θ̂ += K(θ − θ̂)``, ``P ← (1 − K)P``, after the prediction ``θ̂ += φu``; a reading
    more than ``JOINT_GATE`` σ off the prediction (a joint that did not follow its command)
    sets ``P ≥ ν²`` first, which re-anchors θ̂ on the encoder. Without encoder noise
    (``theta_var`` σθ² = 0) or without a command (``moved`` False; ``move`` is then not
    read) θ̂ is the reading ``theta`` and ``P = σθ²``.

    Args:
        theta_hat, var: the filter's state (n,), updated in place.
        theta: the encoder reading (n,) [rad].
        move: the commanded move ``φu`` over the gap (n,) [rad].
        moved: whether a command was sent (the runtime's ``commanded``).
        theta_var: σθ² [rad²]; slip: the share of a move a joint may miss [1].

    Hand-written loops (a compiled loop calls it); the sums in the order of the numpy
    expressions this replaced, so the bits are theirs.
    """
    n = theta.shape[0]
    if theta_var == 0.0 or not moved:
        for j in range(n):
            theta_hat[j] = theta[j]
            var[j] = theta_var
        return
    floor = JOINT_FLOOR * theta_var
    gate2 = JOINT_GATE**2
    for j in range(n):
        th = theta_hat[j] + move[j]
        c = slip * move[j]
        p = var[j] + (c * c + floor)
        nu = theta[j] - th
        s = p + theta_var
        if nu * nu > gate2 * s:
            p = max(p, nu * nu)
            s = p + theta_var
        k = p / s
        theta_hat[j] = th + k * nu
        var[j] = p * (1.0 - k)


@njit(**LEAF)
def mean_variance(var):  # type: ignore[no-untyped-def]
    """The mean of ``var`` (n,), summed left to right (the fused filter's σθ² of Eq. (F4))."""
    s = 0.0
    for j in range(var.shape[0]):
        s += var[j]
    return s / var.shape[0]

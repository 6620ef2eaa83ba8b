"""The fused filter's joint-angle filter (Eq. (F0), docs/estimators.md, "fused").

With encoder noise σθ, a Jacobian regressed on measured increments is biased (the
reading's error is in the regressor and in the innovation: errors-in-variables). The
runtime knows what it commanded, so per joint a scalar Kalman filter predicts the next
reading with the command sent and corrects it with the encoder; the Jacobian filter
then runs on the increments of θ̂, whose error is small and slowly varying.
"""

from __future__ import annotations

import numpy as np

__all__ = ["JOINT_FLOOR", "JOINT_GATE", "JointAngleFilter"]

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

        Per joint: ``P += (slip·φ|u|)² + JOINT_FLOOR·σθ²``, ``K = P/(P + σθ²)``,
        ``θ̂ += K(θ − θ̂)``, ``P ← (1 − K)P``; a reading more than ``JOINT_GATE`` σ off
        the prediction (a joint that did not follow its command) sets ``P ≥ ν²`` first,
        which re-anchors θ̂ on the encoder. Without encoder noise or without a command
        θ̂ is the reading. Returns θ̂ (the filter's own array).
        """
        if self.theta_var == 0.0 or move is None:
            self.theta[:] = theta
            self.var[:] = self.theta_var
            return self.theta
        self.theta += move
        self.var += (self.slip * move) ** 2 + JOINT_FLOOR * self.theta_var
        nu = theta - self.theta
        s = self.var + self.theta_var
        jump = nu * nu > JOINT_GATE**2 * s
        if jump.any():
            self.var[jump] = np.maximum(self.var[jump], nu[jump] ** 2)
            s = self.var + self.theta_var
        k = self.var / s
        self.theta += k * nu
        self.var *= 1.0 - k
        return self.theta

"""A low-pass prefilter in front of any estimator, for noisy encoders and cameras.

The paper's estimators difference their inputs once (DS-I's θ̇, ṙ_e) or twice (the
accelerations of Eq. (40)), so measurement noise σ reaches them amplified by 1/φ
and 1/φ². :class:`FilteredEstimator` passes the joint angles and the end-effector
position through the same critically damped second-order low-pass filter (two
first-order stages of time constant τ) before the estimator sees them. The same
linear filter on both sides keeps ``Δr_f ≈ J Δθ_f`` while J varies slowly, so the
estimate is the Jacobian delayed by about 2τ; the tracking feedback of Eq. (13)
still uses the unfiltered measurement. Not in the paper (``filter_tau = 0`` there).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from dmfftc.errors import ConfigError
from dmfftc.estimator.base import Estimator

__all__ = ["FilteredEstimator"]


class FilteredEstimator(Estimator):
    """``inner`` fed with low-passed measurements.

    Args:
        inner: the estimator to feed.
        dt: sampling gap φ [s].
        tau: time constant of each of the two filter stages [s] (> 0).
    """

    name: ClassVar[str] = "filtered"

    def __init__(self, inner: Estimator, dt: float, tau: float) -> None:
        if not (math.isfinite(tau) and tau > 0):
            raise ConfigError(f"estimator.filter_tau must be > 0 [s], got {tau}")
        self.inner = inner
        self.tau = float(tau)
        self.alpha = 1.0 - math.exp(-dt / tau)
        self._q = np.zeros((2, 0))
        self._r = np.zeros((2, 0))

    def _start(self, theta: np.ndarray, r_e: np.ndarray) -> None:
        self._q = np.array([theta, theta], dtype=float)
        self._r = np.array([r_e, r_e], dtype=float)

    def reset(self, J0: np.ndarray, theta0: np.ndarray, r0: np.ndarray) -> None:
        self._start(theta0, r0)
        self.inner.reset(J0, theta0, r0)

    def update(self, theta: np.ndarray, r_e: np.ndarray) -> np.ndarray:
        a = self.alpha
        q, r = self._q, self._r
        q[0] += a * (theta - q[0])
        q[1] += a * (q[0] - q[1])
        r[0] += a * (r_e - r[0])
        r[1] += a * (r[0] - r[1])
        return self.inner.update(q[1], r[1])

    def restart_differences(self, theta: np.ndarray, r_e: np.ndarray) -> None:
        self._start(theta, r_e)
        self.inner.restart_differences(theta, r_e)

    @property
    def J(self) -> np.ndarray:
        return self.inner.J

    def stages(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the two filter stages of the angles (2, n) [rad] and the position (2, m)
        [m], row 1 the output the inner estimator sees ((2, 0) before :meth:`reset`)."""
        return self._q.copy(), self._r.copy()

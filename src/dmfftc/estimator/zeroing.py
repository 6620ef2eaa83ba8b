"""The paper's discrete kinematic estimators DS-I and DS-II (Sec. IV).

The zeroing-network design of Eqs. (34)–(37) drives ``ε = ṙ_e − J θ̇`` to zero
with ``ε̇ = −μ2 ε`` (Eq. (35)), which gives (Eq. (37); the ``ṙ_e`` printed in
Eqs. (36) and (40) is read as ``r̈_e``, the only reading under which Eq. (37)
follows from Eq. (35)):

.. math:: \\dot J = \\big(\\ddot r_e - J \\ddot\\theta + \\mu_2(\\dot r_e - J\\dot\\theta)\\big)
          \\,\\dot\\theta^{+}, \\qquad \\dot\\theta^{+} = \\dot\\theta^T / \\|\\dot\\theta\\|^2 .

Causality: ``ṙ_e`` is only known once the robot has moved, so the pair used at
control instant k is the measured motion over the last gap,
``θ̇_k := (θ_k − θ_{k−1})/φ`` and ``ṙ_{e,k} := (r_{e,k} − r_{e,k−1})/φ``
(backward differences, Eq. (38)); the estimate ``J_{k+1}`` is then used by the
QP for the command of instant k.

* DS-I (Eqs. (39), (40), (42)): Euler differences and ``J_{k+1} = J_k + φ J̇_k``.
* DS-II (Eqs. (44)–(46), (49), (50)): 3-instant backward differences for the
  accelerations and the Taylor–Zhang step
  ``J_{k+1} = 3/2 J_k − J_{k−1} + 1/2 J_{k−2} + φ J̇_k`` for k > 2.

θ̇ → 0: ``θ̇⁺`` is unbounded there. The update is skipped (``J̇_k = 0``) when
``‖θ̇_k‖ < min_speed`` [rad/s], so a robot at rest (or a sample dominated by
encoder noise) leaves the estimate where it was.

What it learns: with the acceleration term, ``d/dt(J θ̇) = r̈_e + μ2 ε`` so
``ε → 0`` at the rate μ2, i.e. ``Ĵ θ̇ → J θ̇`` along the motion. For a fixed
linear map ``r = Mθ`` and error ``E = Ĵ − M``, ``Ė θ̇ = −μ2 E θ̇ − E θ̈`` and
``d/dt‖E‖_F² = −2 (Eθ̈ + μ2 Eθ̇)ᵀ Eθ̇ / ‖θ̇‖²``, which vanishes once ``Eθ̇ = 0``:
the estimate matches the map along the directions moved (what the QP needs),
not in the directions never excited (docs/paper.md, "What DS-I/DS-II learn").
``feedforward=False`` gives the gradient variant that does converge to the
whole map under persistent excitation.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import numpy.typing as npt
from numba import njit

from dmfftc.errors import ConfigError, MeasurementError
from dmfftc.estimator.base import Estimator
from dmfftc.kernel_options import LEAF

__all__ = ["ZeroingEstimator", "zeroing_update"]

FloatArray = npt.NDArray[np.float64]


# Hand-written on purpose (issue 12): this update runs inside compiled (numba) loops (the
# fast engine, once per control step), where scipy or filterpy cannot be called.
@njit(**LEAF)
def zeroing_update(
    theta: FloatArray,
    r: FloatArray,
    state_theta: FloatArray,
    state_r: FloatArray,
    V: FloatArray,
    W: FloatArray,
    Jh: FloatArray,
    k: int,
    order: int,
    dt: float,
    mu2: float,
    min_speed: float,
    feedforward: bool,
) -> int:
    """One DS-I/DS-II step, in place. Returns the new step count.

    Args:
        theta, r: new measurement (n,), (m,).
        state_theta, state_r: previous measurement (updated in place).
        V: (3, n) history θ̇_k, θ̇_{k−1}, θ̇_{k−2} (row 0 newest).
        W: (3, m) history ṙ_{e,k}, ṙ_{e,k−1}, ṙ_{e,k−2}.
        Jh: (3, m, n) history J_k, J_{k−1}, J_{k−2}; row 0 receives J_{k+1}.
        k: number of updates so far (k = 0: V and W rows are zero, Eq. (44)'s θ̇_0 = 0).
        order: 1 for DS-I, 2 for DS-II.
        dt: sampling gap φ [s]; mu2: gain μ2 [1/s]; min_speed: dead band [rad/s].
        feedforward: include the ``r̈_e − J θ̈`` term of Eq. (40) (the paper's estimator).
    """
    n = theta.shape[0]
    m = r.shape[0]
    # shift histories
    for i in range(2, 0, -1):
        for j in range(n):
            V[i, j] = V[i - 1, j]
        for j in range(m):
            W[i, j] = W[i - 1, j]
    inv = 1.0 / dt
    vv = 0.0
    for j in range(n):
        V[0, j] = (theta[j] - state_theta[j]) * inv
        state_theta[j] = theta[j]
        vv += V[0, j] * V[0, j]
    for j in range(m):
        W[0, j] = (r[j] - state_r[j]) * inv
        state_r[j] = r[j]
    k += 1
    three = order == 2 and k > 2
    # J_k is Jh[0]; new J_{k+1} written to a temporary via the 3-term formula
    for i in range(m):
        # accelerations (Eq. (39) or (45)) and the ε terms of Eq. (40)/(46)
        if three:
            ddr = (3.0 * W[0, i] - 4.0 * W[1, i] + W[2, i]) * 0.5 * inv
        else:
            ddr = (W[0, i] - W[1, i]) * inv
        jdd = 0.0
        jv = 0.0
        for j in range(n):
            if three:
                ddq = (3.0 * V[0, j] - 4.0 * V[1, j] + V[2, j]) * 0.5 * inv
            else:
                ddq = (V[0, j] - V[1, j]) * inv
            jdd += Jh[0, i, j] * ddq
            jv += Jh[0, i, j] * V[0, j]
        if vv >= min_speed * min_speed and vv > 0.0:
            g = mu2 * (W[0, i] - jv) / vv
            if feedforward:
                g += (ddr - jdd) / vv
        else:
            g = 0.0
        for j in range(n):
            jdot = g * V[0, j]
            if three:
                new = 1.5 * Jh[0, i, j] - Jh[1, i, j] + 0.5 * Jh[2, i, j] + dt * jdot  # Eq. (50)
            else:
                new = Jh[0, i, j] + dt * jdot  # Eq. (42) / (49)
            if order == 2:  # DS-II keeps J_{k-1}, J_{k-2} for Eq. (50)
                Jh[2, i, j] = Jh[1, i, j]
                Jh[1, i, j] = Jh[0, i, j]
            Jh[0, i, j] = new
    return k


class ZeroingEstimator(Estimator):
    """DS-I (``order=1``) or DS-II (``order=2``) of Sec. IV-B.

    Args:
        dt: sampling gap φ [s].
        mu2: convergence gain μ2 [1/s] (κ = μ2 φ).
        order: 1 (DS-I) or 2 (DS-II).
        min_speed: below this joint speed ‖θ̇‖ [rad/s] the estimate is held.
        feedforward: keep the acceleration term ``r̈_e − J θ̈`` of Eq. (40) (default, the
            paper's estimator). Without it the update is the normalised gradient step
            ``J̇ = μ2 ε θ̇⁺``, which recovers the whole map under persistent excitation.
    """

    name: ClassVar[str] = "zeroing"

    def __init__(
        self,
        dt: float,
        mu2: float = 100.0,
        order: int = 2,
        min_speed: float = 1e-5,
        feedforward: bool = True,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt must be > 0 [s], got {dt}")
        if not (math.isfinite(mu2) and mu2 >= 0):
            raise ConfigError(f"estimator.mu2 must be >= 0 [1/s], got {mu2}")
        if mu2 * dt >= 2.0:
            raise ConfigError(
                f"estimator.mu2 * dt = {mu2 * dt:g} must be < 2 for the discrete "
                f"estimator to be stable; lower mu2 or dt"
            )
        if order not in (1, 2):
            raise ConfigError(f"estimator order must be 1 (DS-I) or 2 (DS-II), got {order}")
        if not (math.isfinite(min_speed) and min_speed >= 0):
            raise ConfigError(f"estimator.min_speed must be >= 0 [rad/s], got {min_speed}")
        self.dt = float(dt)
        self.mu2 = float(mu2)
        self.order = order
        self.min_speed = float(min_speed)
        self.feedforward = bool(feedforward)
        self._Jh = np.zeros((3, 0, 0))
        self._k = 0

    def reset(self, J0: np.ndarray, theta0: np.ndarray, r0: np.ndarray) -> None:
        J0 = np.asarray(J0, dtype=float)
        if J0.ndim != 2 or np.shape(theta0) != (J0.shape[1],) or np.shape(r0) != (J0.shape[0],):
            raise MeasurementError(
                f"estimator reset: J0 {J0.shape} must be m×n with theta0 of n and r0 of m "
                f"entries, got {np.shape(theta0)} and {np.shape(r0)}"
            )
        m, n = J0.shape
        self._Jh = np.empty((3, m, n))
        self._Jh[:] = J0
        self._V = np.zeros((3, n))
        self._W = np.zeros((3, m))
        self._theta = np.array(theta0, dtype=float)
        self._r = np.array(r0, dtype=float)
        self._k = 0

    def restart_differences(self, theta: np.ndarray, r_e: np.ndarray) -> None:
        if np.shape(theta) != self._theta.shape or np.shape(r_e) != self._r.shape:
            raise MeasurementError(
                f"measurement must have {self._theta.shape[0]} joint angles and "
                f"{self._r.shape[0]} position entries, got {np.shape(theta)} and {np.shape(r_e)}"
            )
        self._theta[:] = theta
        self._r[:] = r_e
        self._V[:] = 0.0
        self._W[:] = 0.0
        self._Jh[1] = self._Jh[0]
        self._Jh[2] = self._Jh[0]
        self._k = 0

    def update(self, theta: np.ndarray, r_e: np.ndarray) -> np.ndarray:
        if np.shape(theta) != self._theta.shape or np.shape(r_e) != self._r.shape:
            # checked before the compiled kernel reads them (it would index out of bounds)
            raise MeasurementError(
                f"measurement must have {self._theta.shape[0]} joint angles and "
                f"{self._r.shape[0]} position entries, got {np.shape(theta)} and {np.shape(r_e)}"
            )
        self._k = zeroing_update(
            theta,
            r_e,
            self._theta,
            self._r,
            self._V,
            self._W,
            self._Jh,
            self._k,
            self.order,
            self.dt,
            self.mu2,
            self.min_speed,
            self.feedforward,
        )
        return self._Jh[0]

    @property
    def J(self) -> np.ndarray:
        return self._Jh[0]

    def kernel_state(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """``(θ, r, V, W, Jh, k)``: the state that :func:`zeroing_update` advances in place.

        For a compiled step that runs the update itself (:mod:`dmfftc.controller_step`); it
        gives the new count back with :meth:`set_steps`. The arrays are this estimator's own.
        """
        return self._theta, self._r, self._V, self._W, self._Jh, self._k

    def set_steps(self, k: int) -> None:
        """The number of updates so far, as :func:`zeroing_update` returned it."""
        self._k = int(k)

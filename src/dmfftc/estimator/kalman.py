"""A Kalman filter on the entries of the Jacobian, with the block structure exploited.

Model. The state is ``x = vec(J)`` (row-major, m·n entries [m/rad]); the data
pair is DS-I's ``(Δθ_k, Δr_k)`` (see :mod:`dmfftc.estimator.broyden`):

.. math:: x_{k+1} = x_k + w_k, \\quad w_k \\sim \\mathcal N(0, q\\varphi\\, I_{mn}); \\qquad
          \\Delta r_k = (I_m \\otimes \\Delta\\theta_k^T)\\, x_k + v_k, \\quad
          v_k \\sim \\mathcal N(0, r\\, I_m).

``q`` [(m/rad)²/s] is the random-walk intensity per second (``Q = qφ I`` per
gap); ``r`` [m²] the variance of one component of ``Δr``: with independent
position noise of standard deviation σ_r on each sample, ``Var(Δr_i) = 2σ_r²``,
so ``r = 2σ_r²`` (the differences of successive gaps are then correlated,
which the filter ignores; the curvature term ``½ΔθᵀHΔθ`` also lands in ``v``).

Block structure. Write ``x = [J_1; …; J_m]`` (rows ``J_i ∈ ℝⁿ``). The
measurement of row i is ``Δr_i = Δθᵀ J_i + v_i`` with the *same* regressor
``h = Δθ`` for every row, and ``Q``, ``R`` and the prior ``P_0 = p0 I`` are
isotropic. If the covariance is ``I_m ⊗ P`` (P n×n) before a step, then the
innovation covariance is ``(hᵀPh + r) I_m``, the gain ``I_m ⊗ (Ph/S)`` and the
posterior ``I_m ⊗ (P − Ph hᵀP/S)``: the form is preserved, the rows never
correlate, and one n×n ``P`` serves all m rows. A step therefore costs
O(n² + mn) instead of the O((mn)³) of a generic filter on ``vec(J)``:

.. math:: P^- = (1 - c)P + q\\varphi I, \\quad c = q\\varphi/p_{\\max}; \\qquad
          S = h^T P^- h + r; \\qquad
          J_i \\mathrel{+}= P^- h\\, (\\Delta r_i - h^T J_i)/S; \\qquad
          P = P^- - P^- h\\, h^T P^- / S .

Bounded covariance. A plain random walk lets ``P`` grow by ``qφ`` per step in
every direction the motion does not excite (a locked joint's column, the
directions orthogonal to a slowly varying path). The time update above is the
exact covariance update of a mean-reverting (Ornstein–Uhlenbeck) random walk
with stationary variance ``p_max`` [(m/rad)²]: each eigenvalue of ``P`` tends to
``p_max`` and never exceeds it (for ``p0 ≤ p_max``), so ``trace(P) ≤ n·p_max``
while excited directions keep the full ``qφ`` drift. (Scaling the whole ``P``
once its trace hits a cap would instead shrink the gain along the motion.) A
trace cap ``n·p_max`` is still applied as a numerical backstop.

θ̇ → 0. ``J`` is a function of θ alone, so a robot at rest gives neither data
nor drift: when ``‖Δθ‖/φ < min_speed`` [rad/s] both the measurement and, by
default, the time update are skipped, and ``J`` and ``P`` stay exactly as they
were. ``noise_at_rest=True`` keeps the time update at rest (the usual
random walk in time), still bounded by ``p_max``. The filter itself stays
bounded at small ``Δθ`` (its gain ``Ph/S → 0``); the dead band only makes "at
rest" exact. A non-finite sample is ignored altogether.

Hessian state (opt-in, ``hessian > 0``; off by default, and then nothing above changes).
``J`` is a function of θ, so instead of only a random walk in time it can follow its
Taylor expansion along the motion: each row carries the Hessian of its coordinate, and a
step is the measurement (K1h) then the move ``J ← J + H Δθ`` (K2h), with one shared
covariance over ``[J_i; H_i]`` (:mod:`dmfftc.estimator.kalman_hessian`). A random walk
models the change of ``J`` as unpredictable, so the estimate lags ``J`` by about its
rate of change times the filter's time constant; with ``H`` the predicted change is
the first-order one and only its error lags.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from numba import njit

from dmfftc.errors import ConfigError
from dmfftc.estimator.broyden import SecantEstimator, as_number, secant_pair
from dmfftc.estimator.kalman_hessian import cap_trace, kalman_hessian_update, packed_index
from dmfftc.validation import positive

__all__ = [
    "KalmanEstimator",
    "block_measurement_update",
    "cap_trace",
    "kalman_hessian_update",
    "kalman_update",
]


# Hand-written on purpose (issue 12): this update runs inside compiled (numba) loops (the
# fast engine, once per control step), where scipy or filterpy cannot be called.
@njit(cache=True)
def block_measurement_update(
    J: np.ndarray, P: np.ndarray, h: np.ndarray, dr: np.ndarray, Ph: np.ndarray, s0: float
) -> float:
    """The shared-covariance rank-one update of all m rows of ``J``, in place, O(n² + mn).

    ``S = s0 + hᵀPh``; ``J_i += Ph (Δr_i − hᵀJ_i)/S`` for every row i;
    ``P −= Ph (Ph)ᵀ/S`` (kept exactly symmetric). ``s0`` is ``r`` for the Kalman
    filter and λ for recursive least squares.

    Args:
        J: estimate (m, n), updated in place.
        P: shared covariance (n, n), symmetric, updated in place.
        h: regressor Δθ (n,).
        dr: measurement Δr (m,).
        Ph: scratch (n,), receives ``P h``.
        s0: the constant part of the innovation variance (> 0).

    Returns:
        ``S``; when it is not a finite positive number nothing is changed.
    """
    n = h.shape[0]
    m = dr.shape[0]
    S = s0
    for a in range(n):
        s = 0.0
        for b in range(n):
            s += P[a, b] * h[b]
        Ph[a] = s
        S += h[a] * s
    if not (S > 0.0 and math.isfinite(S)):
        return S
    inv = 1.0 / S
    for i in range(m):
        e = dr[i]
        for j in range(n):
            e -= J[i, j] * h[j]
        g = e * inv
        for j in range(n):
            J[i, j] += g * Ph[j]
    for a in range(n):
        for b in range(a, n):
            v = P[a, b] - Ph[a] * Ph[b] * inv
            P[a, b] = v
            P[b, a] = v
    return S


@njit(cache=True)
def kalman_update(
    theta: np.ndarray,
    r: np.ndarray,
    prev_theta: np.ndarray,
    prev_r: np.ndarray,
    dtheta: np.ndarray,
    dr: np.ndarray,
    Ph: np.ndarray,
    J: np.ndarray,
    P: np.ndarray,
    qdt: float,
    rvar: float,
    p_max: float,
    min_step: float,
    noise_at_rest: bool,
) -> int:
    """One Kalman step on ``vec(J)`` with the block structure, in place, no allocation.

    Args:
        theta, r: new measurement (n,) [rad], (m,) [m].
        prev_theta, prev_r: previous measurement (updated in place).
        dtheta, dr, Ph: scratch (n,), (m,), (n,).
        J: estimate (m, n) [m/rad]; P: shared covariance (n, n) [(m/rad)²].
        qdt: process noise per gap ``qφ`` [(m/rad)²]; rvar: ``r`` [m²].
        p_max: stationary variance of the bounded random walk [(m/rad)²].
        min_step: dead band ``min_speed · φ`` [rad] on ‖Δθ‖.
        noise_at_rest: apply the time update in the dead band too.

    Returns:
        1 after a measurement update, 0 in the dead band, -1 for a non-finite sample.
    """
    ss = secant_pair(theta, r, prev_theta, prev_r, dtheta, dr)
    if ss < 0.0:
        return -1
    moving = ss > 0.0 and ss >= min_step * min_step
    if not (moving or noise_at_rest):
        return 0
    n = P.shape[0]
    if qdt > 0.0:
        c = 1.0 - qdt / p_max
        for a in range(n):
            for b in range(n):
                P[a, b] *= c
            P[a, a] += qdt
    if moving:
        block_measurement_update(J, P, dtheta, dr, Ph, rvar)
    cap_trace(P, n * p_max)
    return 1 if moving else 0


class KalmanEstimator(SecantEstimator):
    """Kalman filter on ``vec(J)`` with one shared n×n covariance (O(n²) per step).

    Args:
        dt: sampling gap φ [s].
        q: random-walk intensity [(m/rad)²/s] (``Q = qφ I`` per gap), >= 0. Default
            1e-3: the Jacobian of a ~1 m arm changes by ``‖∂J/∂θ‖·‖θ̇‖`` ≈ 0.5 m/rad²
            × 0.1 rad/s = 0.05 m/rad per second of motion, and a random walk of
            intensity q drifts by √q ≈ 0.03 m/rad in one second.
        r: variance of one component of Δr [m²], ``2σ_r²`` for position noise σ_r.
            Default 2e-12 (σ_r = 1 µm). Only ``q/r`` matters for the estimate (with
            ``p0``, ``p_max`` scaled alike); it sets the gain along the motion, about
            ``‖Δθ‖√(qφ/r)`` per step.
        p0: initial variance of each entry of ``J0`` [(m/rad)²]. Default 1e-6 (σ = 1e-3
            m/rad, the error of forward-difference motor babbling with Δθ = 1e-3 rad).
        p_max: stationary (largest) variance of an entry [(m/rad)²], >= p0 and >= qφ;
            ``trace(P) ≤ n·p_max``. Default 1.0: no entry of the Jacobian of an arm
            of about 1 m reach exceeds 1 m/rad, so a larger uncertainty says nothing.
        noise_at_rest: keep the time update when the robot is at rest (default False:
            J depends on θ only, so it does not drift while θ stands still).
        min_speed: dead band on ``‖Δθ‖/φ`` [rad/s].
        hessian: > 0 adds the Hessian state (Eqs. (K1h), (K2h)); the walk of each of its
            entries along the path, ``hessian²`` [(m/rad²)²/rad] per radian of motion
            (default 0: off, the plain filter). The fused filter's setting of the same
            name has the same meaning.
        p_hessian: initial and largest variance of each Hessian entry [(m/rad²)²]
            (default 0.1: σ ≈ 0.3 m/rad², the second derivatives of an arm of ~1 m reach).

    Raises:
        ConfigError: an option is out of range.
    """

    name: ClassVar[str] = "kalman"

    def __init__(
        self,
        dt: float,
        q: float = 1e-3,
        r: float = 2e-12,
        p0: float = 1e-6,
        p_max: float = 1.0,
        noise_at_rest: bool = False,
        min_speed: float = 1e-5,
        hessian: float = 0.0,
        p_hessian: float = 0.1,
    ) -> None:
        super().__init__(dt, min_speed)
        q = as_number(q, "estimator.q")
        if not (math.isfinite(q) and q >= 0):
            raise ConfigError(f"estimator.q must be a finite number >= 0 [(m/rad)²/s], got {q}")
        self.q = q
        self.r = positive(r, "estimator.r", "m²")
        self.p0 = positive(p0, "estimator.p0", "(m/rad)²")
        self.p_max = positive(p_max, "estimator.p_max", "(m/rad)²")
        if self.p0 > self.p_max:
            raise ConfigError(
                f"estimator.p0 ({self.p0:g}) must be <= estimator.p_max ({self.p_max:g}) [(m/rad)²]"
            )
        if self.q * self.dt > self.p_max:
            raise ConfigError(
                f"estimator.q * dt ({self.q * self.dt:g}) must be <= "
                f"estimator.p_max ({self.p_max:g}) [(m/rad)²]"
            )
        if not isinstance(noise_at_rest, bool):
            raise ConfigError(
                f"estimator.noise_at_rest must be true or false, got {noise_at_rest!r}"
            )
        self.noise_at_rest = noise_at_rest
        hessian = as_number(hessian, "estimator.hessian")
        if not (math.isfinite(hessian) and hessian >= 0):
            raise ConfigError(
                f"estimator.hessian must be a finite number >= 0 [m/rad^2.5], got {hessian}"
            )
        if hessian > 0 and noise_at_rest:  # Eqs. (K1h), (K2h) hold the filter at rest
            raise ConfigError(
                "estimator.noise_at_rest = true is not supported with estimator.hessian > 0 "
                "(the Hessian state holds the whole filter, J and H, at rest); set one of them "
                "off"
            )
        self.hessian = hessian
        self.p_hessian = positive(p_hessian, "estimator.p_hessian", "(m/rad²)²")
        self._P = np.zeros((0, 0))
        self._Ph = np.zeros(0)
        self._Hp = np.zeros((0, 0))
        self._idx = np.zeros((0, 0), dtype=np.int64)
        self._A = np.zeros((0, 0))
        self._g = np.zeros(0)

    def _allocate(self, m: int, n: int) -> None:
        if self.hessian > 0:
            nh = n * (n + 1) // 2
            self._P = np.diag(np.r_[np.full(n, self.p0), np.full(nh, self.p_hessian)])
            self._Ph = np.zeros(n + nh)
            self._Hp = np.zeros((m, nh))
            self._idx = packed_index(n)
            self._A = np.zeros((n + nh, n + nh))
            self._g = np.zeros(n + nh)
        else:
            self._P = self.p0 * np.eye(n)
            self._Ph = np.zeros(n)

    @property
    def P(self) -> np.ndarray:
        """The covariance of each row of ``J`` (n×n, shared by all rows) [(m/rad)²]."""
        n = self._J.shape[1]
        return self._P[:n, :n] if self.hessian > 0 else self._P

    @property
    def H(self) -> np.ndarray:
        """The Hessian state, ``H[i, j, l] = ∂²f_i/∂θ_j∂θ_l`` (m, n, n) [m/rad²] (zeros off)."""
        m, n = self._J.shape
        if self.hessian <= 0:
            return np.zeros((m, n, n))
        return self._Hp[:, self._idx]

    def update(self, theta: np.ndarray, r_e: np.ndarray) -> np.ndarray:
        self._check(theta, r_e)
        if self.hessian > 0:
            return self._update_hessian(theta, r_e)
        kalman_update(
            theta,
            r_e,
            self._theta,
            self._r,
            self._dtheta,
            self._dr,
            self._Ph,
            self._J,
            self._P,
            self.q * self.dt,
            self.r,
            self.p_max,
            self._min_step,
            self.noise_at_rest,
        )
        return self._J

    def _update_hessian(self, theta: np.ndarray, r_e: np.ndarray) -> np.ndarray:
        """One step with the Hessian state: Eq. (K1h), then Eq. (K2h)."""
        kalman_hessian_update(
            theta,
            r_e,
            self._theta,
            self._r,
            self._dtheta,
            self._dr,
            self._J,
            self._Hp,
            self._P,
            self._g,
            self._Ph,
            self._idx,
            self._A,
            self.q * self.dt,
            self.r,
            self.p_max,
            self.hessian**2,
            self.p_hessian,
            self._min_step,
        )
        return self._J

    def hessian_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(Σ, Hp, g, Σg, A)``: copies of the Hessian state and its scratch (Σ (s, s),
        packed Hessians (m, n(n+1)/2), scratch (s,), (s,), (s, s)), for a compiled loop that
        runs :func:`kalman_hessian_update` itself (:mod:`dmfftc.engine_estimator`)."""
        return self._P.copy(), self._Hp.copy(), self._g.copy(), self._Ph.copy(), self._A.copy()

    @property
    def packed_index(self) -> np.ndarray:
        """``packed_index(n)`` of the Hessian state ((0, 0) when it is off)."""
        return self._idx

"""Broyden's rank-one secant update, and the base shared by the secant-pair estimators.

Every estimator of this module, :mod:`dmfftc.estimator.kalman` and
:mod:`dmfftc.estimator.rls` learns from the same data pair as DS-I (see
:mod:`dmfftc.estimator.zeroing`): at control instant k the measured motion over
the last gap,

.. math:: \\Delta\\theta_k = \\theta_k - \\theta_{k-1}\\ \\text{[rad]}, \\qquad
          \\Delta r_k = r_{e,k} - r_{e,k-1}\\ \\text{[m]},

which satisfies ``Δr_k = J Δθ_k + O(‖Δθ_k‖²)`` for the true Jacobian ``J``
(m×n, [m/rad]) near ``θ_k``. Only measurements enter; the sampling gap φ only
sets the dead band (and, for the Kalman filter, the process noise).

Broyden's update (the "good" Broyden method, as used in uncalibrated visual
servoing) moves ``Ĵ`` the least, in the Frobenius norm, towards the secant
condition ``Ĵ Δθ = Δr``:

.. math:: \\hat J_{k+1} = \\hat J_k + \\gamma\\,
          \\frac{(\\Delta r_k - \\hat J_k \\Delta\\theta_k)\\,\\Delta\\theta_k^T}
               {\\Delta\\theta_k^T \\Delta\\theta_k}, \\qquad 0 < \\gamma \\le 1 .

Along the motion the one-step prediction error ``Δr − ĴΔθ`` shrinks by
``1 − γ`` per step; directions orthogonal to ``Δθ_k`` are left untouched (so a
locked joint's column never changes). Under persistent excitation (the
``Δθ_k`` keep spanning ℝⁿ) the estimate converges to a fixed linear map.

Equivalence: with ``γ = μ2 φ`` this is exactly DS-I without its acceleration
term (``ZeroingEstimator(order=1, feedforward=False)``), because the φ's of
``θ̇ = Δθ/φ`` and ``ṙ = Δr/φ`` cancel. That is what ``mu2`` means here.

θ̇ → 0: the update divides by ``‖Δθ‖²``; it is skipped when
``‖Δθ_k‖/φ < min_speed`` [rad/s] (default 1e-5 rad/s, as DS-I/DS-II), so a robot
at rest, or one that only jitters, leaves the estimate exactly where it was.
A non-finite sample is ignored altogether (the previous measurement is kept, so
the next pair spans two gaps, for which ``Δr = JΔθ`` holds just as well).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numba import njit

from dmfftc.errors import ConfigError, MeasurementError
from dmfftc.estimator.base import Estimator

__all__ = [
    "BroydenEstimator",
    "SecantEstimator",
    "as_number",
    "broyden_update",
    "check_dt_min_speed",
    "secant_pair",
]


# Hand-written on purpose (issue 12): this update runs inside compiled (numba) loops (the
# fast engine, once per control step), where scipy or filterpy cannot be called.
@njit(cache=True)
def secant_pair(
    theta: np.ndarray,
    r: np.ndarray,
    prev_theta: np.ndarray,
    prev_r: np.ndarray,
    dtheta: np.ndarray,
    dr: np.ndarray,
) -> float:
    """Form the pair ``(Δθ, Δr)`` and advance the stored measurement, in place.

    Args:
        theta, r: new measurement (n,) [rad], (m,) [m].
        prev_theta, prev_r: previous measurement; overwritten by the new one.
        dtheta, dr: receive ``Δθ = θ − θ_prev`` (n,) and ``Δr = r − r_prev`` (m,).

    Returns:
        ``‖Δθ‖²`` [rad²], or ``-1.0`` when the pair is not finite; then nothing
        is changed (the previous measurement stays the reference).
    """
    n = theta.shape[0]
    m = r.shape[0]
    ss = 0.0
    for j in range(n):
        d = theta[j] - prev_theta[j]
        dtheta[j] = d
        ss += d * d
    rr = 0.0
    for i in range(m):
        d = r[i] - prev_r[i]
        dr[i] = d
        rr += d * d
    if not (math.isfinite(ss) and math.isfinite(rr)):
        return -1.0
    for j in range(n):
        prev_theta[j] = theta[j]
    for i in range(m):
        prev_r[i] = r[i]
    return ss


@njit(cache=True)
def broyden_update(
    theta: np.ndarray,
    r: np.ndarray,
    prev_theta: np.ndarray,
    prev_r: np.ndarray,
    dtheta: np.ndarray,
    dr: np.ndarray,
    J: np.ndarray,
    gain: float,
    min_step: float,
) -> int:
    """One Broyden step ``Ĵ += γ (Δr − ĴΔθ) Δθᵀ / ‖Δθ‖²``, in place, O(mn), no allocation.

    Args:
        theta, r: new measurement (n,) [rad], (m,) [m].
        prev_theta, prev_r: previous measurement (updated in place).
        dtheta, dr: scratch (n,), (m,).
        J: the estimate (m, n) [m/rad], updated in place.
        gain: γ ∈ (0, 1].
        min_step: dead band ``min_speed · φ`` [rad] on ‖Δθ‖.

    Returns:
        1 when ``J`` was updated, 0 in the dead band, -1 for a non-finite sample.
    """
    ss = secant_pair(theta, r, prev_theta, prev_r, dtheta, dr)
    if ss < 0.0:
        return -1
    if ss == 0.0 or ss < min_step * min_step:
        return 0
    m, n = J.shape
    for i in range(m):
        e = dr[i]
        for j in range(n):
            e -= J[i, j] * dtheta[j]
        g = gain * e / ss
        for j in range(n):
            J[i, j] += g * dtheta[j]
    return 1


def as_number(value: Any, field: str) -> float:
    """``float(value)``, or a ConfigError naming ``field`` when it is not a number."""
    if isinstance(value, bool):
        raise ConfigError(f"{field} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{field} must be a number, got {value!r}") from None


def check_dt_min_speed(dt: float, min_speed: float) -> tuple[float, float]:
    """Validate the sampling gap φ [s] and the dead band [rad/s] (ConfigError otherwise)."""
    dt = as_number(dt, "dt")
    min_speed = as_number(min_speed, "estimator.min_speed")
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt must be > 0 [s], got {dt}")
    if not (math.isfinite(min_speed) and min_speed >= 0):
        raise ConfigError(f"estimator.min_speed must be >= 0 [rad/s], got {min_speed}")
    return float(dt), float(min_speed)


class SecantEstimator(Estimator):
    """Common state of the estimators that learn from the pair ``(Δθ_k, Δr_k)``.

    Holds the estimate ``J`` (m×n), the previous measurement and the scratch
    vectors of the kernels; subclasses add their own state in :meth:`_allocate`
    and implement :meth:`update`.

    Args:
        dt: sampling gap φ [s].
        min_speed: dead band on the measured joint speed ``‖Δθ‖/φ`` [rad/s].
    """

    name: ClassVar[str] = "secant"

    def __init__(self, dt: float, min_speed: float) -> None:
        self.dt, self.min_speed = check_dt_min_speed(dt, min_speed)
        self._min_step = self.min_speed * self.dt
        self._J = np.zeros((0, 0))
        self._theta = np.zeros(0)
        self._r = np.zeros(0)
        self._dtheta = np.zeros(0)
        self._dr = np.zeros(0)

    def _allocate(self, m: int, n: int) -> None:
        """Allocate (and initialise) the subclass's state for an m×n estimate."""

    def reset(self, J0: np.ndarray, theta0: np.ndarray, r0: np.ndarray) -> None:
        J0 = np.asarray(J0, dtype=float)
        if J0.ndim != 2 or J0.size == 0 or not np.isfinite(J0).all():
            raise ConfigError(
                f"J0 must be a finite, non-empty m×n matrix [m/rad], got shape {J0.shape}"
            )
        m, n = J0.shape
        self._J = J0.copy()
        self._theta = np.zeros(n)
        self._r = np.zeros(m)
        self._dtheta = np.zeros(n)
        self._dr = np.zeros(m)
        self._allocate(m, n)
        self.restart_differences(theta0, r0)

    def restart_differences(self, theta: np.ndarray, r_e: np.ndarray) -> None:
        """Take ``(theta, r_e)`` as the new reference; ``J`` and its statistics are kept."""
        theta = np.asarray(theta, dtype=float)
        r_e = np.asarray(r_e, dtype=float)
        if theta.shape != self._theta.shape or r_e.shape != self._r.shape:
            raise MeasurementError(
                f"measurement must have {self._theta.shape[0]} joint angles and "
                f"{self._r.shape[0]} position entries, got {theta.shape} and {r_e.shape}"
            )
        if not (np.isfinite(theta).all() and np.isfinite(r_e).all()):
            raise MeasurementError("restart_differences needs a finite measurement")
        self._theta[:] = theta
        self._r[:] = r_e

    def _check(self, theta: np.ndarray, r_e: np.ndarray) -> None:
        """Type and shape check before a kernel call (the kernels do not bounds-check, and
        numba would compile a new kernel, or fail, for another dtype)."""
        for name, a in (("joint angles", theta), ("position", r_e)):
            if not (isinstance(a, np.ndarray) and a.dtype == np.float64):
                raise MeasurementError(
                    f"measurement {name} must be a float64 numpy array "
                    f"(np.asarray(x, dtype=float)), got {type(a).__name__}"
                    + (f" of {a.dtype}" if isinstance(a, np.ndarray) else "")
                )
        if theta.shape != self._theta.shape or r_e.shape != self._r.shape:
            raise MeasurementError(
                f"measurement must have {self._theta.shape[0]} joint angles and "
                f"{self._r.shape[0]} position entries, got {theta.shape} and {r_e.shape}"
            )

    @property
    def J(self) -> np.ndarray:
        return self._J


class BroydenEstimator(SecantEstimator):
    """Broyden's rank-one secant update with gain γ.

    Args:
        dt: sampling gap φ [s].
        gain: γ ∈ (0, 1] (dimensionless). Default 0.1: the error along the motion
            decays as ``(1 − γ)^k``, a time constant of φ/γ = 10 ms at φ = 1 ms, the
            same as the paper's μ2 = 100 s⁻¹, while each step's measurement error
            (noise, the ``O(‖Δθ‖²)`` curvature term) is averaged over about 1/γ = 10
            pairs instead of entering ``Ĵ`` in full (γ = 1, the textbook secant step).
        mu2: alternative to ``gain``: the paper's rate μ2 [1/s], ``γ = μ2 φ``, which
            must lie in (0, 1]. This is DS-I's update without the acceleration term.
        min_speed: dead band on ``‖Δθ‖/φ`` [rad/s].

    Raises:
        ConfigError: an option is out of range, or both ``gain`` and ``mu2`` are given.
    """

    name: ClassVar[str] = "broyden"

    def __init__(
        self,
        dt: float,
        gain: float | None = None,
        mu2: float | None = None,
        min_speed: float = 1e-5,
    ) -> None:
        super().__init__(dt, min_speed)
        if gain is not None and mu2 is not None:
            raise ConfigError(
                "estimator 'broyden': give either gain or mu2 (gain = mu2 * dt), not both"
            )
        if mu2 is not None:
            mu2 = as_number(mu2, "estimator.mu2")
            if not (math.isfinite(mu2) and 0.0 < mu2 * self.dt <= 1.0):
                raise ConfigError(
                    f"estimator.mu2 must be in (0, 1/dt] = (0, {1.0 / self.dt:g}] "
                    f"[1/s] for broyden (gain = mu2 * dt <= 1), got {mu2}"
                )
            gain = mu2 * self.dt
        gain = 0.1 if gain is None else as_number(gain, "estimator.gain")
        if not (math.isfinite(gain) and 0.0 < gain <= 1.0):
            raise ConfigError(f"estimator.gain must be in (0, 1], got {gain}")
        self.gain = gain

    def update(self, theta: np.ndarray, r_e: np.ndarray) -> np.ndarray:
        self._check(theta, r_e)
        broyden_update(
            theta,
            r_e,
            self._theta,
            self._r,
            self._dtheta,
            self._dr,
            self._J,
            self.gain,
            self._min_step,
        )
        return self._J

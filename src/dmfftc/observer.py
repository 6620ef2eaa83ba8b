"""The discrete joint-state observer of Sec. V.

Reading of Sec. V (docs/observer.md gives it equation by equation): joint ``i``
executes a fraction ``σ_i`` of the velocity it is commanded, so the measured joint
angles ``θ_r`` obey (Eqs. (55)–(57), ``Λ = diag(σ_i)`` restricted to the n joints)

.. math:: \\dot\\theta_r = \\Lambda\\, \\dot\\theta_{\\mathrm{cmd}},

with ``σ_i = 1`` healthy, ``0`` locked, in between degraded. ``θ̇_cmd`` is the primal
part of the controller's primal–dual vector ``y`` (what the joints are told). The
observer of Eq. (58) predicts the joint angles with its estimate ``Λ̂`` and corrects
the prediction with the measurement,

.. math:: \\dot{\\hat\\theta} = \\hat\\Lambda \\dot\\theta_{\\mathrm{cmd}}
          - k_1(\\hat\\theta - \\theta_r),
          \\qquad \\dot{\\hat\\sigma}_i = -k_1 k_2\\, \\dot\\theta_{\\mathrm{cmd},i}\\,
          \\tilde y_i / m_i^2,

so that the distance variables ``ỹ = θ̂ − θ_r`` [rad] and ``Λ̃ = Λ − Λ̂`` obey Eq. (60),
``ỹ̇ = −Λ̃ θ̇_cmd − k1 ỹ``, ``Λ̃̇ = k2 diag(θ̇_cmd) ỹ`` (normalised). The sign of the
printed adaptation law in Eq. (58) and the missing minus sign of Eq. (61) are read
as typos: as printed the error system has a positive eigenvalue. The normaliser
``m_i² = max(E_i, θ̇_cmd,i²)`` (``E_i``: the mean-square command of the last ``1/μ3``
seconds) makes ``k2`` the adaptation rate [1/s] whatever the joint's speed, as the
pseudo-inverse ``θ̇⁺`` does in Eq. (37); with the paper's gains (k1 = 200, k2 = 100)
the linearised error dynamics ``s² + k1 s + k1 k2`` have ``ω_n = 141 rad/s`` and damping
``1/√2``.

Discretisation (Eqs. (61)–(66)): Euler for the first two steps, then the Taylor–Zhang
step ``x_{k+1} = 3/2 x_k − x_{k−1} + 1/2 x_{k−2} + φ ẋ_k`` for ``ỹ`` (driven by the
measured velocity ``θ̇_r,k = (θ_k − θ_{k−1})/φ``) and for ``σ̂`` (``Λ̃`` and ``Λ̂`` differ
by the constant ``Λ``, which the three-step formula carries through exactly).

Persistent excitation: ``σ_i`` is only observable while joint ``i`` is driven. ``σ̂_i``
is frozen (its history collapsed) whenever the command is zero or the RMS command
``√E_i`` is below ``min_command`` [rad/s]; by default ``min_command`` is where the
estimate's noise standard deviation, predicted from ``noise_std``, reaches 0.15.

The decision rule on top of ``σ̂`` is :class:`dmfftc.detector.FaultDetector`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dmfftc.errors import ConfigError, MeasurementError
from dmfftc.observer_kernel import error_system, observer_update
from dmfftc.validation import positive

__all__ = ["JointStateObserver", "observer_update"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Smallest default excitation threshold [rad/s] (noise-free measurements).
MIN_COMMAND_FLOOR = 1e-4
#: Predicted standard deviation of ``σ̂`` at the default excitation threshold.
SIGMA_STD_AT_GATE = 0.15


def _readonly(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


class JointStateObserver:
    """The discrete joint-state observer of Sec. V, Eqs. (54)–(66), one per robot.

    Args:
        n_joints: n.
        dt: sampling gap φ [s].
        mu3: rate [1/s] of the excitation filter ``E`` (mean-square command over about
            ``1/μ3`` s), used for the persistent-excitation gate and the normaliser.
            The paper's μ3 is the gain of the primal–dual network of Eq. (54); in dmfftc
            that network is the controller's discrete QP solver, which hands the observer
            its command directly (docs/observer.md). ``μ3 φ`` must be ≤ 1.
        k1: innovation gain k1 [1/s] of Eq. (58): ỹ decays at this rate.
        k2: adaptation rate k2 [1/s] of Eq. (58) (normalised, see the module docstring).
        order: 1 (Euler, DS-I style) or 2 (Euler for k ≤ 2, then Taylor–Zhang; DS-II,
            the paper's Eqs. (62)–(66)).
        noise_std: standard deviation of the joint-angle measurement noise [rad]; sets
            the default ``min_command``.
        min_command: excitation threshold [rad/s]: σ̂_i is held while the RMS command
            of joint i is below it. Default: ``max(1e-4, noise_gain · noise_std / 0.15)``,
            the speed at which σ̂'s predicted noise standard deviation is 0.15.
        sigma0: initial σ̂ (1: all joints assumed healthy, as the paper's A = 0).
        sigma_bounds: projection bounds ``(lo, hi)`` of σ̂, with ``lo < sigma0 < hi``.

    Raises:
        ConfigError: an argument is out of range, or the gains make the discrete error
            system unstable at this ``dt``.
    """

    def __init__(
        self,
        n_joints: int,
        dt: float,
        mu3: float = 100.0,
        k1: float = 200.0,
        k2: float = 100.0,
        *,
        order: int = 2,
        noise_std: float = 0.0,
        min_command: float | None = None,
        sigma0: float = 1.0,
        sigma_bounds: tuple[float, float] = (-0.5, 1.5),
    ) -> None:
        if (
            isinstance(n_joints, bool)
            or not isinstance(n_joints, (int, np.integer))
            or n_joints < 1
        ):
            raise ConfigError(f"observer.n_joints must be an integer >= 1, got {n_joints!r}")
        self.n = int(n_joints)
        self.dt = positive(dt, "observer.dt", "s")
        self.mu3 = positive(mu3, "observer.mu3", "1/s")
        if self.mu3 * self.dt > 1.0:
            raise ConfigError(
                f"observer.mu3 * dt = {self.mu3 * self.dt:g} must be <= 1; lower mu3 or dt"
            )
        self.k1 = positive(k1, "observer.k1", "1/s")
        self.k2 = positive(k2, "observer.k2", "1/s")
        if isinstance(order, bool) or order not in (1, 2):
            raise ConfigError(
                f"observer.order must be 1 (Euler) or 2 (Taylor-Zhang), got {order!r}"
            )
        self.order = int(order)
        try:
            ns = float(noise_std)
        except (TypeError, ValueError):
            ns = math.nan
        if not (math.isfinite(ns) and ns >= 0):
            raise ConfigError(
                f"observer.noise_std must be a finite number >= 0 [rad], got {noise_std!r}"
            )
        self.noise_std = ns
        try:
            lo, hi = (float(v) for v in sigma_bounds)
        except (TypeError, ValueError):
            raise ConfigError(
                f"observer.sigma_bounds must be two numbers (lo, hi), got {sigma_bounds!r}"
            ) from None
        try:
            s0 = float(sigma0)
        except (TypeError, ValueError):
            s0 = math.nan
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < s0 < hi):
            raise ConfigError(
                f"observer.sigma_bounds must be finite with lo < sigma0 < hi, "
                f"got {sigma_bounds!r} and sigma0 = {sigma0!r}"
            )
        self.sigma0 = s0
        self.sigma_bounds = (lo, hi)
        A, b = error_system(self.order, self.dt, self.k1, self.k2)
        rho = float(np.max(np.abs(np.linalg.eigvals(A))))
        if not rho < 1.0 - 1e-9:
            raise ConfigError(
                f"observer gains k1 = {self.k1:g}, k2 = {self.k2:g} [1/s] make the order-"
                f"{self.order} error system unstable at dt = {self.dt:g} s (spectral radius "
                f"{rho:.4f}); lower k1, k2 or dt"
            )
        self.spectral_radius = rho
        self.noise_gain = self._noise_gain(A, b)
        if min_command is None:
            self.min_command = max(
                MIN_COMMAND_FLOOR, self.noise_gain * self.noise_std / SIGMA_STD_AT_GATE
            )
        else:
            self.min_command = positive(min_command, "observer.min_command", "rad/s")
        self._theta_prev = np.zeros(self.n)
        self._Y = np.zeros((3, self.n))
        self._S = np.full((3, self.n), self.sigma0)
        self._E = np.zeros(self.n)
        self._excited = np.zeros(self.n, dtype=bool)
        self._k = 0
        self._have_prev = False
        self.steps = 0
        self.rejected_measurements = 0

    @staticmethod
    def _noise_gain(A: FloatArray, b: FloatArray) -> float:
        """``g`` [1/s] with ``std(σ̂) = g · noise_std / |θ̇_cmd|`` in steady state.

        The stationary covariance ``Σ_k A^k b bᵀ A^kᵀ`` by doubling.
        """
        P = np.outer(b, b)
        M = A.copy()
        for _ in range(40):
            P = P + M @ P @ M.T
            M = M @ M
            if not np.any(M):
                break
        return float(math.sqrt(max(P[3, 3], 0.0)))

    def predicted_sigma_std(self, speed: float) -> float:
        """Predicted standard deviation of σ̂ for a joint commanded at ``speed`` [rad/s].

        From the linearised error system and ``noise_std``; ``inf`` at zero speed.
        """
        s = abs(float(speed))
        return math.inf if s == 0.0 else self.noise_gain * self.noise_std / s

    def reset(self, theta0: ArrayLike | None = None) -> None:
        """Start again: σ̂ = ``sigma0``, ỹ = 0, no excitation.

        Args:
            theta0: the current measured joint angles [rad]; without it the first
                :meth:`update` only records its measurement.
        """
        self._Y[:] = 0.0
        self._S[:] = self.sigma0
        self._E[:] = 0.0
        self._excited[:] = False
        self._k = 0
        self.steps = 0
        self.rejected_measurements = 0
        self._have_prev = False
        if theta0 is not None:
            th = self._vector(theta0, "theta0")
            if not np.isfinite(th).all():
                raise MeasurementError(f"observer: theta0 must be finite [rad], got {th.tolist()}")
            self._theta_prev[:] = th
            self._have_prev = True

    def reset_joint(self, i: int) -> None:
        """Start joint ``i`` (0-based) again from σ̂ = ``sigma0`` and ỹ = 0 (all history)."""
        self.set_sigma(i, self.sigma0)

    def set_sigma(self, i: int, value: float) -> None:
        """Set σ̂ of joint ``i`` (0-based) to ``value`` with ỹ = 0 (all history)."""
        self._Y[:, i] = 0.0
        self._S[:, i] = value

    def _vector(self, value: ArrayLike, name: str) -> FloatArray:
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise MeasurementError(
                f"observer: {name} must be {self.n} numbers, got {value!r}"
            ) from None
        if a.shape != (self.n,):
            raise MeasurementError(f"observer: {name} must have shape ({self.n},), got {a.shape}")
        return a

    def update(self, theta_measured: ArrayLike, command_previous: ArrayLike) -> FloatArray:
        """Take the measurement of this instant and return σ̂ (a copy, shape (n,)).

        Args:
            theta_measured: joint angles θ_r,k measured now [rad].
            command_previous: the joint-velocity command [rad/s] the joints were given
                over the gap that just ended (``[t_{k−1}, t_k)``), probes included.

        A non-finite measurement is rejected (counted in ``rejected_measurements``): the
        estimate is held and the differences restart at the next good sample.

        Raises:
            MeasurementError: wrong shapes, or a non-finite command.
        """
        theta = self._vector(theta_measured, "theta_measured")
        cmd = self._vector(command_previous, "command_previous")
        if not np.isfinite(cmd).all():
            raise MeasurementError(
                f"observer: command_previous must be finite [rad/s], got {cmd.tolist()}"
            )
        self.steps += 1
        if not np.isfinite(theta).all():
            self.rejected_measurements += 1
            self._have_prev = False
            self._excited[:] = False
            return self._S[0].copy()
        if not self._have_prev:  # first sample, or after a rejected one: restart
            self._theta_prev[:] = theta
            self._have_prev = True
            self._Y[1:] = self._Y[0]
            self._S[1:] = self._S[0]
            self._excited[:] = False
            self._k = 0
            return self._S[0].copy()
        self._k = observer_update(
            theta,
            cmd,
            self._theta_prev,
            self._Y,
            self._S,
            self._E,
            self._excited,
            self._k,
            self.order,
            self.dt,
            self.mu3,
            self.k1,
            self.k2,
            self.min_command,
            self.sigma_bounds[0],
            self.sigma_bounds[1],
        )
        return self._S[0].copy()

    @property
    def sigma_hat(self) -> FloatArray:
        """diag(Λ̂): the estimated effectiveness per joint (read-only view)."""
        return _readonly(self._S[0])

    @property
    def y_tilde(self) -> FloatArray:
        """The distance variable ỹ_r = θ̂ − θ_r [rad] of Eqs. (59)–(63) (read-only view)."""
        return _readonly(self._Y[0])

    @property
    def lambda_tilde(self) -> FloatArray:
        """diag(Λ̃) = 1 − σ̂: the distance of Λ̂ from the healthy Λ = I (read-only).

        This is Eq. (59)'s ``Λ − Λ̂`` under the hypothesis the observer tests (all joints
        healthy): zero while they are, away from zero for a faulty joint. With the true
        ``σ`` known (simulation), ``σ − σ̂`` is the other reading.
        """
        return _readonly(1.0 - self._S[0])

    @property
    def theta_hat(self) -> FloatArray:
        """The observer's joint-angle estimate ŷ_r = θ̂ = θ_r + ỹ [rad] (a new array)."""
        return self._theta_prev + self._Y[0]

    @property
    def excited(self) -> BoolArray:
        """Joints whose σ̂ was adapted at the last update (read-only view)."""
        return _readonly(self._excited)

    @property
    def excitation(self) -> FloatArray:
        """RMS command √E over the last ≈ 1/μ3 s [rad/s] (a new array)."""
        return np.sqrt(self._E)

"""One Kalman filter over the end-effector position and the Jacobian (``fused``).

The secant estimators difference two noisy positions; this one never does. Its state
is ``x = [p; vec(J)]``: ``p`` [m] the end-effector position at the *measured* joint
angles and ``J`` [m/rad] the Jacobian. The encoder increments ``Δθ`` drive it
(``p ← p + J Δθ``, Eq. (F1)), every new camera frame corrects it (Eqs. (F3)–(F5)), at
the camera's own rate: a frame is new when :attr:`Measurement.position_t` changed.
A late frame (``position_t`` earlier than ``t``) is applied at the instant it was
taken, and the encoder increments since then are replayed (Eq. (F6)). The
controller tracks the fused position :attr:`FusedEstimator.position`.

Encoder noise σθ: the increments are noisy, but the noise of a difference of two
readings does not accumulate (``Σ Δθ`` telescopes), so the filter does not treat it
as a random walk. With ``p = f(θ_measured)`` the propagation is exact and the encoder
noise appears once, in the camera residual ``y = p − J e + v``, as white measurement
noise ``σθ² J Jᵀ`` (docs/estimators.md, "fused"). With the commands known
(:meth:`FusedEstimator.commanded`) the joint-angle filter of
:mod:`dmfftc.estimator.joint_filter` (Eq. (F0)) replaces the readings by θ̂, which removes
the errors-in-variables bias of Ĵ. Noise levels come from the declared sensors
(:func:`~dmfftc.estimator.fused_defaults.sensor_options`); the compiled steps are in
:mod:`dmfftc.estimator.fused_kernels`.
``structure = "revolute"`` predicts ``J`` as a revolute chain's Jacobian with learnt joint
axes (Eqs. (F8)–(F10), :mod:`dmfftc.estimator.revolute`).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from dmfftc.errors import ConfigError, MeasurementError
from dmfftc.estimator.base import Estimator
from dmfftc.estimator.broyden import as_number
from dmfftc.estimator.fused_axis import axis_correct, axis_dense, axis_predict, axis_reset
from dmfftc.estimator.fused_kernels import (
    fused_correct,
    fused_predict,
    fused_predict_hessian,
    hessian_noise,
)
from dmfftc.estimator.joint_filter import JointAngleFilter
from dmfftc.estimator.revolute import revolute_predict
from dmfftc.plant.base import Measurement

__all__ = ["FusedEstimator"]

#: Variance floor [m²] added to σr² so that S stays positive definite on ideal sensors.
R_FLOOR = 1e-18
#: Time constant [s] of the running mean of ‖Δθ‖² that sets the Jacobian drift.
MOTION_TAU = 0.02
_TIME_TOL = 1e-9


def _number(value: Any, field: str, unit: str, positive: bool = False) -> float:
    v = as_number(value, f"estimator.{field}")
    if not (math.isfinite(v) and (v > 0 if positive else v >= 0)):
        rel = ">" if positive else ">="
        msg = f"estimator.{field} must be a finite number {rel} 0 [{unit}], got {value}"
        raise ConfigError(msg)
    return v


class FusedEstimator(Estimator):
    """Kalman filter on ``[p; vec(J)]``, driven by encoder increments, corrected by frames.

    Args:
        dt: sampling gap φ [s].
        position_noise: camera noise σr per coordinate [m].
        joint_noise: encoder noise σθ per joint [rad].
        drift: Jacobian drift along the motion [m/rad^1.5]: each entry of ``J`` gains the
            variance ``drift² · ℓ`` over a step that moves the joints by ``ℓ`` [rad]
            (a random walk along the path). Default 0.003; 3e-4 with
            ``structure = "revolute"``, which predicts how ``J`` changes.
        position_drift: unmodelled motion of ``p`` [m/√s] (``q = position_drift² φ``).
        p0: initial variance of each entry of ``J0`` [(m/rad)²].
        p_position: initial variance of each entry of ``p`` [m²] (default ``σr² + 1e-8``).
        p_max: largest variance of a Jacobian entry [(m/rad)²] (>= p0).
        history: how far back a late frame may be replayed [s] (0: one step).
        drift_rate: > 0 adds the drift ``D = dJ/dt`` [m/rad/s] to the state, a random
            walk of intensity ``drift_rate²`` [(m/rad/s)²/s] (``J ← J + φ D``); 0: none.
            Default 0.01; 0 with ``structure = "revolute"`` (which needs 0).
        p_rate: initial variance of each entry of ``D`` [(m/rad/s)²] (default 0.01:
            ∂J/∂θ ≈ 0.5 m/rad² at joint speeds of ~0.2 rad/s).
        joint_slip: with encoder noise and the commands known (:meth:`commanded`), the
            joint-angle filter's process noise per step is ``(joint_slip · φ|u_j|)²``
            [rad²] (the fraction of a commanded move the joint may miss, Eq. (F0)).
        track: what :attr:`position` is: ``"filter"`` the posterior ``r̂`` (Eq. (F5));
            ``"frame"`` the newest frame carried to now through the encoders and ``Ĵ``
            (Eq. (F7): white camera noise the loop then averages, for a slow camera whose
            filter error is too correlated for the loop to attenuate).
        frame_weight: with ``track = "frame"``, the share ``w`` in [0, 1] of the frame's
            offset from the posterior that is tracked (Eq. (F7): ``r̂ = p̂ + w (y − p̂⁺)``;
            1: the frame itself, 0: the posterior).
        hessian: > 0 adds the Hessian ``H = ∂J/∂θ`` [m/rad²] to the state (symmetric,
            ``J ← J + H[Δθ]``, Eq. (F1h)), a random walk along the motion of intensity
            ``hessian²`` [(m/rad²)²/rad] like ``drift``; it replaces ``D`` (needs
            ``drift_rate = 0``). 0: none (N = m + m·n(1 + n) otherwise).
        p_hessian: initial variance of each entry of ``H`` [(m/rad²)²] (default 0.1).
        structure: ``"none"`` (default) or ``"revolute"``: the Jacobian follows the motion
            as the Jacobian of a serial chain of revolute joints numbered base to tip
            (Eqs. (F8)–(F10), :mod:`dmfftc.estimator.revolute`), with the joint axes as
            filter states learnt from the frames (3-D position task only; it replaces
            ``D``: ``drift_rate`` defaults to 0 and must stay 0, ``drift`` to 3e-4).
        axis_noise: with ``structure = "revolute"``, each axis entry gains the variance
            ``axis_noise² · ℓ`` over a step that moves the joints by ``ℓ`` [rad] [1/√rad].
        p_axis: with ``structure = "revolute"``, initial variance of each axis entry (the
            prior mean is 0: no guess of the axes) [1].

    Attributes:
        stale_frames: frames older than the replay window (ignored).
        rejected_frames: frames the filter could not use (non-finite, S not definite).
        nis: normalised innovation of the last frame (χ²_m when the model holds).
    """

    name: ClassVar[str] = "fused"

    def __init__(
        self,
        dt: float,
        position_noise: float = 0.0,
        joint_noise: float = 0.0,
        drift: float | None = None,
        position_drift: float = 1e-6,
        p0: float = 1e-6,
        p_position: float | None = None,
        p_max: float = 1.0,
        history: float = 0.0,
        drift_rate: float | None = None,
        p_rate: float = 0.01,
        joint_slip: float = 0.02,
        track: str = "filter",
        hessian: float = 0.0,
        p_hessian: float = 0.1,
        frame_weight: float = 1.0,
        structure: str = "none",
        axis_noise: float = 0.01,
        p_axis: float = 0.3,
    ) -> None:
        if structure not in ("none", "revolute"):
            raise ConfigError(
                f'estimator.structure must be "none" or "revolute", got {structure!r}'
            )
        rev = structure == "revolute"
        if drift is None:
            drift = 3e-4 if rev else 0.003
        if drift_rate is None:
            drift_rate = 0.0 if rev else 0.01
        self.dt = _number(dt, "dt", "s", positive=True)
        self.sigma_r = _number(position_noise, "position_noise", "m")
        self.sigma_theta = _number(joint_noise, "joint_noise", "rad")
        self.drift = _number(drift, "drift", "m/rad^1.5")
        self.position_drift = _number(position_drift, "position_drift", "m/√s")
        self.p0 = _number(p0, "p0", "(m/rad)²", positive=True)
        self.p_max = _number(p_max, "p_max", "(m/rad)²", positive=True)
        if self.p0 > self.p_max:
            raise ConfigError(
                f"estimator.p0 ({self.p0:g}) must be <= estimator.p_max ({self.p_max:g}) [(m/rad)²]"
            )
        pp = self.sigma_r**2 + 1e-8 if p_position is None else p_position
        self.p_position = _number(pp, "p_position", "m²", positive=True)
        self.history = _number(history, "history", "s")
        self.drift_rate = _number(drift_rate, "drift_rate", "m/rad/s^1.5")
        self.p_rate = _number(p_rate, "p_rate", "(m/rad/s)²", positive=True)
        self.joint_slip = _number(joint_slip, "joint_slip", "1")
        if track not in ("filter", "frame"):
            raise ConfigError(f'estimator.track must be "filter" or "frame", got {track!r}')
        self.track = track
        self.frame_weight = _number(frame_weight, "frame_weight", "1")
        if self.frame_weight > 1.0:
            raise ConfigError(f"estimator.frame_weight must be in [0, 1], got {frame_weight}")
        self.hessian = _number(hessian, "hessian", "m/rad^2.5")
        self.p_hessian = _number(p_hessian, "p_hessian", "(m/rad²)²", positive=True)
        if self.hessian > 0 and self.drift_rate > 0:
            raise ConfigError(
                "estimator.hessian > 0 replaces the drift state D: set estimator.drift_rate = 0 "
                f"(got drift_rate = {self.drift_rate:g})"
            )
        self.structure = structure
        self._rev = rev
        self.axis_noise = _number(axis_noise, "axis_noise", "1/√rad")
        self.p_axis = _number(p_axis, "p_axis", "1", positive=True)
        if rev and (self.hessian > 0 or self.drift_rate > 0):
            raise ConfigError(
                'estimator.structure = "revolute" replaces the drift and Hessian states: set '
                f"estimator.drift_rate = 0 and hessian = 0 (got {self.drift_rate:g}, "
                f"{self.hessian:g})"
            )
        self._track_frame = track == "frame"
        self._len = max(2, math.ceil(self.history / self.dt - 1e-9) + 3)
        self._r_var = self.sigma_r**2 + R_FLOOR
        self._theta_var = self.sigma_theta**2
        self._alpha = 1.0 - math.exp(-self.dt / MOTION_TAU)
        self.m = self.n = 0
        self._x = np.zeros(0)
        self._P = np.zeros((0, 0))
        self._axis = False
        self._J = np.zeros((0, 0))
        self._rhat = np.zeros(0)
        self.stale_frames = 0
        self.rejected_frames = 0
        self.nis = math.nan

    # ------------------------------------------------------------------ state
    def reset(self, J0: np.ndarray, theta0: np.ndarray, r0: np.ndarray) -> None:
        J0 = np.asarray(J0, dtype=float)
        theta0 = np.asarray(theta0, dtype=float)
        r0 = np.asarray(r0, dtype=float)
        if J0.ndim != 2 or J0.size == 0 or not np.isfinite(J0).all():
            raise ConfigError(f"J0 must be a finite, non-empty m×n matrix [m/rad], got {J0.shape}")
        m, n = J0.shape
        if theta0.shape != (n,) or r0.shape != (m,):
            raise MeasurementError(
                f"the start measurement must have {n} joint angles and {m} position "
                f"entries, got {theta0.shape} and {r0.shape}"
            )
        if not (np.isfinite(theta0).all() and np.isfinite(r0).all()):
            raise MeasurementError("the start measurement must be finite")
        if self._rev and m != 3:
            raise ConfigError(
                f'estimator.structure = "revolute" needs the 3-D position task (m = 3), got m = {m}'
            )
        self.m, self.n = m, n
        rate = self.drift_rate > 0
        hess = self.hessian > 0
        # encoder noise enters as camera noise σθ²ĴĴᵀ, not as a state (see fused_correct)
        N = (
            m
            + (2 if rate else 1) * m * n
            + (m * n * n if hess else 0)
            + (3 * n if self._rev else 0)
        )
        diag = [np.full(m, self.p_position), np.full(m * n, self.p0)]
        if rate:
            diag.append(np.full(m * n, self.p_rate))
        if hess:
            diag.append(np.zeros(m * n * n))
        if self._rev:  # the axes: prior mean 0, variance p_axis (Eq. (F10))
            diag.append(np.full(3 * n, self.p_axis))
            self._F = np.zeros((N, N))
            self._G = np.zeros((N, N))  # scratch of revolute_predict: F P
            self._w = np.zeros((n, 3))
            self._s = np.zeros((n, 3))
        # σθ = 0, no Hessian or axis state: the covariance stays I_m ⊗ P_axis (fused_axis)
        self._axis = self._theta_var == 0.0 and not hess and not self._rev
        if self._axis:
            self._P = np.zeros((N // m, N // m))
            axis_reset(self._P, n, self.p_position, self.p0, self.p_rate)
        else:
            self._P = np.diag(np.concatenate(diag))
        if hess:  # a symmetric prior of H (Eq. (F2h))
            hessian_noise(self._P, m, n, self.p_hessian)
        self._x = np.zeros(N)
        self._x[:m] = r0
        self._x[m : m + m * n] = J0.ravel()
        self._rate = rate
        self._hess = hess
        self._h = np.zeros(n)
        self._J = self._x[m : m + m * n].reshape(m, n)  # a view: always the current estimate
        self._rhat = r0.copy()
        self._offset = np.zeros(m)  # "frame": newest frame minus the posterior then [m]
        self._theta = theta0.copy()
        self._r0 = r0.copy()
        self._last_pt: float | None = None
        self._first = True
        self._t = 0.0
        self._motion2 = 0.0
        L = self._len
        self._T = np.full(L, -math.inf)
        self._X = np.zeros((L, N))
        self._PB = np.zeros((L, *self._P.shape))
        self._D = np.zeros((L, n))
        self._Q = np.zeros((L, 4))  # q_pos, q_jac, shrink, q_rate of the step into each entry
        self._head = 0  # index of the newest entry
        self._count = 1
        self._T[0] = 0.0
        self._X[0] = self._x
        self._PB[0] = self._P
        self._dtheta = np.zeros(n)
        self._u: np.ndarray | None = None  # the command sent for the coming gap [rad/s]
        self._joints = JointAngleFilter(self._theta_var, self.joint_slip)  # Eq. (F0)
        self._joints.reset(theta0)
        self._S = np.zeros((m, m))
        self._K = np.zeros((N, m))
        self._A = np.zeros((N, m))
        self._nu = np.zeros(m)
        self._rtmp = np.zeros(m)
        self.stale_frames = 0
        self.rejected_frames = 0
        self.nis = math.nan

    @property
    def J(self) -> np.ndarray:
        return self._J

    @property
    def P(self) -> np.ndarray:
        """The covariance of ``[p; vec(J)]`` (N×N) [m², m²/rad, (m/rad)²] (a copy)."""
        if not self._axis:
            return self._P.copy()
        N = self._x.shape[0]
        P = np.empty((N, N))
        axis_dense(self._P, self.m, self.n, P)
        return P

    @property
    def axes(self) -> np.ndarray | None:
        """With ``structure = "revolute"``: the learnt joint axes now (n×3, world frame)."""
        if not (self._rev and self.m):
            return None
        return self._x[self.m + self.m * self.n :].reshape(self.n, 3).copy()

    @property
    def position(self) -> np.ndarray | None:
        """The fused end-effector position now [m] (what the controller tracks)."""
        return self._rhat if self.m else None

    # ------------------------------------------------------------------ steps
    def _noise(self, dtheta: np.ndarray) -> tuple[float, float, float, float]:
        """Process variances of one step (Eq. (F2)): ``q_pos``, ``q_jac``, shrink, ``q_rate``."""
        a = self._alpha
        self._motion2 += a * (float(dtheta @ dtheta) - self._motion2)
        inc_var = 0.0 if self._u is not None else 2.0 * self._theta_var  # Eq. (F0) filters
        moved2 = max(self._motion2 - self.n * inc_var, 0.0)
        q_jac = self.drift**2 * math.sqrt(moved2)
        q_pos = self.position_drift**2 * self.dt
        q_rate = self.drift_rate**2 * self.dt
        if self.hessian > 0:  # the 4th slot is q_hess (Eq. (F2h)): H walks along the path
            q_rate = self.hessian**2 * math.sqrt(moved2)
        if self._rev:  # the 4th slot is q_axis (Eq. (F10)): the axes walk along the path
            q_rate = self.axis_noise**2 * math.sqrt(moved2)
        return q_pos, q_jac, 1.0 - min(q_jac / self.p_max, 0.5), q_rate

    def _predict(self, x: np.ndarray, P: np.ndarray, dtheta: np.ndarray, q: Any) -> None:
        if self._axis:
            axis_predict(x, P, dtheta, self.m, q[0], q[1], q[2], self.dt, q[3], self._rate, self._h)
            return
        if self._rev:
            revolute_predict(
                x, P, dtheta, self.m, q[0], q[1], q[3], q[2], self._F, self._w, self._s, self._G
            )
            return
        if self._hess:
            fused_predict_hessian(x, P, dtheta, self.m, q[0], q[1], q[3], q[2])
            return
        fused_predict(
            x,
            P,
            dtheta,
            self.m,
            q[0],
            q[1],
            q[2],
            self.dt,
            q[3],
            self._rate,
            0.0,  # no encoder-error block in the state
            self._h,
        )

    def _push(self, t: float, dtheta: np.ndarray, q: tuple[float, float, float, float]) -> None:
        self._head = (self._head + 1) % self._len
        h = self._head
        self._count = min(self._count + 1, self._len)
        self._T[h] = t
        self._D[h] = dtheta
        self._Q[h] = q
        self._X[h] = self._x
        self._PB[h] = self._P

    def commanded(self, command: np.ndarray, dt: float) -> None:
        """Take the joint-velocity command ``u`` [rad/s] sent for the coming gap ``dt`` [s].

        With encoder noise declared, the joint-angle filter (Eq. (F0)) predicts the next
        reading with it, and the Jacobian filter regresses on filtered increments.
        """
        u = np.asarray(command, dtype=float)
        if u.shape == (self.n,) and np.isfinite(u).all() and math.isfinite(dt):
            self._u = u * dt
        else:
            self._u = None

    def _advance(self, theta: np.ndarray, t: float) -> None:
        th = self._joints.step(theta, self._u)
        np.subtract(th, self._theta, out=self._dtheta)
        self._theta[:] = th
        q = self._noise(self._dtheta)
        self._predict(self._x, self._P, self._dtheta, q)
        self._t = t
        self._push(t, self._dtheta, q)
        np.add(self._x[: self.m], self._offset, out=self._rhat)

    def _correct_at(self, y: np.ndarray, tau: float) -> None:
        """Apply frame ``y`` taken at ``tau`` and replay the increments since (Eq. (F6))."""
        L, h = self._len, self._head
        back = -1
        T = self._T
        if T[h] <= tau + _TIME_TOL:  # the common case: a frame of this very instant
            back = 0
        else:
            for i in range(1, self._count):  # newest first: the last instant at or before tau
                if T[(h - i) % L] <= tau + _TIME_TOL:
                    back = i
                    break
        if back < 0:
            self.stale_frames += 1
            return
        k = (h - back) % L
        x, P = (self._x, self._P) if back == 0 else (self._X[k].copy(), self._PB[k].copy())
        nis = (
            axis_correct(x, P, y, self.n, self._r_var, self._K, self._A, self._nu, self._rtmp)
            if self._axis
            else fused_correct(
                x,
                P,
                y,
                self.n,
                self._r_var,
                self._joints.mean_var,  # summed left to right (numpy's order up to n = 7)
                self._S,
                self._K,
                self._A,
                self._nu,
                self._rtmp,
            )
        )
        if nis < 0.0:
            self.rejected_frames += 1
            return
        self.nis = nis
        if self._track_frame:  # the frame's offset from the posterior, carried forward
            np.subtract(y, x[: self.m], out=self._offset)
            self._offset *= self.frame_weight  # Eq. (F7)
        self._X[k] = x
        self._PB[k] = P
        for i in range(back):  # replay the encoder increments recorded since the frame
            j = (k + 1 + i) % L
            q = self._Q[j]
            self._predict(x, P, self._D[j], q)
            self._X[j] = x
            self._PB[j] = P
        if back:
            self._x[:] = x
            self._P[:] = P
        if self._track_frame:
            np.add(self._x[: self.m], self._offset, out=self._rhat)
        elif back:
            self._rhat[:] = x[: self.m]
        else:
            self._rhat[:] = self._rtmp

    def _check(self, theta: np.ndarray, r_e: np.ndarray) -> None:
        if theta.shape != (self.n,) or r_e.shape != (self.m,):
            raise MeasurementError(
                f"measurement must have {self.n} joint angles and {self.m} position "
                f"entries, got {theta.shape} and {r_e.shape}"
            )

    def observe(self, measurement: Measurement) -> np.ndarray:
        theta = np.asarray(measurement.theta, dtype=float)
        y = np.asarray(measurement.position, dtype=float)
        self._check(theta, y)
        if not np.isfinite(theta).all():
            return self._J
        t = self._t + self.dt if measurement.t is None else float(measurement.t)
        if self._first and measurement.t is not None:  # align the clock of the reset
            self._T[self._head] = t - self.dt
        self._advance(theta, t)
        pt = measurement.position_t
        if pt is None:
            new, tau = True, t
        else:
            tau = float(pt)
            new = pt != self._last_pt if not self._first else not np.array_equal(y, self._r0)
            self._last_pt = tau
        self._first = False
        if new and np.isfinite(y).all():
            self._correct_at(y, min(tau, t))
        return self._J

    def update(self, theta: np.ndarray, r_e: np.ndarray) -> np.ndarray:
        """A measurement without stamps: taken now, a new frame every call."""
        return self.observe(Measurement(theta, r_e))

    def restart_differences(self, theta: np.ndarray, r_e: np.ndarray) -> None:
        """After a rejected sample: advance with the encoders only (the frame is not used).

        The increment from the last accepted joint angles spans the gap, so nothing is
        forgotten.
        """
        theta = np.asarray(theta, dtype=float)
        self._check(theta, np.asarray(r_e, dtype=float))
        if np.isfinite(theta).all():
            self._advance(theta, self._t + self.dt)

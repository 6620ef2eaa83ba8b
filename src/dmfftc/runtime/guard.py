"""Checks on everything that comes in: shapes, dtypes, finiteness, outliers and staleness.

:func:`as_vector` is the entry check of every public function that hands arrays to a
compiled kernel (controller, estimators, plants, solvers): a wrong length or a non-numeric
dtype raises :class:`~dmfftc.errors.MeasurementError` (or ``ConfigError``) before any kernel
reads it, so that no kernel ever indexes out of bounds.

:class:`MeasurementGate` decides whether a well-formed sample is used (docs/runtime.md,
"Gate"): a non-finite sample, a stale one (its time stamp did not advance, or it repeats the
previous one bit for bit while the joints were commanded to move) and an outlier (further
from the motion predicted by the last accepted sample and the commands sent since than
``k·√2·σ`` of the declared noise plus a physical bound) are rejected and counted.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.errors import DmfftcError, MeasurementError
from dmfftc.kernel_options import LEAF
from dmfftc.runtime.config import SafetyConfig

__all__ = [
    "ACCEPTED",
    "NONFINITE",
    "OUTLIER",
    "STALE",
    "MeasurementGate",
    "as_vector",
    "gate_sent_kernel",
    "gate_test_kernel",
    "is_vector",
]

ACCEPTED, NONFINITE, OUTLIER, STALE = "accepted", "nonfinite", "outlier", "stale"
_ACCEPT, _NONFINITE, _STALE, _OUTLIER, _ACCEPT_MOVED = range(5)


@njit(**LEAF)
def gate_test_kernel(theta, r, ref_theta, ref_r, moved, cmd_sum, joint_tol, slack, r_tol):  # type: ignore[no-untyped-def]
    """The gate's test on one sample (hand-written numba: it runs every control step).

    Returns 1 non-finite, 2 a stale repeat (bit-identical sample while the joints were
    commanded to move), 3 an outlier (a joint moved more than ``joint_tol + slack·moved``
    or the end effector more than ``r_tol``), 0 accepted, 4 accepted with a new r sample.
    """
    n = theta.shape[0]
    m = r.shape[0]
    for i in range(n):
        if not math.isfinite(theta[i]):
            return 1
    for i in range(m):
        if not math.isfinite(r[i]):
            return 1
    same_q = True
    cmax = 0.0
    for i in range(n):
        if theta[i] != ref_theta[i]:
            same_q = False
        cmax = max(cmax, abs(cmd_sum[i]))
    d2 = 0.0
    for i in range(m):
        d = r[i] - ref_r[i]
        d2 += d * d
    same_r = d2 == 0.0
    if same_q and same_r and cmax > 1e-9:
        return 2
    for i in range(n):
        if abs(theta[i] - ref_theta[i]) > joint_tol + slack * moved[i] + 1e-9:
            return 3
    if not same_r and math.sqrt(d2) > r_tol:
        return 3
    return 0 if same_r else 4


@njit(**LEAF)
def gate_sent_kernel(cmd, dt, speed, cmd_sum, moved):  # type: ignore[no-untyped-def]
    """The gate's record of a sent command ``cmd`` [rad/s] over ``dt`` [s], in place.

    ``cmd_sum`` [rad] adds ``cmd·dt`` (a bit-identical repeat is called stale only while it
    is not 0); ``moved`` [rad] adds ``max(|cmd|, speed)·dt``, a bound on how far each joint
    may have moved since the gate's reference sample (``speed`` [rad/s]: its speed limit).
    Hand-written numba: it runs every control step.
    """
    for i in range(cmd.shape[0]):
        cmd_sum[i] += cmd[i] * dt
        moved[i] += max(abs(cmd[i]), speed[i]) * dt


_F64 = np.dtype(np.float64)  # numpy's float64 dtype is one object: an identity test


def is_vector(x: object, size: int) -> bool:
    """Whether ``x`` is a float64 numpy vector of ``size`` entries (any layout).

    What a leaf kernel (no bounds checks) needs of a vector argument before it reads it; the
    fast path of :func:`as_vector` and of the compiled steps (cheap: identity and length
    tests, it runs at every control step).
    """
    return type(x) is np.ndarray and x.dtype is _F64 and x.ndim == 1 and len(x) == size


def as_vector(
    x: object, size: int, name: str, error: type[DmfftcError] = MeasurementError
) -> np.ndarray:
    """``x`` as a contiguous float64 vector of length ``size``, or a one-line error.

    Integers and lower-precision floats are converted; anything else (complex, object,
    strings, a wrong length or an extra dimension) raises ``error`` naming ``name``.
    Non-finite values pass (the gate counts them).
    """
    if is_vector(x, size):
        assert isinstance(x, np.ndarray)
        return x if x.flags.c_contiguous else np.ascontiguousarray(x)
    try:
        a = np.asarray(x)
    except (TypeError, ValueError):
        raise error(f"{name} must be a vector of {size} numbers, got {type(x).__name__}") from None
    if a.dtype.kind not in "biuf":
        raise error(
            f"{name} must hold real numbers (float64), got dtype {a.dtype}; convert it first"
        )
    if a.shape != (size,):
        raise error(
            f"{name} must have shape ({size},), got {a.shape}; pass one value per "
            f"{'joint' if 'theta' in name or 'command' in name else 'coordinate'}"
        )
    return np.ascontiguousarray(a, dtype=np.float64)


class MeasurementGate:
    """Accept or reject each sample; counts what it rejected.

    Args:
        dt: sampling gap φ [s] (the gap when samples carry no time stamps).
        velocity: joint-speed limits [rad/s] (inf: none; then ``safety.max_joint_speed``).
        joint_noise, position_noise: declared σ_θ [rad] and σ_r [m] (0: ideal sensors).
        safety: gate settings.
    """

    def __init__(
        self,
        dt: float,
        velocity: np.ndarray,
        joint_noise: float,
        position_noise: float,
        safety: SafetyConfig,
    ) -> None:
        self.dt = float(dt)
        self.safety = safety
        self.speed = np.ascontiguousarray(
            np.where(np.isfinite(velocity), velocity, safety.max_joint_speed), dtype=np.float64
        )
        self.joint_tol = safety.outlier_sigmas * math.sqrt(2.0) * joint_noise
        self.position_noise = float(position_noise)
        self.counts = {NONFINITE: 0, OUTLIER: 0, STALE: 0}
        self.reacquired = 0
        self._theta: np.ndarray | None = None
        self._r: np.ndarray | None = None
        self._t: float | None = None
        self._r_time = 0.0
        self._clock = 0.0
        self._moved = np.zeros(len(velocity))  # |commanded motion| bound since last accepted [rad]
        self._cmd_sum = np.zeros(len(velocity))  # commanded motion since last accepted [rad]
        self._run = 0
        self._stale_run = 0
        self.last_gap = 0.0

    @property
    def rejected(self) -> int:
        """All rejected samples."""
        return sum(self.counts.values())

    def reset(self, theta: np.ndarray, r: np.ndarray, t: float | None) -> None:
        """Take ``(theta, r)`` (checked, finite) as the reference sample."""
        self._theta, self._r = theta.copy(), r.copy()
        self._t = t
        self._clock = 0.0
        self._r_time = 0.0
        self._moved[:] = 0.0
        self._cmd_sum[:] = 0.0
        self._run = 0

    def sent(self, command: np.ndarray, dt: float) -> None:
        """Record the command sent for the coming gap."""
        gate_sent_kernel(command, dt, self.speed, self._cmd_sum, self._moved)
        self._clock += dt

    def check(self, theta: np.ndarray, r: np.ndarray, t: float | None) -> str:
        """The verdict on one checked sample: ``accepted``, ``nonfinite``, ``outlier``, ``stale``.

        ``t`` is the sample's time stamp [s] (``None``: none).
        """
        if self._theta is None or self._r is None:
            if not (np.isfinite(theta).all() and np.isfinite(r).all()):
                self.counts[NONFINITE] += 1
                return NONFINITE
            self.reset(theta, r, t)
            return ACCEPTED
        if t is not None and self._t is not None and not t > self._t:
            self.counts[STALE] += 1
            return STALE
        r_gap = max(self._clock - self._r_time, self.dt)
        r_tol = (
            self.safety.outlier_sigmas * math.sqrt(2.0 * r.size) * self.position_noise
            + self.safety.max_ee_speed * r_gap
        )
        code = gate_test_kernel(
            theta,
            r,
            self._theta,
            self._r,
            self._moved,
            self._cmd_sum,
            self.joint_tol,
            self.safety.motion_slack,
            r_tol,
        )
        if code == _NONFINITE:
            self.counts[NONFINITE] += 1
            return NONFINITE
        if code == _STALE:
            # A bit-identical repeat while joints were commanded: a frozen sensor, or the
            # commanded joints are locked (the observer's business). A stamp that advanced
            # says the sample is fresh; without stamps, a repeat that persists for
            # `reacquire_after` samples is taken as it is (the gate must not lock out a
            # robot whose only moving joint is locked, e.g. while it babbles).
            self._stale_run += 1
            if t is None and self._stale_run < self.safety.reacquire_after:
                self.counts[STALE] += 1
                return STALE
            if t is None:
                self.reacquired += 1
            code = _ACCEPT
        if code == _OUTLIER:
            self._run += 1
            if self._run < self.safety.reacquire_after:
                self.counts[OUTLIER] += 1
                return OUTLIER
            self.reacquired += 1  # the gate must not lock the robot out: take it as it is
            code = _ACCEPT_MOVED
        self.last_gap = (t - self._t) if (t is not None and self._t is not None) else self._clock
        self._theta[:] = theta
        self._t = t
        if code == _ACCEPT_MOVED:
            self._r[:] = r
            self._r_time = self._clock
        self._clock_reset()
        self._run = 0
        self._stale_run = 0
        return ACCEPTED

    def _clock_reset(self) -> None:
        self._moved[:] = 0.0
        self._cmd_sum[:] = 0.0
        self._r_time -= self._clock
        self._clock = 0.0

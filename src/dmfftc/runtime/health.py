"""The health monitor: no silent failure (docs/runtime.md, "Health").

A run's :class:`Health` is ``ok``, ``tracking_lost`` (the measured error stayed above the
threshold of :class:`~dmfftc.runtime.config.HealthConfig` for its persistence) or
``aborted`` (the runtime stopped controlling: an estimate that blew up, a fault set the
free joints cannot serve after the estimate diverged, the ``stop`` policy). The same rule
runs in the loop (:class:`HealthMonitor`, one sample at a time) and on a logged run
(:func:`first_loss`, used by :class:`~dmfftc.result.Result` for both engines), so a
simulation and the hardware loop say the same thing about the same samples.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from dmfftc.errors import MeasurementError

__all__ = [
    "ESTIMATE_RESET",
    "MOTION_LIMIT",
    "MOTION_PERSIST",
    "MOTION_WINDOW",
    "STATUSES",
    "Health",
    "HealthMonitor",
    "MotionCheck",
    "count_warnings",
    "first_loss",
    "implausible_message",
    "loss_message",
]

#: The warning of a run whose estimate became non-finite (and was reset).
ESTIMATE_RESET = (
    "the Jacobian estimate became non-finite and was reset to the last finite one "
    "(an estimate that blew up, e.g. on differenced sensor noise)"
)


def count_warnings(counts: dict[str, int]) -> list[str]:
    """One warning line per non-zero counter of :attr:`dmfftc.Controller.counts`."""
    out = []
    for key, what in (
        ("nonfinite", "non-finite samples"),
        ("outlier", "outlier samples (inconsistent with the motion commanded)"),
        ("stale", "stale samples (time stamp not advancing or a repeat)"),
    ):
        if counts.get(key):
            out.append(f"rejected {counts[key]} {what}")
    if counts.get("reacquired"):
        out.append(f"gate re-acquired the measurements {counts['reacquired']} times")
    if counts.get("estimator_failures"):
        out.append(ESTIMATE_RESET)
    if counts.get("solver_failures"):
        out.append(
            f"the solver returned a non-finite command {counts['solver_failures']} times: "
            "those steps sent 0 (the joints held)"
        )
    return out


#: Every status a run can have.
STATUSES = ("ok", "tracking_lost", "aborted")


@dataclass(frozen=True)
class Health:
    """What the runtime says about a run.

    Attributes:
        status: ``ok``, ``tracking_lost`` or ``aborted``.
        first_loss_s: time of the first sample of the first loss [s] (``None`` when ok).
        reason: one line on why the status is not ok (``""`` when ok).
        warnings: one line each: things that did not stop the run but a user must know.
    """

    status: str = "ok"
    first_loss_s: float | None = None
    reason: str = ""
    warnings: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        """Whether the status is ``ok``."""
        return self.status == "ok"

    def to_dict(self) -> dict[str, object]:
        """The JSON fields ``status``, ``first_loss_s``, ``reason``, ``warnings``."""
        return {
            "status": self.status,
            "first_loss_s": self.first_loss_s,
            "reason": self.reason,
            "warnings": list(self.warnings),
        }


def first_loss(
    t: np.ndarray, error_mm: np.ndarray, threshold_mm: float, persistence_s: float, dt: float
) -> float | None:
    """Start time [s] of the first run of samples above ``threshold_mm`` lasting ``persistence_s``.

    A run of ``L`` consecutive samples lasts ``L·dt``; it counts when ``L·dt ≥ persistence_s``
    (at least one sample). Non-finite errors count as above.
    """
    above = ~(error_mm <= threshold_mm)
    need = max(1, math.ceil(persistence_s / dt - 1e-9))
    if not above.any():
        return None
    idx = np.flatnonzero(above)
    # start of each run of consecutive indices
    breaks = np.flatnonzero(np.diff(idx) != 1)
    starts = np.concatenate(([idx[0]], idx[breaks + 1]))
    ends = np.concatenate((idx[breaks], [idx[-1]]))
    long = np.flatnonzero(ends - starts + 1 >= need)
    return None if long.size == 0 else float(t[starts[long[0]]])


class HealthMonitor:
    """The loop's monitor: feed it one error sample per step.

    Args:
        threshold_mm: loss threshold [mm].
        persistence_s: how long the error must stay above it [s].
        dt: sampling gap [s].
    """

    def __init__(self, threshold_mm: float, persistence_s: float, dt: float) -> None:
        self.threshold_mm = threshold_mm
        self.need = max(1, math.ceil(persistence_s / dt - 1e-9))
        self.status = "ok"
        self.first_loss_s: float | None = None
        self.reason = ""
        self.warnings: list[str] = []
        self._run = 0
        self._run_start = 0.0

    def warn(self, message: str) -> None:
        """Add a warning once."""
        if message not in self.warnings:
            self.warnings.append(message)

    def abort(self, t: float, reason: str) -> None:
        """Mark the run aborted at ``t`` [s] (the first abort's reason is kept)."""
        if self.status != "aborted":
            self.status = "aborted"
            self.reason = reason
            if self.first_loss_s is None:
                self.first_loss_s = t

    def implausible(self, t: float, z: float, limit: float) -> None:
        """Mark the run lost at ``t`` [s]: Ĵ mispredicts the measured motion (Eq. (H1))."""
        msg = implausible_message(t, z, limit)
        self.warn(msg)
        if self.status == "ok":
            self.status = "tracking_lost"
            self.first_loss_s = t
            self.reason = msg

    def update(self, t: float, error_mm: float) -> bool:
        """Take the error at ``t``; True when this sample makes the run lost (once)."""
        if error_mm <= self.threshold_mm:
            self._run = 0
            return False
        if self._run == 0:
            self._run_start = t
        self._run += 1
        if self._run == self.need and self.status == "ok":
            self.status = "tracking_lost"
            self.first_loss_s = self._run_start
            self.reason = loss_message(self.threshold_mm, self.need, self._run_start)
            return True
        return False

    def health(self) -> Health:
        """The current :class:`Health`."""
        return Health(self.status, self.first_loss_s, self.reason, tuple(self.warnings))


def loss_message(threshold_mm: float, need: int, start: float) -> str:
    """The reason of a :class:`HealthMonitor` loss: ``need`` samples above ``threshold_mm``
    [mm] from ``start`` [s]."""
    return f"tracking error above {threshold_mm:.3g} mm for {need} samples from t = {start:.4g} s"


def implausible_message(t: float, z: float, limit: float) -> str:
    """The warning and loss reason of a motion check that flagged at ``t`` [s] with ``z``."""
    return (
        f"the Jacobian estimate no longer predicts the measured motion (normalised "
        f"prediction error {z:.3g} > {limit:g} for {MOTION_PERSIST:g} s up to t = {t:.4g} s "
        f"against the declared sensor noise): the estimate is wrong or the declared noise is"
    )


#: Window of :class:`MotionCheck` [s] (at least ``MOTION_FRAMES`` frames).
MOTION_WINDOW = 0.5
MOTION_FRAMES = 5
#: :class:`MotionCheck` flags a window whose statistic (Eq. (H1)) exceeds this.
MOTION_LIMIT = 5.0
#: ... for this long without a break [s] (a transient after babbling is not a failure).
MOTION_PERSIST = 1.0
#: The share of the measured motion a prediction may miss without counting against it.
MOTION_REL = 0.3
#: Floor of the prediction error allowed per frame [m] (ideal sensors).
MOTION_FLOOR = 1e-9
#: The baseline of each prediction [s]: the frame at least this far back (or the oldest).
MOTION_LAG = 0.05
#: Samples of joint angles :class:`MotionCheck` keeps to find the one a frame was taken at.
MOTION_HISTORY = 4096


class MotionCheck:
    """Is ``Ĵ`` still predicting the measured motion? (docs/runtime.md, "Health").

    At each new camera frame ``k`` the motion since frame ``k−1`` (the newest frame at
    least ``MOTION_LAG`` back, the previous one at slower rates) is predicted with the
    estimate held then, ``ε_k = Δr_k − Ĵ_{k−1} Δθ_k`` (``Δθ`` between the
    instants the two frames were taken), and over a window of frames

    ``z = Σ ‖ε_k‖² / Σ (2mσr² + 2σθ²‖Ĵ_{k−1}‖_F² + (c‖Ĵ_{k−1}Δθ_k‖)² + ε₀²)``     (H1)

    is the normalised prediction error: about 1 when the estimate is right and the
    declared noise is what is measured (``c = MOTION_REL`` allows for a Jacobian that
    changes along the motion, ``ε₀ = MOTION_FLOOR`` for ideal sensors). ``z > MOTION_LIMIT``
    on full windows for ``MOTION_PERSIST`` without a break is implausible: the estimate no
    longer knows how the arm moves (or the sensors are noisier than declared).

    Args:
        dt: sampling gap φ [s].
        position_noise: declared σr [m].
        joint_noise: declared σθ [rad].
        window_s: the window [s] (at least ``MOTION_FRAMES`` frames).
        limit: the threshold on ``z``.
    """

    def __init__(
        self,
        dt: float,
        position_noise: float,
        joint_noise: float,
        window_s: float = MOTION_WINDOW,
        limit: float = MOTION_LIMIT,
    ) -> None:
        from dmfftc.runtime.motion_kernel import motion_terms  # numba: imported on use only

        self._frame_terms = motion_terms
        self._sizes: tuple[int, int] | None = None  # (m, n), fixed by the first update
        self.window_s = window_s
        self.limit = limit
        self._r2 = position_noise**2
        self._t2 = joint_noise**2
        self._hist: deque[tuple[float, np.ndarray]] = deque(maxlen=MOTION_HISTORY)
        self._terms: deque[tuple[float, float, float]] = deque()
        self._num = self._den = 0.0
        self._frames: deque[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = deque()
        self._last_pt: float | None = None
        self._t_first: float | None = None
        self._above_since: float | None = None
        self.z = math.nan
        self.z_max = 0.0  # the largest windowed statistic so far
        self.flagged_s: float | None = None

    def _check_sizes(self, theta: np.ndarray, r: np.ndarray, J: np.ndarray) -> tuple[int, int]:
        """Fix ``(m, n)`` at the first call and return them; refuse shapes that disagree."""
        r_shape, J_shape = np.shape(r), np.shape(J)
        n = theta.shape[0] if theta.ndim == 1 else -1
        m = r_shape[0] if len(r_shape) == 1 else -1
        if n < 1 or m < 1 or J_shape != (m, n):
            raise MeasurementError(
                f"MotionCheck.update: theta must be (n,), r (m,) and J (m, n); got "
                f"{theta.shape}, {r_shape} and {J_shape}"
            )
        if self._sizes is None:
            self._sizes = (m, n)
        elif self._sizes != (m, n):
            raise MeasurementError(
                f"MotionCheck.update: J must keep its shape {self._sizes} (m, n), got {J_shape}"
            )
        return m, n

    def replay(
        self,
        accepted: np.ndarray,
        t: np.ndarray,
        position_t: np.ndarray,
        theta: np.ndarray,
        r: np.ndarray,
        J: np.ndarray,
    ) -> tuple[int, float]:
        """Where :meth:`update` would first flag a logged run: ``(k, z)``, or ``(-1, nan)``.

        For a fresh check, as if :meth:`update` were called at every sample ``k`` with
        ``accepted[k]``, in order: ``t`` (K,) [s], ``position_t`` (K,) [s] (NaN for
        ``None``), ``theta`` (K, n) [rad], ``r`` (K, m) [m], ``J`` (K, m, n) [m/rad]; the
        same arithmetic in one compiled pass (:func:`~dmfftc.runtime.motion_kernel.motion_replay`,
        the fast engine's motion check). Leaves this check's own state alone.
        """
        from dmfftc.runtime.motion_kernel import motion_replay

        K = len(accepted)
        f64 = np.float64
        arrays = (
            np.ascontiguousarray(accepted, dtype=np.bool_),
            np.ascontiguousarray(t, dtype=f64),
            np.ascontiguousarray(position_t, dtype=f64),
            np.ascontiguousarray(theta, dtype=f64),
            np.ascontiguousarray(r, dtype=f64),
            np.ascontiguousarray(J, dtype=f64),
        )
        _, tm, pt, th, rr, JJ = arrays
        m, n = (JJ.shape[1], JJ.shape[2]) if JJ.ndim == 3 else (-1, -1)
        if not (
            tm.shape == pt.shape == (K,)
            and th.shape == (K, n)
            and rr.shape == (K, m)
            and JJ.shape == (K, m, n)
        ):  # the kernel has no bounds checks
            raise MeasurementError(
                f"MotionCheck.replay: accepted, t and position_t must be (K,), theta (K, n), "
                f"r (K, m) and J (K, m, n); got {np.shape(accepted)}, {tm.shape}, {pt.shape}, "
                f"{th.shape}, {rr.shape} and {JJ.shape}"
            )
        consts = np.array(
            [self._r2, self._t2, MOTION_REL**2, MOTION_FLOOR**2, self.window_s, self.limit,
             MOTION_LAG, MOTION_FRAMES, MOTION_PERSIST]
        )  # fmt: skip
        k, z = motion_replay(*arrays, consts, MOTION_HISTORY)
        return int(k), float(z)

    def _theta_at(self, tau: float) -> np.ndarray | None:
        for t, th in reversed(self._hist):
            if t <= tau + 1e-9:
                return th
        return None

    def update(
        self, t: float, theta: np.ndarray, r: np.ndarray, position_t: float | None, J: np.ndarray
    ) -> bool:
        """Take an accepted sample at ``t`` [s] and the estimate after it; True once flagged.

        ``theta`` (n,) [rad], ``r`` (m,) [m] and ``J`` (m, n) [m/rad] are copied as float64;
        their shapes must agree with each other and with the first call's (the frames' terms
        run in a compiled kernel without bounds checks), else :class:`MeasurementError`.
        """
        theta = np.array(theta, dtype=np.float64)  # the kernel reads it: float64, a copy
        sizes = self._sizes
        if sizes is None or theta.shape != (sizes[1],):
            sizes = self._check_sizes(theta, r, J)
        self._hist.append((t, theta))
        if position_t is not None:
            if position_t == self._last_pt:
                return False
            self._last_pt = position_t
        th = self._theta_at(t if position_t is None else min(float(position_t), t))
        if th is None:
            return False
        r, J = np.array(r, dtype=np.float64), np.array(J, dtype=np.float64)
        if r.shape != (sizes[0],) or J.shape != sizes:
            self._check_sizes(theta, r, J)
        self._frames.append((t, th, r, J))
        while len(self._frames) > 2 and self._frames[1][0] <= t - MOTION_LAG + 1e-9:
            self._frames.popleft()  # keep the newest frame at least MOTION_LAG back
        t0, th0, r0, J0 = self._frames[0]
        if t0 >= t:  # only this frame so far
            return False
        num, den = self._frame_terms(  # a blown-up Ĵ: num is then inf
            J0, th, th0, r, r0, self._r2, self._t2, MOTION_REL**2, MOTION_FLOOR**2
        )
        if self._t_first is None:
            self._t_first = t
        self._terms.append((t, num, den))
        self._num += num
        self._den += den
        while self._terms and self._terms[0][0] < t - self.window_s - 1e-9:
            _, a, b = self._terms.popleft()
            self._num -= a
            self._den -= b
        if len(self._terms) < MOTION_FRAMES or t - self._t_first < self.window_s - 1e-9:
            return False  # the window is not full yet
        self.z = self._num / max(self._den, 1e-300) if math.isfinite(self._num) else math.inf
        self.z_max = max(self.z_max, self.z)
        if self.z <= self.limit:
            self._above_since = None
            return False
        if self._above_since is None:
            self._above_since = t
        if self.flagged_s is None and t - self._above_since >= MOTION_PERSIST - 1e-9:
            self.flagged_s = t
            return True
        return False

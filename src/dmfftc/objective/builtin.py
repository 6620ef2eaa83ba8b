"""Built-in objectives (model-free: they read the measured joint angles and the datasheet)."""

from __future__ import annotations

import numpy as np

from dmfftc.errors import ConfigError
from dmfftc.objective.base import Objective, register

__all__ = ["LimitAware", "MidRange", "ReferenceTracking", "Smooth", "SpeedMargin"]


def _finite_half_range(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    finite = np.isfinite(lower) & np.isfinite(upper)
    lo, hi = np.where(finite, lower, 0.0), np.where(finite, upper, 0.0)
    return np.where(finite, 0.5 * (lo + hi), 0.0), np.where(finite, 0.5 * (hi - lo), np.inf)


@register
class MidRange(Objective):
    """Drift towards the middle of each finite joint range (gradient projection).

    ``p_i = −κ θ̇⁺_i (θ_i − θ_mid,i) / h_i`` with ``h_i`` the half range [rad] and
    ``κ = gain``: the negative gradient of ``½ Σ ((θ_i − θ_mid,i)/h_i)²`` scaled to each
    joint's speed; ``S = 1`` (Liegeois' joint-limit criterion in the QP's null space).
    """

    name = "mid-range"
    gain = 0.5

    def preference(
        self, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        mid, half = _finite_half_range(self.lower, self.upper)
        v = np.where(np.isfinite(self.vmax), self.vmax, 1.0)
        return -self.gain * v * (theta - mid) / half, None


@register
class SpeedMargin(Objective):
    """Share the motion by speed capacity: ``min Σ (θ̇_i/θ̇⁺_i)²`` (``S = θ̇⁺``, ``p = 0``).

    Every joint then works at the same fraction of its own limit, which keeps the
    largest fraction (the first limit to bind) low.
    """

    name = "speed-margin"

    def preference(
        self, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        return None, np.where(np.isfinite(self.vmax), self.vmax, 1.0)


@register
class LimitAware(Objective):
    """Speed margin and joint-limit margin together.

    ``S_i = θ̇⁺_i · clip(δ_i / δ0, 0.05, 1)`` with ``δ_i`` the distance to the nearer
    finite angle limit [rad] and ``δ0`` = ``margin`` [rad]: a joint near its limit
    becomes expensive to move; plus the :class:`MidRange` drift ``p``.
    """

    name = "limit-aware"
    margin = 0.5
    gain = 0.5

    def preference(
        self, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        mid, half = _finite_half_range(self.lower, self.upper)
        v = np.where(np.isfinite(self.vmax), self.vmax, 1.0)
        dist = np.minimum(theta - self.lower, self.upper - theta)
        s = v * np.clip(dist / self.margin, 0.05, 1.0)
        return -self.gain * v * (theta - mid) / half, s


@register
class ReferenceTracking(Objective):
    """Follow a joint trajectory: ``p = θ̇_ref(t) + K (θ_ref(t) − θ)``, ``S = 1``.

    Used by the feasibility oracle (:mod:`dmfftc.oracle`) to check a witness at the
    controller's rate with the true model; ``reference`` is ``(times [s], angles [rad])``
    sampled on any grid (linear interpolation), ``K = gain`` [1/s].
    """

    name = "reference"
    gain = 5.0

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        velocity_limit: np.ndarray,
        dt: float,
        reference: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        super().__init__(lower, upper, velocity_limit, dt)
        if reference is None:
            raise ConfigError(
                "controller.objective 'reference' follows a given joint trajectory (the "
                "oracle's witness check) and cannot be chosen in a scenario; use another"
            )
        self.times = np.asarray(reference[0], dtype=float)
        self.angles = np.asarray(reference[1], dtype=float)
        self.rates = np.diff(self.angles, axis=0) / np.diff(self.times)[:, None]

    def preference(
        self, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        t = self.k * self.dt
        i = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.rates) - 1))
        w = (t - self.times[i]) / (self.times[i + 1] - self.times[i])
        ref = self.angles[i] + np.clip(w, 0.0, 1.0) * (self.angles[i + 1] - self.angles[i])
        return self.rates[i] + self.gain * (ref - theta), None


@register
class Smooth(Objective):
    """Change the command little from one instant to the next: ``p = α θ̇_{k−1}``, ``S = 1``.

    ``min ½‖θ̇ − α θ̇_{k−1}‖²`` (α = ``memory``) keeps the null-space motion of the
    previous instant instead of re-choosing it, so the commands (and the joint motion a
    model-free estimator learns from) do not turn jerky when a bound starts or stops
    binding; α < 1 lets that motion decay (time constant φ/(1 − α)).
    """

    name = "smooth"
    memory = 0.99

    def __init__(
        self, lower: np.ndarray, upper: np.ndarray, velocity_limit: np.ndarray, dt: float
    ) -> None:
        super().__init__(lower, upper, velocity_limit, dt)
        self.last = np.zeros(len(self.lower))

    def preference(
        self, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        return self.memory * self.last, None

    def solved(self, command: np.ndarray) -> None:
        self.last = command.copy()


@register
class Excite(Objective):
    """Keep exciting the null space: ``p = a θ̇⁺ ⊙ sin(2π f_i t)``, ``S = 1``.

    A model-free estimator learns ``J`` only along the joint motion it sees; the paper's
    min-norm motion stays in a few directions, and DS-I's estimate drifts in the others
    until the commands turn jerky and the path is lost. A small sinusoid per joint
    (amplitude ``a = amplitude`` of the speed limit, frequencies ``f_i`` [Hz] distinct and
    incommensurate) passes through QP2's task equality only in its null-space part, so
    the end-effector keeps the path (to first order in ``Ĵ``'s error, corrected by the
    feedback of Eq. (13)) while every free direction keeps being excited.
    """

    name = "excite"
    amplitude = 0.05
    frequencies = (0.37, 0.61, 0.83, 1.13, 1.37, 1.61, 1.87, 2.11, 2.39, 2.63)

    def preference(
        self, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        n = len(theta)
        f = np.array([self.frequencies[i % len(self.frequencies)] for i in range(n)])
        vmax = np.where(np.isfinite(self.vmax), self.vmax, 1.0)
        return self.amplitude * vmax * np.sin(2 * np.pi * f * self.k * self.dt), None

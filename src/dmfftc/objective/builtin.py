"""Built-in objectives (model-free: they read the measured joint angles and the datasheet).

All but :class:`ReferenceTracking` compute their ``(p, S)`` in one compiled kernel,
:func:`dmfftc.objective.kernels.objective_preference`, which the fast engine's loop calls
too (:meth:`CompiledObjective.kernel_arguments`).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from dmfftc.errors import ConfigError
from dmfftc.objective.base import Objective, register
from dmfftc.objective.kernels import (
    OBJ_EXCITE,
    OBJ_LIMIT_AWARE,
    OBJ_MID_RANGE,
    OBJ_SMOOTH,
    OBJ_SPEED_MARGIN,
    objective_preference,
    preference_arrays,
)

__all__ = [
    "CompiledObjective",
    "Excite",
    "LimitAware",
    "MidRange",
    "ReferenceTracking",
    "Smooth",
    "SpeedMargin",
]


class CompiledObjective(Objective):
    """An objective whose ``(p, S)`` is :func:`~dmfftc.objective.kernels.objective_preference`
    of its ``code`` (one of the ``OBJ_*`` codes), with the class settings below."""

    code: ClassVar[int]
    gain: ClassVar[float] = 0.0  #: κ of the mid-range drift [-]
    margin: ClassVar[float] = 1.0  #: δ0 of the limit margin [rad]
    memory: ClassVar[float] = 0.0  #: α of the smooth objective [-]
    amplitude: ClassVar[float] = 0.0  #: a of the excitation, a fraction of θ̇⁺ [-]
    frequencies: ClassVar[tuple[float, ...]] = (1.0,)  #: the excitation's f_i [Hz]

    def __init__(
        self, lower: np.ndarray, upper: np.ndarray, velocity_limit: np.ndarray, dt: float
    ) -> None:
        super().__init__(lower, upper, velocity_limit, dt)
        self.last = np.zeros(len(self.lower))  # the previous command [rad/s] (smooth)

    def kernel_arguments(self) -> tuple[int, np.ndarray, np.ndarray]:
        """``(code, par, freqs)`` of :func:`~dmfftc.objective.kernels.objective_preference`."""
        par = np.array([self.gain, self.margin, self.memory, self.amplitude], dtype=float)
        freqs = np.array(self.frequencies, dtype=float)
        if freqs.ndim != 1 or freqs.size == 0:
            raise ConfigError(f"objective {self.name!r}: frequencies must be a non-empty list [Hz]")
        return self.code, par, freqs

    def preference(
        self, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        code, par, freqs = self.kernel_arguments()
        n = len(self.lower)
        theta = np.ascontiguousarray(theta, dtype=float)
        if theta.shape != (n,) or self.upper.shape != (n,) or self.vmax.shape != (n,):
            raise ConfigError(  # the kernel has no bounds checks
                f"objective {self.name!r}: theta, the joint limits and the speed limits must "
                f"have {n} entries, got {theta.shape}, {self.upper.shape} and {self.vmax.shape}"
            )
        p, s = preference_arrays(n)
        objective_preference(
            code, theta, self.lower, self.upper, self.vmax, self.k, self.dt, self.last, par,
            freqs, p, s,
        )  # fmt: skip
        return p, s


@register
class MidRange(CompiledObjective):
    """Drift towards the middle of each finite joint range (gradient projection).

    ``p_i = −κ θ̇⁺_i (θ_i − θ_mid,i) / h_i`` with ``h_i`` the half range [rad] and
    ``κ = gain``: the negative gradient of ``½ Σ ((θ_i − θ_mid,i)/h_i)²`` scaled to each
    joint's speed; ``S = 1`` (Liegeois' joint-limit criterion in the QP's null space).
    """

    name = "mid-range"
    code = OBJ_MID_RANGE
    gain = 0.5


@register
class SpeedMargin(CompiledObjective):
    """Share the motion by speed capacity: ``min Σ (θ̇_i/θ̇⁺_i)²`` (``S = θ̇⁺``, ``p = 0``).

    Every joint then works at the same fraction of its own limit, which keeps the
    largest fraction (the first limit to bind) low.
    """

    name = "speed-margin"
    code = OBJ_SPEED_MARGIN


@register
class LimitAware(CompiledObjective):
    """Speed margin and joint-limit margin together.

    ``S_i = θ̇⁺_i · clip(δ_i / δ0, 0.05, 1)`` with ``δ_i`` the distance to the nearer
    finite angle limit [rad] and ``δ0`` = ``margin`` [rad]: a joint near its limit
    becomes expensive to move; plus the :class:`MidRange` drift ``p``.
    """

    name = "limit-aware"
    code = OBJ_LIMIT_AWARE
    margin = 0.5
    gain = 0.5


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
class Smooth(CompiledObjective):
    """Change the command little from one instant to the next: ``p = α θ̇_{k−1}``, ``S = 1``.

    ``min ½‖θ̇ − α θ̇_{k−1}‖²`` (α = ``memory``) keeps the null-space motion of the
    previous instant instead of re-choosing it, so the commands (and the joint motion a
    model-free estimator learns from) do not turn jerky when a bound starts or stops
    binding; α < 1 lets that motion decay (time constant φ/(1 − α)).
    """

    name = "smooth"
    code = OBJ_SMOOTH
    memory = 0.99

    def solved(self, command: np.ndarray) -> None:
        self.last = command.copy()


@register
class Excite(CompiledObjective):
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
    code = OBJ_EXCITE
    amplitude = 0.05
    frequencies = (0.37, 0.61, 0.83, 1.13, 1.37, 1.61, 1.87, 2.11, 2.39, 2.63)

"""The base of desired paths: :class:`Trajectory` and validation helpers."""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

import numpy as np

from dmfftc.errors import ConfigError

__all__ = ["Trajectory"]

Vec3 = tuple[float, float, float]
_TAU = 2.0 * math.pi


def _scalar(name: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    """Return ``value`` as a finite float or raise ConfigError naming ``trajectory.<name>``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"trajectory.{name} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(f"trajectory.{name} must be finite, got {x!r}")
    if positive and x <= 0.0:
        raise ConfigError(f"trajectory.{name} must be > 0, got {x!r}")
    if nonneg and x < 0.0:
        raise ConfigError(f"trajectory.{name} must be >= 0, got {x!r}")
    return x


def _vec3(name: str, value: Any) -> Vec3:
    """Return ``value`` as a tuple of 3 finite floats or raise ConfigError."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ConfigError(f"trajectory.{name} must be a sequence of 3 numbers, got {value!r}")
    if len(value) != 3:
        raise ConfigError(f"trajectory.{name} must have 3 components, got {len(value)}")
    x, y, z = (_scalar(f"{name}[{i}]", v) for i, v in enumerate(value))
    return (x, y, z)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"trajectory.{name} must be true or false, got {value!r}")
    return bool(value)


def _warp(t: Any, period: float, xp: Any = math) -> tuple[Any, Any, Any]:
    """The paper's time warp s(t) = sin(0.5*pi*t/period)^2 and its two derivatives.

    ``xp`` is :mod:`math` for a scalar ``t`` or :mod:`numpy` for an array.
    """
    w = math.pi / period
    sh = xp.sin(0.5 * w * t)
    return sh * sh, 0.5 * w * xp.sin(w * t), 0.5 * w * w * xp.cos(w * t)


@dataclass(frozen=True)
class Trajectory(abc.ABC):
    """Base class of desired paths.

    Attributes:
        origin: The paper's initPos [m] (keyword only); where the path starts.
    """

    kind: ClassVar[str]
    origin: Vec3 = field(default=(0.0, 0.0, 0.0), kw_only=True)

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", _vec3("origin", self.origin))

    @abc.abstractmethod
    def _evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position [m], velocity [m/s] and acceleration [m/s^2] at time ``t`` [s], shape (3,)."""

    def _evaluate_pv(self, t: float) -> np.ndarray:
        """Position and velocity stacked as a (2, 3) array; subclasses make this cheap."""
        p, v, _ = self._evaluate(t)
        return np.stack((p, v))

    @property
    @abc.abstractmethod
    def nominal_duration(self) -> float:
        """Time [s] after which the path is complete (one loop, or the last waypoint)."""

    def position(self, t: float) -> np.ndarray:
        """Desired position r_d(t) [m], shape (3,)."""
        return self._evaluate(t)[0]

    def velocity(self, t: float) -> np.ndarray:
        """Desired velocity dr_d/dt(t) [m/s], shape (3,)."""
        return self._evaluate(t)[1]

    def acceleration(self, t: float) -> np.ndarray:
        """Desired acceleration d^2 r_d/dt^2(t) [m/s^2], shape (3,)."""
        return self._evaluate(t)[2]

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Position [m] and velocity [m/s] at ``t`` [s]; the fast call made every control step.

        The two arrays are rows (views) of one fresh (2, 3) array.
        """
        pv = self._evaluate_pv(t)
        return pv[0], pv[1]

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions [m] and velocities [m/s] at 1-D ``times`` [s], arrays of shape (N, 3)."""
        ts = np.atleast_1d(np.asarray(times, dtype=float))
        if ts.ndim != 1:
            raise ValueError(f"times must be 1-D, got shape {ts.shape}")
        out = np.empty((ts.size, 2, 3))
        for i, t in enumerate(ts.tolist()):
            out[i] = self._evaluate_pv(t)
        return out[:, 0, :].copy(), out[:, 1, :].copy()

    def anchored(self, origin: Sequence[float] | np.ndarray) -> Self:
        """A copy of this path moved so that its ``origin`` [m] is ``origin``."""
        return dataclasses.replace(self, origin=_vec3("origin", origin))


@dataclass(frozen=True)
class _Analytic(Trajectory):
    """Paths whose kinematics come as 9 floats (p, v, a) from :meth:`_kin`."""

    @abc.abstractmethod
    def _kin(self, t: float) -> tuple[float, ...]:
        """(x, y, z, vx, vy, vz, ax, ay, az) at time ``t`` [s]."""

    def _evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = np.array(self._kin(t))
        return k[0:3], k[3:6], k[6:9]

    def _evaluate_pv(self, t: float) -> np.ndarray:
        pv = np.array(self._kin(t)[:6])
        pv.shape = (2, 3)
        return pv

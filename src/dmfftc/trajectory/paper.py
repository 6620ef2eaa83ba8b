"""The paper's paths, Eq. (67) and Eq. (68)."""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from dmfftc.errors import ConfigError
from dmfftc.trajectory.base import _TAU, Vec3, _Analytic, _scalar, _warp

__all__ = ["Paper67", "Paper68"]


@dataclass(frozen=True)
class _PaperLoop(_Analytic):
    """Loops of the paper: r_d = origin + offset + r*f(u), u = 2*pi*sin(0.5*pi*t/T_d)^2."""

    r: float = 0.03
    T_d: float = 20.0

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "r", _scalar("r", self.r, positive=True))
        object.__setattr__(self, "T_d", _scalar("T_d", self.T_d, positive=True))

    @property
    def nominal_duration(self) -> float:
        return self.T_d

    def _offset(self) -> Vec3:
        return self.origin

    @abc.abstractmethod
    def _shape(self, u: Any, xp: Any = math) -> tuple[Any, ...]:
        """f(u), f'(u), f''(u) for r = 1: (fx, fy, fz, gx, gy, gz, hx, hy, hz).

        ``xp`` is :mod:`math` for a scalar ``u`` or :mod:`numpy` for an array.
        """

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`Trajectory.sample` (the same formulas on arrays)."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if t.ndim != 1:
            raise ValueError(f"times must be 1-D, got shape {t.shape}")
        k = self._kin(t, np)
        P = np.stack(k[0:3], axis=1)
        V = np.stack(k[3:6], axis=1)
        return P, V

    def _kin(self, t: Any, xp: Any = math) -> tuple[Any, ...]:
        r, (x0, y0, z0) = self.r, self._offset()
        s, ds, dds = _warp(t, self.T_d, xp)
        du, ddu = _TAU * ds, _TAU * dds
        du2 = du * du
        fx, fy, fz, gx, gy, gz, hx, hy, hz = self._shape(_TAU * s, xp)
        return (
            r * fx + x0, r * fy + y0, r * fz + z0,
            r * gx * du, r * gy * du, r * gz * du,
            r * (hx * du2 + gx * ddu), r * (hy * du2 + gy * ddu), r * (hz * du2 + gz * ddu),
        )  # fmt: skip


@dataclass(frozen=True)
class Paper67(_PaperLoop):
    """The paper's Eq. (67), a closed 3-D loop completed at t = T_d, starting at ``origin``.

    With s(t) = sin(0.5*pi*t/T_d)^2 and u = 2*pi*s, (x0, y0, z0) = origin:
    x = 3r cos(u) + r cos(3u) - 4r + x0, y = 3r sin(u) + r sin(3u) + y0,
    z = -2r sin(u) - r sin(2u) + z0. Speed is zero at t = 0 and t = T_d.

    Attributes:
        r: Size parameter [m].
        T_d: Task duration [s].
    """

    kind: ClassVar[str] = "paper67"
    r: float = 0.03
    T_d: float = 20.0

    def _shape(self, u: Any, xp: Any = math) -> tuple[Any, ...]:
        c1, s1, c2, s2 = xp.cos(u), xp.sin(u), xp.cos(2 * u), xp.sin(2 * u)
        c3, s3 = xp.cos(3 * u), xp.sin(3 * u)
        return (
            3 * c1 + c3 - 4, 3 * s1 + s3, -2 * s1 - s2,
            -3 * s1 - 3 * s3, 3 * c1 + 3 * c3, -2 * c1 - 2 * c2,
            -3 * c1 - 9 * c3, -3 * s1 - 9 * s3, 2 * s1 + 4 * s2,
        )  # fmt: skip


@dataclass(frozen=True)
class Paper68(_PaperLoop):
    """The paper's Eq. (68), a closed 3-D loop completed at t = T_d.

    With s(t) = sin(0.5*pi*t/T_d)^2, u = 2*pi*s, (x0, y0, z0) = origin, as printed:
    x = 2r sin(3u) - r sin(2u) - 4r + x0, y = -2r cos(3u) - r cos(2u) + y0,
    z = (2/3) r cos(3u) + (1/3) r cos(2u) - r + z0, which at t = 0 is origin + (-4r, -3r, 0).

    Interpretation: initPos is where the curve starts, as for Eq. (67), so with
    ``anchor="start"`` (default) the curve is shifted by (+4r, +3r, 0) and r_d(0) = origin
    exactly; ``anchor="paper"`` keeps the formula exactly as printed.

    Attributes:
        r: Size parameter [m].
        T_d: Task duration [s].
        anchor: "start" or "paper", see above.
    """

    kind: ClassVar[str] = "paper68"
    r: float = 0.03
    T_d: float = 30.0
    anchor: str = "start"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.anchor not in ("start", "paper"):
            raise ConfigError(f"trajectory.anchor must be 'start' or 'paper', got {self.anchor!r}")

    def _offset(self) -> Vec3:
        x0, y0, z0 = self.origin
        if self.anchor == "start":
            return (x0 + 4 * self.r, y0 + 3 * self.r, z0)
        return (x0, y0, z0)

    def _shape(self, u: Any, xp: Any = math) -> tuple[Any, ...]:
        c2, s2, c3, s3 = xp.cos(2 * u), xp.sin(2 * u), xp.cos(3 * u), xp.sin(3 * u)
        return (
            2 * s3 - s2 - 4, -2 * c3 - c2, (2 * c3 + c2) / 3 - 1,
            6 * c3 - 2 * c2, 6 * s3 + 2 * s2, -2 * s3 - 2 * s2 / 3,
            -18 * s3 + 4 * s2, 18 * c3 + 4 * c2, -6 * c3 - 4 * c2 / 3,
        )  # fmt: skip

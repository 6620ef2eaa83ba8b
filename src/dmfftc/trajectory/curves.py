"""Users' closed curves: a circle and a Lissajous figure."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from dmfftc.errors import ConfigError
from dmfftc.trajectory.base import _TAU, Vec3, _Analytic, _flag, _scalar, _vec3, _warp

__all__ = ["Circle", "Lissajous"]


@dataclass(frozen=True)
class Circle(_Analytic):
    """A circle through ``origin`` (a point ON the circle) in the plane orthogonal to ``normal``.

    The centre is origin - radius*u1, u1 being the unit vector orthogonal to ``normal`` obtained
    from the coordinate axis least aligned with it (first on ties); u2 = n x u1, so the motion is
    counter-clockwise about ``normal``. Phase phi = 2*pi*turns*sin(0.5*pi*t/period)^2 if
    ``smooth`` (zero speed at t = 0 and t = period, reverses afterwards), else 2*pi*turns*t/period.

    Attributes:
        radius: Radius [m].
        period: Time [s] to complete ``turns`` turns.
        normal: Plane normal (any non-zero length).
        turns: Number of turns done in ``period`` (> 0).
        smooth: Use the paper's smooth time warp.
        duration: Nominal duration [s]; defaults to ``period``.
    """

    kind: ClassVar[str] = "circle"
    radius: float = 0.03
    period: float = 10.0
    normal: Vec3 = (0.0, 0.0, 1.0)
    turns: float = 1.0
    smooth: bool = True
    duration: float | None = None
    _u1: Vec3 = field(init=False, repr=False, compare=False)
    _u2: Vec3 = field(init=False, repr=False, compare=False)
    _centre: Vec3 = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        set_ = object.__setattr__
        set_(self, "radius", _scalar("radius", self.radius, positive=True))
        set_(self, "period", _scalar("period", self.period, positive=True))
        set_(self, "turns", _scalar("turns", self.turns, positive=True))
        set_(self, "smooth", _flag("smooth", self.smooth))
        if self.duration is not None:
            set_(self, "duration", _scalar("duration", self.duration, positive=True))
        n = np.array(_vec3("normal", self.normal))
        set_(self, "normal", tuple(float(v) for v in n))
        norm = float(np.linalg.norm(n))
        if norm < 1e-12:
            raise ConfigError(f"trajectory.normal must be a non-zero vector, got {self.normal}")
        n /= norm
        e = np.zeros(3)
        e[int(np.argmin(np.abs(n)))] = 1.0
        u1 = e - float(e @ n) * n
        u1 /= np.linalg.norm(u1)
        u2 = np.cross(n, u1)
        set_(self, "_u1", tuple(float(v) for v in u1))
        set_(self, "_u2", tuple(float(v) for v in u2))
        set_(self, "_centre", tuple(float(v) for v in np.array(self.origin) - self.radius * u1))

    @property
    def centre(self) -> np.ndarray:
        """Centre of the circle [m], shape (3,)."""
        return np.array(self._centre)

    @property
    def nominal_duration(self) -> float:
        return self.period if self.duration is None else self.duration

    def _kin(self, t: float) -> tuple[float, ...]:
        k = _TAU * self.turns
        if self.smooth:
            s, ds, dds = _warp(t, self.period)
            ph, dph, ddph = k * s, k * ds, k * dds
        else:
            ph, dph, ddph = k * t / self.period, k / self.period, 0.0
        R, c, sn = self.radius, math.cos(ph), math.sin(ph)
        p1, p2, v1, v2 = R * c, R * sn, -R * dph * sn, R * dph * c
        a1, a2 = -R * (ddph * sn + dph * dph * c), R * (ddph * c - dph * dph * sn)
        u1, u2, o = self._u1, self._u2, self._centre
        return (
            *(o[i] + p1 * u1[i] + p2 * u2[i] for i in range(3)),
            *(v1 * u1[i] + v2 * u2[i] for i in range(3)),
            *(a1 * u1[i] + a2 * u2[i] for i in range(3)),
        )


@dataclass(frozen=True)
class Lissajous(_Analytic):
    """p(t) = origin + A*(sin(2*pi*f*t + ph) - sin(ph)) per axis; starts at ``origin``.

    Attributes:
        amplitude: Amplitudes A [m] per axis.
        frequency: Frequencies f [Hz] per axis (>= 0, at least one > 0).
        phase: Phases ph [rad] per axis.
        duration: Nominal duration [s]; defaults to the longest axis period 1/f.
    """

    kind: ClassVar[str] = "lissajous"
    amplitude: Vec3 = (0.03, 0.03, 0.02)
    frequency: Vec3 = (0.1, 0.2, 0.15)
    phase: Vec3 = (math.pi / 2, 0.0, 0.0)
    duration: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "amplitude", _vec3("amplitude", self.amplitude))
        object.__setattr__(self, "phase", _vec3("phase", self.phase))
        f = _vec3("frequency", self.frequency)
        for i, fi in enumerate(f):
            _scalar(f"frequency[{i}]", fi, nonneg=True)
        if max(f) <= 0.0:
            raise ConfigError(f"trajectory.frequency must have a component > 0 [Hz], got {f}")
        object.__setattr__(self, "frequency", f)
        if self.duration is not None:
            d = _scalar("duration", self.duration, positive=True)
            object.__setattr__(self, "duration", d)

    @property
    def nominal_duration(self) -> float:
        if self.duration is not None:
            return self.duration
        return 1.0 / min(f for f in self.frequency if f > 0.0)

    def _kin(self, t: float) -> tuple[float, ...]:
        p, v, a = [], [], []
        vals = zip(self.origin, self.amplitude, self.frequency, self.phase, strict=True)
        for o, A, f, ph in vals:
            w = _TAU * f
            sn, c = math.sin(w * t + ph), math.cos(w * t + ph)
            p.append(o + A * (sn - math.sin(ph)))
            v.append(A * w * c)
            a.append(-A * w * w * sn)
        return (*p, *v, *a)

"""Desired end-effector paths r_d(t) in R^3 with analytic first and second derivatives.

Every path is a frozen dataclass deriving from :class:`Trajectory`. ``origin`` is the paper's
``initPos`` [m]: the point where the path starts (except :class:`Paper68` with
``anchor="paper"``). :func:`trajectory_from_config` builds one from a ``[trajectory]`` table.
"""

from __future__ import annotations

import abc
import bisect
import csv
import dataclasses
import itertools
import math
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np

from dmfftc.errors import ConfigError, UnknownNameError

__all__ = [
    "TRAJECTORIES",
    "Circle",
    "Lissajous",
    "Paper67",
    "Paper68",
    "Polyline",
    "Trajectory",
    "trajectory_from_config",
]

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


def _warp(t: float, period: float) -> tuple[float, float, float]:
    """The paper's time warp s(t) = sin(0.5*pi*t/period)^2 and its two derivatives."""
    w = math.pi / period
    sh = math.sin(0.5 * w * t)
    return sh * sh, 0.5 * w * math.sin(w * t), 0.5 * w * w * math.cos(w * t)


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
        return dataclasses.replace(self, origin=tuple(origin))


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
    def _shape(self, u: float) -> tuple[float, ...]:
        """f(u), f'(u), f''(u) for r = 1: (fx, fy, fz, gx, gy, gz, hx, hy, hz)."""

    def _kin(self, t: float) -> tuple[float, ...]:
        r, (x0, y0, z0) = self.r, self._offset()
        s, ds, dds = _warp(t, self.T_d)
        du, ddu = _TAU * ds, _TAU * dds
        du2 = du * du
        fx, fy, fz, gx, gy, gz, hx, hy, hz = self._shape(_TAU * s)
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

    def _shape(self, u: float) -> tuple[float, ...]:
        c1, s1, c2, s2 = math.cos(u), math.sin(u), math.cos(2 * u), math.sin(2 * u)
        c3, s3 = math.cos(3 * u), math.sin(3 * u)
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

    def _shape(self, u: float) -> tuple[float, ...]:
        c2, s2, c3, s3 = math.cos(2 * u), math.sin(2 * u), math.cos(3 * u), math.sin(3 * u)
        return (
            2 * s3 - s2 - 4, -2 * c3 - c2, (2 * c3 + c2) / 3 - 1,
            6 * c3 - 2 * c2, 6 * s3 + 2 * s2, -2 * s3 - 2 * s2 / 3,
            -18 * s3 + 4 * s2, 18 * c3 + 4 * c2, -6 * c3 - 4 * c2 / 3,
        )  # fmt: skip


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


@dataclass(frozen=True)
class Polyline(_Analytic):
    """Straight segments from ``origin`` through each waypoint, minimum-jerk timed.

    Segment k (length L) lasts max(L/speed, 1e-3) [s] with s(tau) = 10tau^3 - 15tau^4 + 6tau^5,
    so velocity and acceleration are zero at every waypoint; the last point is held afterwards
    (and ``origin`` before t = 0).

    Attributes:
        waypoints: (N, 3) points [m], N >= 1.
        speed: Mean speed [m/s] on each segment.
        relative: Waypoints are offsets from ``origin`` (else absolute coordinates).
    """

    kind: ClassVar[str] = "polyline"
    waypoints: tuple[Vec3, ...] = ((0.03, 0.0, 0.0), (0.03, 0.03, 0.0))
    speed: float = 0.02
    relative: bool = True
    _points: tuple[Vec3, ...] = field(init=False, repr=False, compare=False)
    _starts: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _durations: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        set_ = object.__setattr__
        set_(self, "speed", _scalar("speed", self.speed, positive=True))
        set_(self, "relative", _flag("relative", self.relative))
        w = self.waypoints
        if isinstance(w, (str, bytes)) or not isinstance(w, (Sequence, np.ndarray)) or len(w) < 1:
            raise ConfigError(f"trajectory.waypoints must be a list of >= 1 [x, y, z], got {w!r}")
        wps = tuple(_vec3(f"waypoints[{i}]", p) for i, p in enumerate(w))
        set_(self, "waypoints", wps)
        o = self.origin
        pts = [o] + [(o[0] + p[0], o[1] + p[1], o[2] + p[2]) if self.relative else p for p in wps]
        starts, durs, t0 = [], [], 0.0
        for a, b in itertools.pairwise(pts):
            durs.append(max(math.dist(a, b) / self.speed, 1e-3))
            starts.append(t0)
            t0 += durs[-1]
        set_(self, "_points", tuple(pts))
        set_(self, "_starts", tuple(starts))
        set_(self, "_durations", tuple(durs))

    @property
    def knot_times(self) -> tuple[float, ...]:
        """Times [s] at which each waypoint is reached."""
        return tuple(s + d for s, d in zip(self._starts, self._durations, strict=True))

    @property
    def nominal_duration(self) -> float:
        return self._starts[-1] + self._durations[-1]

    def _kin(self, t: float) -> tuple[float, ...]:
        if t <= 0.0:
            return (*self._points[0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        k = bisect.bisect_right(self._starts, t) - 1
        d = self._durations[k]
        tau = (t - self._starts[k]) / d
        if tau >= 1.0:
            return (*self._points[k + 1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        t2 = tau * tau
        s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
        ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2) / d
        dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (d * d)
        a, b = self._points[k], self._points[k + 1]
        dl = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
        return (
            a[0] + s * dl[0], a[1] + s * dl[1], a[2] + s * dl[2],
            ds * dl[0], ds * dl[1], ds * dl[2],
            dds * dl[0], dds * dl[1], dds * dl[2],
        )  # fmt: skip

    @classmethod
    def from_csv(cls, path: str | Path, **kwargs: Any) -> Self:
        """Build from a CSV of waypoints [m]: header ``x,y,z`` or none, then 3 numbers a row.

        Blank lines and lines starting with ``#`` are skipped. Other keyword arguments go to the
        constructor. Raises ConfigError naming the file and line on any problem.
        """
        if "waypoints" in kwargs:
            raise ConfigError("trajectory: give either 'csv' or 'waypoints', not both")
        try:
            text = Path(path).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"trajectory.csv: cannot read '{path}': {exc}") from exc
        rows: list[Vec3] = []
        for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
            cells = [c.strip() for c in row]
            if not any(cells) or cells[0].startswith("#"):
                continue
            if not rows and [c.lower() for c in cells] == ["x", "y", "z"]:
                continue
            try:
                x, y, z = (float(c) for c in cells)
                if not all(math.isfinite(v) for v in (x, y, z)):
                    raise ValueError
            except ValueError:
                raise ConfigError(
                    f"trajectory.csv: '{path}' line {lineno}: expected header 'x,y,z' or "
                    f"3 finite numbers, got {','.join(row)!r}"
                ) from None
            rows.append((x, y, z))
        if not rows:
            raise ConfigError(f"trajectory.csv: '{path}' has no waypoint rows")
        return cls(waypoints=tuple(rows), **kwargs)


TRAJECTORIES: Mapping[str, type[Trajectory]] = types.MappingProxyType(
    {c.kind: c for c in (Paper67, Paper68, Circle, Lissajous, Polyline)}
)


def _tuplify(value: Any) -> Any:
    if isinstance(value, (list, tuple)):
        return tuple(_tuplify(v) for v in value)
    return value


def trajectory_from_config(params: Mapping[str, Any], base_dir: Path | None = None) -> Trajectory:
    """Build a trajectory from a config table such as ``{"kind": "circle", "radius": 0.05}``.

    Args:
        params: ``kind`` (one of :data:`TRAJECTORIES`) plus fields of that class; ``origin`` is
            not accepted (use :meth:`Trajectory.anchored`). Lists become tuples. For
            ``polyline``, ``csv = "file.csv"`` may replace ``waypoints``.
        base_dir: Directory that a relative ``csv`` path is relative to (default: cwd).

    Raises:
        UnknownNameError: Unknown kind.
        ConfigError: Unknown key or invalid value.
    """
    allowed_kinds = ", ".join(sorted(TRAJECTORIES))
    if not isinstance(params, Mapping) or "kind" not in params:
        raise ConfigError(f"trajectory.kind is required; allowed: {allowed_kinds}")
    kind = params["kind"]
    if not isinstance(kind, str) or kind not in TRAJECTORIES:
        raise UnknownNameError(f"trajectory.kind: unknown kind {kind!r}; allowed: {allowed_kinds}")
    cls = TRAJECTORIES[kind]
    names = [f.name for f in dataclasses.fields(cls) if f.init and f.name != "origin"]
    if cls is Polyline:
        names.append("csv")
    kwargs = {k: _tuplify(v) for k, v in params.items() if k != "kind"}
    for key in kwargs:
        if key not in names:
            raise ConfigError(
                f"trajectory: unknown key {key!r} for kind {kind!r}; allowed: {', '.join(names)}"
            )
    if "csv" in kwargs:
        csv_path = Path(str(kwargs.pop("csv")))
        if base_dir is not None and not csv_path.is_absolute():
            csv_path = Path(base_dir) / csv_path
        return Polyline.from_csv(csv_path, **kwargs)
    return cls(**kwargs)

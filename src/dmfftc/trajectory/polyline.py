"""A polyline through waypoints (also from a CSV file), minimum-jerk timed."""

from __future__ import annotations

import bisect
import csv
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np

from dmfftc.errors import ConfigError
from dmfftc.trajectory.base import Vec3, _Analytic, _flag, _scalar, _vec3

__all__ = ["Polyline"]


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

"""Desired end-effector paths r_d(t) in R^3 with analytic first and second derivatives.

Every path is a frozen dataclass deriving from :class:`Trajectory`. ``origin`` is the paper's
``initPos`` [m]: the point where the path starts (except :class:`Paper68` with
``anchor="paper"``). :func:`trajectory_from_config` builds one from a ``[trajectory]`` table.
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dmfftc.errors import ConfigError, UnknownNameError
from dmfftc.trajectory.base import Trajectory
from dmfftc.trajectory.curves import Circle, Lissajous
from dmfftc.trajectory.paper import Paper67, Paper68
from dmfftc.trajectory.polyline import Polyline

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

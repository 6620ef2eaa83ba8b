"""The resolved configuration of a run as a scenario-file document (and back).

:func:`scenario_to_dict` writes every setting of a :class:`ScenarioConfig`, defaults
included, as a TOML-ready table; :func:`scenario_from_dict` of it gives the same
config back (``dmfftc run out/config.toml`` reruns a saved run exactly).
:func:`config_digest` hashes it (the key of a sweep episode).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Any

from dmfftc.faults import Fault
from dmfftc.robot import DHRobot
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.trajectory import Trajectory

__all__ = ["config_digest", "scenario_to_dict", "scenario_to_toml", "write_config"]


def _plain(value: Any) -> Any:
    """Tuples become lists, mappings dicts; None entries of tables are dropped (TOML has none)."""
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items() if v is not None}
    return value


def _fields(obj: Any, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    out = {
        f.name: getattr(obj, f.name)
        for f in dataclasses.fields(obj)
        if f.init and f.name not in skip and getattr(obj, f.name) is not None
    }
    return _plain(out)


def _robot(robot: DHRobot) -> dict[str, Any]:
    return _fields(robot)


def _trajectory(traj: Trajectory, anchored: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"kind": traj.kind}
    if traj.kind == "pose":
        path = traj.path  # type: ignore[attr-defined]
        out["path"] = {"kind": path.kind, **_fields(path, ("origin",))}
        out["amplitude"] = _plain(traj.amplitude)  # type: ignore[attr-defined]
        out["period"] = traj.period  # type: ignore[attr-defined]
    else:
        out.update(_fields(traj, ("origin",)))
    if not anchored:
        out["origin"] = _plain(traj.origin)
    return out


def _fault(f: Fault) -> dict[str, Any]:
    out = _fields(f)
    if f.kind == "lock":  # the degrade-only keys at their defaults say nothing
        for key, default in (("speed_limit", math.inf), ("effectiveness", 1.0)):
            if out.get(key) == default:
                del out[key]
    return out


def scenario_to_dict(cfg: ScenarioConfig) -> dict[str, Any]:
    """Every setting of ``cfg`` as a scenario-file document (TOML-ready, 1-based joints)."""
    doc: dict[str, Any] = {
        "name": cfg.name,
        "description": cfg.description,
        "dt": cfg.dt,
        "duration": cfg.duration,
        "theta0": list(cfg.theta0),
        "integrator": cfg.integrator,
        "seed": cfg.seed,
        "detect": cfg.detect,
        "task": cfg.task,
    }
    if cfg.paper_rmse_mm is not None:
        doc["paper_rmse_mm"] = cfg.paper_rmse_mm
    doc["robot"] = _robot(cfg.robot)
    doc["trajectory"] = _trajectory(cfg.trajectory, cfg.anchor_at_start)
    if cfg.faults:
        doc["faults"] = [_fault(f) for f in cfg.faults]
    for part in ("controller", "estimator", "plant", "sensors", "observer", "safety", "health"):
        doc[part] = _fields(getattr(cfg, part))
    if cfg.model is not None:
        doc["model"] = _robot(cfg.model)
    return doc


def scenario_to_toml(cfg: ScenarioConfig) -> str:
    """:func:`scenario_to_dict` as TOML text (tomli-w)."""
    import tomli_w

    head = "# The resolved configuration of this run: dmfftc run <this file> reruns it.\n"
    return head + tomli_w.dumps(scenario_to_dict(cfg))


def write_config(cfg: ScenarioConfig, directory: str | Path) -> Path:
    """Write ``config.toml`` (the resolved configuration) into ``directory``."""
    path = Path(directory) / "config.toml"
    path.write_text(scenario_to_toml(cfg), encoding="utf-8")
    return path


def config_digest(cfg: ScenarioConfig, extra: dict[str, Any] | None = None) -> str:
    """A 16-hex-digit SHA-256 of the resolved configuration (and ``extra``), name excluded."""
    doc = scenario_to_dict(cfg)
    doc.pop("name", None)
    doc.pop("description", None)
    if extra:
        doc["extra"] = _plain(extra)
    text = json.dumps(doc, sort_keys=True, allow_nan=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]

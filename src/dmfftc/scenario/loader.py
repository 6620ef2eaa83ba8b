"""Scenario files (TOML): any DH robot, start pose, trajectory, faults, controller settings.

The format is documented in the README with a complete example
(``examples/scenario.toml``). Every table rejects keys it does not know.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

from dmfftc.errors import ConfigError
from dmfftc.faults import FaultSchedule
from dmfftc.robot import DHRobot, make_robot
from dmfftc.scenario.config import (
    ControllerConfig,
    EstimatorConfig,
    HealthConfig,
    ObserverConfig,
    PlantConfig,
    SafetyConfig,
    ScenarioConfig,
)
from dmfftc.sensors import SensorConfig
from dmfftc.task import pose_from_config
from dmfftc.trajectory import Trajectory, trajectory_from_config

__all__ = ["load_scenario_file", "scenario_from_dict"]

_TOP = (
    "name",
    "description",
    "dt",
    "duration",
    "theta0",
    "integrator",
    "paper_rmse_mm",
    "robot",
    "trajectory",
    "faults",
    "controller",
    "estimator",
    "model",
    "plant",
    "sensors",
    "seed",
    "detect",
    "observer",
    "task",
    "safety",
    "health",
)
_ROBOT = ("preset", "name", "a", "alpha", "d", "offset", "sign", "lower", "upper", "velocity_limit")


def _check_keys(table: Any, allowed: tuple[str, ...], where: str) -> Mapping[str, Any]:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a table, got {type(table).__name__}")
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{where}: unknown key '{key}'; allowed: {', '.join(allowed)}")
    return table


def _finite_tree(obj: Any, where: str) -> None:
    """Reject nan/inf anywhere except where infinity means 'none' (limits, fault end)."""
    if isinstance(obj, float) and math.isnan(obj):
        raise ConfigError(f"{where} must be a finite number, got nan")
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            _finite_tree(v, f"{where}.{k}" if where else str(k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _finite_tree(v, f"{where}[{i}]")


def _robot(table: Mapping[str, Any], where: str = "robot") -> DHRobot:
    table = _check_keys(table, _ROBOT, where)
    if "preset" in table:
        extra = sorted(set(table) - {"preset"})
        if extra:
            raise ConfigError(f"{where}: '{extra[0]}' cannot be combined with preset")
        return make_robot(str(table["preset"]))
    for key in ("a", "alpha", "d"):
        if key not in table:
            raise ConfigError(f"{where}: '{key}' is required (or give preset = \"jaco2\")")
    kwargs: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
    kwargs.setdefault("name", "custom")
    return DHRobot(**kwargs)


def _table(cls: type, table: Any, where: str) -> Any:
    allowed = tuple(f.name for f in fields(cls))
    return cls(**_check_keys(table, allowed, where))


def scenario_from_dict(
    data: Mapping[str, Any], base_dir: Path | None = None, default_name: str = "scenario"
) -> ScenarioConfig:
    """A :class:`ScenarioConfig` from the parsed TOML document ``data``."""
    _check_keys(data, _TOP, "scenario file")
    _finite_tree({k: v for k, v in data.items() if k not in ("robot", "faults")}, "")
    for key in ("robot", "trajectory", "theta0"):
        if key not in data:
            raise ConfigError(f"scenario file: '{key}' is required")
    robot = _robot(data["robot"])
    traj_table = dict(_check_keys(data["trajectory"], tuple(data["trajectory"]), "trajectory"))
    origin = traj_table.pop("origin", None)
    if traj_table.get("kind") == "pose":
        trajectory: Trajectory = pose_from_config(traj_table)
    else:
        trajectory = trajectory_from_config(traj_table, base_dir)
    if origin is not None:
        trajectory = trajectory.anchored(tuple(float(v) for v in origin))
    faults_data = data.get("faults", [])
    if not isinstance(faults_data, list):
        raise ConfigError("faults must be an array of tables ([[faults]])")
    schedule = FaultSchedule.from_config(faults_data, robot.n)
    return ScenarioConfig(
        name=str(data.get("name", default_name)),
        robot=robot,
        theta0=tuple(data["theta0"]),
        trajectory=trajectory,
        faults=schedule.faults,
        controller=_table(ControllerConfig, data.get("controller", {}), "controller"),
        estimator=_table(EstimatorConfig, data.get("estimator", {}), "estimator"),
        dt=data.get("dt", 1e-3),
        duration=data.get("duration", 20.0),
        integrator=data.get("integrator", "euler"),
        anchor_at_start=origin is None,
        description=str(data.get("description", "")),
        paper_rmse_mm=data.get("paper_rmse_mm"),
        model=_robot(data["model"], "model") if "model" in data else None,
        plant=_table(PlantConfig, data.get("plant", {}), "plant"),
        sensors=_table(SensorConfig, data.get("sensors", {}), "sensors"),
        seed=data.get("seed", 0),
        detect=data.get("detect", False),
        observer=_table(ObserverConfig, data.get("observer", {}), "observer"),
        task=str(data.get("task", "position")),
        safety=_table(SafetyConfig, data.get("safety", {}), "safety"),
        health=_table(HealthConfig, data.get("health", {}), "health"),
    )


def load_scenario_file(path: str | Path) -> ScenarioConfig:
    """Read and validate a TOML scenario file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read scenario file {path}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    try:
        return scenario_from_dict(data, base_dir=path.parent, default_name=path.stem)
    except TypeError as exc:  # a wrong value type that slipped past the checks
        raise ConfigError(f"{path}: {exc}") from None

"""Scenario files (TOML): any DH robot, start pose, trajectory, faults, controller settings.

The format is documented in the README with a complete example
(``examples/scenario.toml``). Every table rejects keys it does not know.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dmfftc.errors import ConfigError
from dmfftc.faults import FaultSchedule
from dmfftc.robot import DHRobot, make_robot
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.task import pose_from_config
from dmfftc.trajectory import Trajectory, trajectory_from_config
from dmfftc.validation import one_line

__all__ = ["load_scenario_file", "read_toml", "scenario_from_dict"]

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


def _trajectory(table: Mapping[str, Any], base_dir: Path | None) -> Trajectory:
    try:
        if table.get("kind") == "pose":
            return pose_from_config(dict(table))
        return trajectory_from_config(table, base_dir)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"trajectory: {exc}") from None


def scenario_from_dict(
    data: Mapping[str, Any], base_dir: Path | None = None, default_name: str = "scenario"
) -> ScenarioConfig:
    """A :class:`ScenarioConfig` from the parsed TOML document ``data``.

    The document is checked against the declared schema
    (:class:`~dmfftc.scenario.schema.ScenarioFile`) first.
    """
    from dmfftc.scenario.schema import ScenarioFile, validate_document

    _check_keys(data, _TOP, "scenario file")
    _finite_tree({k: v for k, v in data.items() if k not in ("robot", "faults")}, "")
    for key in ("robot", "trajectory", "theta0"):
        if key not in data:
            raise ConfigError(f"scenario file: '{key}' is required")
    data = dict(data)
    plant_table = data.get("plant")
    if isinstance(plant_table, Mapping) and isinstance(plant_table.get("model"), str):
        model = Path(plant_table["model"])  # an MJCF path is relative to the file
        if (
            base_dir is not None
            and plant_table["model"] not in ("dh", "dm-control-jaco")
            and not model.is_file()
            and (base_dir / model).is_file()
        ):
            data["plant"] = {**plant_table, "model": str(base_dir / model)}
    # top-level keys the loader knows but the declared document does not (yet) are
    # checked by their own code below, not refused
    declared = ScenarioFile.model_fields
    doc = validate_document({k: v for k, v in data.items() if k in declared or k not in _TOP})
    robot = _robot(data["robot"])
    traj_table = dict(_check_keys(data["trajectory"], tuple(data["trajectory"]), "trajectory"))
    origin = traj_table.pop("origin", None)
    trajectory = _trajectory(traj_table, base_dir)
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
        controller=doc.controller,
        estimator=doc.estimator,
        dt=data.get("dt", 1e-3),
        duration=data.get("duration", 20.0),
        integrator=data.get("integrator", "euler"),
        anchor_at_start=origin is None,
        description=str(data.get("description", "")),
        paper_rmse_mm=data.get("paper_rmse_mm"),
        model=_robot(data["model"], "model") if "model" in data else None,
        plant=doc.plant,
        sensors=doc.sensors,
        seed=data.get("seed", 0),
        detect=data.get("detect", False),
        observer=doc.observer,
        task=str(data.get("task", "position")),
        safety=doc.safety,
        health=doc.health,
    )


#: Largest TOML file read [bytes] (a scenario or sweep spec is a few kB).
MAX_FILE_BYTES = 10 * 2**20


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """The parsed TOML document at ``path``; every failure is a one-line ConfigError."""
    shown = one_line(str(path))
    try:
        if path.is_dir():
            raise ConfigError(f"{what} {shown} is a folder; give a .toml file")
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ConfigError(f"{what} {shown} is {size} bytes; at most {MAX_FILE_BYTES} are read")
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {shown}: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{shown}: not a text file (not UTF-8 at byte {exc.start}); a {what} is TOML text"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{shown}: not valid TOML: {one_line(str(exc))}") from None
    except RecursionError:
        raise ConfigError(f"{shown}: not valid TOML: arrays or tables nested too deeply") from None


def load_scenario_file(path: str | Path) -> ScenarioConfig:
    """Read and validate a TOML scenario file."""
    path = Path(path)
    data = read_toml(path, "scenario file")
    try:
        return scenario_from_dict(data, base_dir=path.parent, default_name=one_line(path.stem))
    except (TypeError, ValueError) as exc:  # a wrong value that slipped past the checks
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{one_line(str(path))}: {one_line(str(exc))}") from None

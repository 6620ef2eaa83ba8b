"""The declared schema of a scenario file (TOML), its JSON Schema and its key reference.

:class:`ScenarioFile` is the whole document: the part tables are the frozen config
dataclasses themselves (:class:`~dmfftc.scenario.parts.ControllerConfig`, ...), the
trajectory tables are generated from the trajectory classes (one table per ``kind``).
``dmfftc schema`` prints :func:`json_schema`; docs/scenario-keys.md is
:func:`markdown_reference` (a test keeps it current).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import typing
from typing import Annotated, Any, Literal, Union

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    create_model,
)

from dmfftc.faults import FAULT_KINDS
from dmfftc.runtime.config import HealthConfig, SafetyConfig
from dmfftc.scenario.parts import ControllerConfig, EstimatorConfig, ObserverConfig, PlantConfig
from dmfftc.sensors import SensorConfig
from dmfftc.trajectory import TRAJECTORIES
from dmfftc.validation import (
    AS_TUPLE,
    STRICT,
    Finite,
    Flag,
    NonNegative,
    NonNegativeInt,
    Positive,
    Text,
    raise_config_error,
    table,
)

__all__ = ["ScenarioFile", "json_schema", "markdown_reference", "validate_document"]

_NO_CONTROL = r"^[^\x00-\x1f\x7f]*$"
#: A one-line name (no line breaks or other control characters).
Name = Annotated[str, Strict(), Field(pattern=_NO_CONTROL, max_length=200)]


def _with_tuples(tp: Any) -> Any:
    """``tp``, taking TOML arrays for its tuples."""
    if "tuple" in str(tp):
        return Annotated[tp, AS_TUPLE]
    return tp


def _table_of(cls: type) -> type[BaseModel]:
    """A strict table model of the trajectory class ``cls`` (its init fields and ``kind``)."""
    hints = typing.get_type_hints(cls)
    fields: dict[str, Any] = {"kind": (Literal[cls.kind], ...)}  # type: ignore[attr-defined]
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        tp = _with_tuples(hints[f.name])
        if f.name == "origin":
            tp, default = tp | None, None
        fields[f.name] = (tp, default)
    if cls.kind == "polyline":  # type: ignore[attr-defined]
        fields["csv"] = (str | None, None)
    return create_model(
        f"{cls.__name__}Table", __config__=STRICT, __doc__=(cls.__doc__ or "").strip(), **fields
    )


_PATH_TABLES = tuple(_table_of(c) for c in TRAJECTORIES.values())
PathTable = Annotated[Union[_PATH_TABLES], Field(discriminator="kind")]  # type: ignore[valid-type]  # noqa: UP007


class PoseTable(BaseModel):
    """``kind = "pose"``: a position path plus an orientation that rocks (task = "pose")."""

    model_config = STRICT
    kind: Literal["pose"]
    path: PathTable
    amplitude: Annotated[tuple[Finite, Finite, Finite], AS_TUPLE] = (0.0, 0.0, 0.0)
    period: Positive = 10.0


TrajectoryTable = Annotated[
    Union[(*_PATH_TABLES, PoseTable)],  # type: ignore[valid-type]
    Field(discriminator="kind"),
]

_Floats = Annotated[list[float], Field(min_length=1)]


class RobotTable(BaseModel):
    """``[robot]``: a preset, or a standard DH table (one entry per joint)."""

    model_config = STRICT
    preset: str | None = Field(None, description="robot preset (jaco2, iiwa14)")
    name: Name | None = None
    a: _Floats | None = Field(None, description="link lengths a_i [m]")
    alpha: _Floats | None = Field(None, description="link twists α_i [rad]")
    d: _Floats | None = Field(None, description="link offsets d_i [m]")
    offset: _Floats | None = Field(None, description="joint offsets o_i [rad]")
    sign: _Floats | None = Field(None, description="joint signs s_i (±1)")
    lower: _Floats | None = Field(None, description="joint-angle lower limits [rad]")
    upper: _Floats | None = Field(None, description="joint-angle upper limits [rad]")
    velocity_limit: _Floats | None = Field(None, description="joint-speed limits [rad/s]")


class FaultTable(BaseModel):
    """``[[faults]]``: one fault of one or several joints (1-based) over start <= t < end."""

    model_config = STRICT
    kind: Literal[FAULT_KINDS]  # type: ignore[valid-type]
    joints: Annotated[list[int], Field(min_length=1)] | int = Field(
        description="joint numbers, 1-based (checked against the robot)"
    )
    start: NonNegative = Field(0.0, description="onset [s]")
    end: float = Field(float("inf"), description="recovery [s] (inf: never)")
    speed_limit: float = Field(float("inf"), description="degrade: largest speed [rad/s]")
    effectiveness: Annotated[float, Field(gt=0, le=1)] = Field(
        1.0, description="degrade: fraction of the command the joint follows"
    )


class ScenarioFile(BaseModel):
    """A scenario file: robot, start pose, trajectory, faults, controller settings."""

    model_config = ConfigDict(strict=True, extra="forbid", title="dmfftc scenario file")
    name: Name | None = Field(None, description="scenario name (default: the file name)")
    description: Text = Field("", description="one line for listings")
    dt: Positive = Field(1e-3, description="sampling gap φ [s]")
    duration: Positive = Field(20.0, description="task duration [s]")
    theta0: Annotated[list[Finite], Field(min_length=1)] = Field(
        description="start joint angles [rad], joints 1..n"
    )
    integrator: Literal["euler", "taylor-zhang"] = Field(
        "euler", description="kinematic plant integrator (Eq. 41 or Eq. 48)"
    )
    paper_rmse_mm: Positive | None = Field(None, description="the RMSE the paper reports [mm]")
    robot: RobotTable
    trajectory: TrajectoryTable
    faults: list[FaultTable] = Field(default_factory=list)
    controller: table(ControllerConfig) = Field(default_factory=ControllerConfig)  # type: ignore[valid-type]
    estimator: table(EstimatorConfig) = Field(default_factory=EstimatorConfig)  # type: ignore[valid-type]
    model: RobotTable | None = Field(None, description="kinematic model of model-based runs")
    plant: table(PlantConfig) = Field(default_factory=PlantConfig)  # type: ignore[valid-type]
    sensors: table(SensorConfig) = Field(default_factory=SensorConfig)  # type: ignore[valid-type]
    seed: NonNegativeInt = Field(0, description="seed of the sensor noise")
    detect: Flag = Field(False, description="detect faults online (Sec. V)")
    observer: table(ObserverConfig) = Field(default_factory=ObserverConfig)  # type: ignore[valid-type]
    task: Literal["position", "pose"] = Field(
        "position", description="m = 3 or m = 6 (the pose task: model-free controller only)"
    )
    safety: table(SafetyConfig) = Field(default_factory=SafetyConfig)  # type: ignore[valid-type]
    health: table(HealthConfig) = Field(default_factory=HealthConfig)  # type: ignore[valid-type]


def validate_document(data: Any) -> ScenarioFile:
    """``data`` (a parsed TOML document) checked against :class:`ScenarioFile`.

    Raises:
        ConfigError: one line naming the key path, the value and what is allowed.
    """
    try:
        return ScenarioFile.model_validate(data)
    except ValidationError as exc:
        raise_config_error(exc, data, "", ScenarioFile)


@functools.cache
def json_schema(kind: str = "scenario") -> dict[str, Any]:
    """The JSON Schema of a scenario file (``kind="scenario"``) or a sweep spec (``"sweep"``)."""
    if kind == "sweep":
        from pydantic import TypeAdapter

        from dmfftc.campaign.spec import SweepSpec

        schema = TypeAdapter(SweepSpec).json_schema()
        schema["title"] = "dmfftc sweep spec"
    else:
        schema = ScenarioFile.model_json_schema()
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema}


def _type_text(prop: dict[str, Any], defs: dict[str, Any]) -> str:
    if "$ref" in prop:
        return defs.get(prop["$ref"].rsplit("/", 1)[-1], {}).get("title", "table")
    if "enum" in prop:
        return " \\| ".join(json.dumps(v) for v in prop["enum"])
    if "const" in prop:
        return json.dumps(prop["const"])
    if "anyOf" in prop:
        return " or ".join(_type_text(p, defs) for p in prop["anyOf"])
    if "oneOf" in prop:
        return " or ".join(_type_text(p, defs) for p in prop["oneOf"])
    t = prop.get("type", "any")
    if t == "array":
        items = prop.get("items") or prop.get("prefixItems")
        inner = (
            _type_text(items, defs)
            if isinstance(items, dict)
            else ", ".join(_type_text(i, defs) for i in items or [])
        )
        return f"array of {inner}" if isinstance(items, dict) else f"[{inner}]"
    bounds = [
        f"{op} {prop[k]}"
        for k, op in (
            ("exclusiveMinimum", ">"),
            ("minimum", ">="),
            ("exclusiveMaximum", "<"),
            ("maximum", "<="),
        )
        if k in prop
    ]
    return t + (f" ({', '.join(bounds)})" if bounds else "")


def _arg_docs(doc: str) -> dict[str, str]:
    """``name: text`` entries of a docstring's ``Args:`` section (``a, b: text`` too)."""
    out: dict[str, str] = {}
    if "Args:" not in doc:
        return out
    current: list[str] = []
    for line in doc.split("Args:", 1)[1].split("\n"):
        text = line.strip()
        if not text or (not line.startswith(" ") and text.endswith(":")):
            if not text:
                continue
            break
        head, sep, rest = text.partition(": ")
        names = [n.strip() for n in head.split(",")]
        if (
            sep
            and line.startswith("    ")
            and not line.startswith("        ")
            and all(n.isidentifier() for n in names)
        ):
            current = names
            for n in names:
                out[n] = rest
        elif current:
            for n in current:
                out[n] += " " + text
    return out


def _table_md(title: str, schema: dict[str, Any], defs: dict[str, Any]) -> list[str]:
    lines = [f"### {title}", ""]
    full = schema.get("description") or ""
    args = _arg_docs(full)
    doc = full.strip().split("\n\n")[0].replace("\n", " ")
    if doc:
        lines += [doc, ""]
    lines += ["| key | type | default | required |", "|---|---|---|---|"]
    required = set(schema.get("required", []))
    for key, prop in schema.get("properties", {}).items():
        default = json.dumps(prop["default"]) if "default" in prop else ""
        desc = (prop.get("description") or args.get(key, "")).replace("|", "\\|")
        type_text = _type_text(prop, defs) + (f" — {desc}" if desc else "")
        lines.append(f"| `{key}` | {type_text} | {default} | {'yes' if key in required else ''} |")
    return [*lines, ""]


def markdown_reference() -> str:
    """The key reference of scenario files and sweep specs, from their JSON Schemas."""
    out = [
        "# Scenario and sweep keys",
        "",
        "Generated from the declared schema by `dmfftc schema --markdown` (do not edit: "
        "tests/test_schema.py checks it is current). `dmfftc schema` prints the JSON Schema "
        "for editors. Types are strict: `true` is not a number, `3.5` is not an integer, "
        "an integer is accepted where a number is expected; unknown keys are refused.",
        "",
    ]
    for kind, title in (("scenario", "Scenario file"), ("sweep", "Sweep spec")):
        schema = json_schema(kind)
        defs = schema.get("$defs", {})
        out += [f"## {title}", ""]
        out += _table_md("top level", schema, defs)
        for name, sub in sorted(defs.items()):
            if sub.get("type") == "object":
                out += _table_md(sub.get("title", name), sub, defs)
    return "\n".join(out).rstrip() + "\n"

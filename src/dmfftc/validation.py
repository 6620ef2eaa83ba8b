"""Declared validation of configuration (pydantic v2): strict types, unknown keys refused.

The configuration dataclasses (``ControllerConfig``, ``SensorConfig``, ...) are
``pydantic.dataclasses.dataclass(frozen=True, config=STRICT)`` with their constraints
declared as ``Annotated[..., Field(...)]``. Strict mode refuses ``"1"`` or ``true``
where a number is expected and ``3.5`` where an integer is expected; an integer is
accepted where a float is expected (TOML's ``dt = 1`` is 1.0 s).

:func:`config_errors` makes a class raise :class:`~dmfftc.errors.ConfigError` with one
line (the key path, the value, and what is allowed) instead of pydantic's
multi-line :class:`pydantic.ValidationError`; :func:`format_error` is that line.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from collections.abc import Callable, Mapping, Sequence
from typing import Annotated, Any, TypeVar

from pydantic import BeforeValidator, ConfigDict, Field, Strict, ValidationError

from dmfftc.errors import ConfigError

__all__ = [
    "AS_TUPLE",
    "STRICT",
    "Finite",
    "Flag",
    "NonNegative",
    "NonNegativeInt",
    "Positive",
    "PositiveInt",
    "Text",
    "config_errors",
    "format_error",
    "member_of",
    "one_line",
    "positive",
    "table",
    "tuple_of",
]

#: The configuration of every declared config class: strict types, unknown keys refused.
STRICT = ConfigDict(strict=True, extra="forbid")


def _as_tuple(value: Any) -> Any:
    """TOML arrays arrive as lists; the frozen configs keep tuples."""
    if isinstance(value, list):
        return tuple(_as_tuple(v) for v in value)
    return value


T = TypeVar("T")

#: A finite number.
Finite = Annotated[float, Strict(), Field(allow_inf_nan=False)]
#: A finite number > 0.
Positive = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
#: A finite number >= 0.
NonNegative = Annotated[float, Strict(), Field(ge=0, allow_inf_nan=False)]
#: An integer >= 1.
PositiveInt = Annotated[int, Strict(), Field(ge=1)]
#: An integer >= 0.
NonNegativeInt = Annotated[int, Strict(), Field(ge=0)]
#: A string (never a number).
Text = Annotated[str, Strict()]
#: ``true`` or ``false`` (never a number).
Flag = Annotated[bool, Strict()]


def member_of(names: Sequence[str]) -> Callable[[str], str]:
    """An ``AfterValidator`` function: the value must be one of ``names``."""

    def check(value: str) -> str:
        if value not in names:
            raise ValueError(f"must be one of {', '.join(repr(n) for n in names)}")
        return value

    return check


#: Put before a ``tuple[...]`` annotation: it also takes a list (a TOML array).
AS_TUPLE = BeforeValidator(_as_tuple)


def tuple_of(item: Any) -> Any:
    """``tuple[item, ...]`` that also takes a list (a TOML array), for dynamic types."""
    return Annotated[tuple[item, ...], AS_TUPLE]


def table(cls: type) -> Any:
    """``cls`` (a strict config dataclass) that is also built from a TOML table (a dict).

    A strict pydantic dataclass nested in another model takes only instances; this
    builds the instance from a table first, through ``cls``'s own validation.
    """

    def build(value: Any) -> Any:
        return cls(**value) if isinstance(value, dict) else value

    return Annotated[cls, BeforeValidator(build)]


def one_line(text: str) -> str:
    """``text`` with line breaks and other control characters escaped (one line)."""
    out = []
    for ch in text:
        if ch == "\n":
            out.append("\\n")
        elif ch == "\r":
            out.append("\\r")
        elif ch == "\t" or ch.isprintable():
            out.append(ch)
        else:
            out.append(ch.encode("unicode_escape").decode("ascii"))
    return "".join(out)


def _show(value: Any) -> str:
    text = repr(value)
    if isinstance(value, bool):
        text = "true" if value else "false"
    if len(text) > 60:
        text = text[:57] + "..."
    return one_line(text)


def _fields_of(tp: Any) -> dict[str, Any] | None:
    """Field name -> type of a dataclass or pydantic model ``tp`` (None if neither)."""
    tp = _strip(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        try:
            hints = typing.get_type_hints(tp, include_extras=True)
        except (NameError, TypeError):  # unresolvable hints: no list of keys
            hints = {}
        return {f.name: hints.get(f.name, Any) for f in dataclasses.fields(tp) if f.init}
    model_fields = getattr(tp, "model_fields", None)
    if isinstance(model_fields, Mapping):
        return {k: f.annotation for k, f in model_fields.items()}
    return None


def _strip(tp: Any) -> Any:
    while typing.get_origin(tp) is Annotated:
        tp = typing.get_args(tp)[0]
    return tp


def _child(tp: Any, key: Any, value: Any) -> Any:
    """The declared type under ``key`` of ``tp`` (best effort; Any when unknown)."""
    tp = _strip(tp)
    origin = typing.get_origin(tp)
    if origin in (list, tuple, Sequence) and isinstance(key, int):
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        return args[0] if args else Any
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        kind = value.get("kind") if isinstance(value, Mapping) else None
        for arg in typing.get_args(tp):
            fields = _fields_of(arg)
            if fields is None:
                continue
            literal = typing.get_args(_strip(fields.get("kind", Any)))
            if kind is None or kind in literal:
                return fields.get(key, Any)
        return Any
    fields = _fields_of(tp)
    return fields.get(key, Any) if fields else Any


def format_error(exc: ValidationError, where: str = "", root: Any = None) -> str:
    """One line for the first error of ``exc``: key path, value given, what is allowed.

    Args:
        exc: the pydantic error.
        where: prefix of the key path (``controller``, ``sweep``, ...).
        root: the validated type, to list the allowed keys of a table.
    """
    errors = exc.errors()
    err = errors[0]
    loc = list(err["loc"])
    data: Any = getattr(exc, "_dmfftc_input", None)
    parts: list[str] = [where] if where else []
    tp, cur = root, data
    path_types: list[Any] = [tp]
    for i, x in enumerate(loc):
        last = i == len(loc) - 1
        if isinstance(x, int):
            parts.append(f"entry {x + 1}")
            tp = _child(tp, x, cur)
            cur = cur[x] if isinstance(cur, Sequence) and x < len(cur) else None
        elif not (isinstance(cur, Mapping) and x in cur) and not last:
            continue  # a union member's tag, not a key of the file
        else:
            parts.append(str(x))
            tp = _child(tp, x, cur)
            cur = cur.get(x) if isinstance(cur, Mapping) else None
        path_types.append(tp)
    path = ".".join(parts).replace(".entry ", " entry ")
    kind = err["type"]
    more = ""
    if kind in ("extra_forbidden", "unexpected_keyword_argument"):
        parent = ".".join(parts[:-1]).replace(".entry ", " entry ") or "scenario file"
        allowed = _fields_of(path_types[-2]) if len(path_types) >= 2 else None
        names = f"; allowed: {', '.join(allowed)}" if allowed else ""
        return f"{parent}: unknown key '{one_line(str(loc[-1]))}'{names}{more}"
    if kind == "missing" and isinstance(loc[-1], int):
        return f"{path.rsplit(' entry ', 1)[0]} is too short: entry {loc[-1] + 1} is missing"
    if kind in ("missing", "missing_keyword_argument", "missing_argument"):
        parent = ".".join(parts[:-1]).replace(".entry ", " entry ") or "scenario file"
        return f"{parent}: '{one_line(str(loc[-1]))}' is required{more}"
    if kind == "value_error":
        cause = err.get("ctx", {}).get("error")
        if isinstance(cause, ConfigError):
            return one_line(str(cause))
        return f"{path} {one_line(str(cause))}, got {_show(err['input'])}{more}"
    if kind == "union_tag_invalid":
        ctx = err.get("ctx", {})
        return (
            f"{path}.{ctx.get('discriminator', 'kind').strip(chr(39))} must be one of "
            f"{ctx.get('expected_tags')}, got {_show(ctx.get('tag'))}{more}"
        )
    if kind == "union_tag_not_found":
        ctx = err.get("ctx", {})
        return f"{path}.{ctx.get('discriminator', 'kind').strip(chr(39))} is required{more}"
    msg = err["msg"]
    for prefix in ("Input should be ", "Value should be "):
        if msg.startswith(prefix):
            msg = "must be " + msg[len(prefix) :]
    if kind == "float_type":
        msg = "must be a number"
    elif kind == "int_type":
        msg = "must be an integer"
    elif kind == "bool_type":
        msg = "must be true or false"
    elif kind in ("tuple_type", "list_type"):
        msg = "must be an array"
    elif kind == "string_pattern_mismatch":
        msg = "must be one line (no line breaks or control characters)"
        if "/" in str(err.get("ctx", {}).get("pattern", "")):
            msg = "must be a plain name (no '/', '\\', line breaks or control characters)"
    elif kind == "too_short":
        n = err.get("ctx", {}).get("min_length", 1)
        msg = "must not be empty" if n == 1 else f"must have at least {n} entries"
    elif kind == "too_long":
        msg = f"must have at most {err.get('ctx', {}).get('max_length')} entries"
        if isinstance(err["input"], str):
            msg = f"must be at most {err.get('ctx', {}).get('max_length')} characters"
    elif kind in (
        "dataclass_type",
        "dataclass_exact_type",
        "is_instance_of",
        "model_type",
        "dict_type",
        "model_attributes_type",
    ):
        msg = "must be a table"
    if not msg.startswith("must"):
        msg = "is invalid: " + msg[:1].lower() + msg[1:]
    return f"{path or 'value'} {msg}, got {_show(err['input'])}{more}"


def raise_config_error(exc: ValidationError, data: Any, where: str, root: Any) -> typing.NoReturn:
    """Raise the :class:`ConfigError` of ``exc`` (validating ``data`` against ``root``)."""
    exc._dmfftc_input = data  # type: ignore[attr-defined]
    raise ConfigError(format_error(exc, where, root)) from None


C = TypeVar("C", bound=type)


def config_errors(where: str) -> Callable[[C], C]:
    """Make a pydantic dataclass raise a one-line :class:`ConfigError` (key path ``where``)."""

    def deco(cls: C) -> C:
        init = getattr(cls, "__init__")  # noqa: B009

        @functools.wraps(init)
        def init_checked(self: Any, *args: Any, **kwargs: Any) -> None:
            try:
                init(self, *args, **kwargs)
            except ValidationError as exc:
                raise_config_error(exc, kwargs, where, cls)

        setattr(cls, "__init__", init_checked)  # noqa: B010
        return cls

    return deco


def finite_or_inf(value: float) -> bool:
    """True unless ``value`` is nan."""
    return not math.isnan(value)


def positive(value: Any, name: str, unit: str) -> float:
    """``value`` as a finite float > 0, else a one-line :class:`ConfigError`.

    Args:
        value: what the caller passed (a bool or a non-number is refused too).
        name: the field as the user spells it, e.g. ``"detector.fast_window"``.
        unit: its unit, shown in brackets (``"-"`` for a pure number).
    """
    if isinstance(value, bool):
        raise ConfigError(f"{name} must be a finite number > 0 [{unit}], got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number > 0 [{unit}], got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{name} must be a finite number > 0 [{unit}], got {value!r}")
    return v

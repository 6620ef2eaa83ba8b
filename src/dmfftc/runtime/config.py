"""Settings of the streaming runtime: the robot's limits, the safety layer and the health monitor.

Everything here is a frozen dataclass validated on construction (the settings through the
declared schema, :mod:`dmfftc.validation`); a bad value raises
:class:`~dmfftc.errors.ConfigError` with a one-line message naming the field.
Joints are numbered from 1 in every message; the arrays are 0-based.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated

import numpy as np
from pydantic import AfterValidator, Field, Strict, WithJsonSchema
from pydantic.dataclasses import dataclass as pydantic_dataclass

from dmfftc.errors import ConfigError
from dmfftc.validation import STRICT, NonNegative, PositiveInt, config_errors, member_of

__all__ = ["LOSS_POLICIES", "HealthConfig", "JointLimits", "SafetyConfig"]

#: What the runtime does when it loses the path or aborts: ``continue`` (studies: keep
#: controlling, report it) or ``stop`` (hardware: command zero and hold from then on).
LOSS_POLICIES = ("continue", "stop")


def _vector(values: Sequence[float] | np.ndarray, n: int, name: str, unit: str) -> np.ndarray:
    try:
        a = np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a list of numbers [{unit}], got {values!r}") from None
    if a.size == 1 and n != 1:
        a = np.full(n, a[0])
    if a.shape != (n,):
        raise ConfigError(f"{name} must have {n} entries (one per joint), got {a.size}")
    if np.isnan(a).any():
        raise ConfigError(f"{name} must not be NaN [{unit}] (use inf for none)")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class JointLimits:
    """A robot's joints as the controller knows them: names and datasheet limits.

    Args:
        names: joint names, in command order (e.g. as in ``sensor_msgs/JointState``).
        lower, upper: joint-angle limits θ⁻, θ⁺ [rad] (``-inf``/``inf`` for none); a scalar
            applies to every joint.
        velocity: joint-speed limits θ̇⁺ = −θ̇⁻ [rad/s] (> 0; ``inf`` for none).
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray

    def __init__(
        self,
        names: Sequence[str] | int,
        lower: Sequence[float] | np.ndarray | float = -math.inf,
        upper: Sequence[float] | np.ndarray | float = math.inf,
        velocity: Sequence[float] | np.ndarray | float = math.inf,
    ) -> None:
        if isinstance(names, int) and not isinstance(names, bool):
            if names < 1:
                raise ConfigError(f"limits.names: need at least one joint, got {names}")
            names = tuple(f"joint{i + 1}" for i in range(names))
        if (
            isinstance(names, str | bool)
            or not isinstance(names, Sequence)
            or not all(isinstance(s, str) and s for s in names)
        ):
            raise ConfigError(f"limits.names must be a list of joint names, got {names!r}")
        names = tuple(names)
        if not names:
            raise ConfigError("limits.names: need at least one joint")
        if len(set(names)) != len(names):
            raise ConfigError(f"limits.names must be distinct, got {list(names)}")
        n = len(names)
        lo = _vector(np.atleast_1d(np.asarray(lower, dtype=object)), n, "limits.lower", "rad")
        hi = _vector(np.atleast_1d(np.asarray(upper, dtype=object)), n, "limits.upper", "rad")
        v = _vector(
            np.atleast_1d(np.asarray(velocity, dtype=object)), n, "limits.velocity", "rad/s"
        )
        bad = np.flatnonzero(~(lo < hi))
        if bad.size:
            raise ConfigError(
                f"limits: joint {bad[0] + 1} has lower {lo[bad[0]]} >= upper {hi[bad[0]]} [rad]; "
                f"lower must be below upper"
            )
        bad = np.flatnonzero(~(v > 0))
        if bad.size:
            raise ConfigError(
                f"limits.velocity of joint {bad[0] + 1} must be > 0 [rad/s], got {v[bad[0]]}"
            )
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "velocity", v)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.names)

    @classmethod
    def from_robot(cls, robot: object) -> JointLimits:
        """The limits of a :class:`~dmfftc.robot.DHRobot` (its datasheet values, not its table)."""
        n = int(robot.n)  # type: ignore[attr-defined]
        return cls(
            tuple(f"joint{i + 1}" for i in range(n)),
            robot.lower,  # type: ignore[attr-defined]
            robot.upper,  # type: ignore[attr-defined]
            robot.velocity_limit,  # type: ignore[attr-defined]
        )


PositiveFactor = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
AboveOne = Annotated[float, Strict(), Field(gt=1)]
LossPolicy = Annotated[
    str,
    Strict(),
    AfterValidator(member_of(LOSS_POLICIES)),
    WithJsonSchema({"type": "string", "enum": list(LOSS_POLICIES)}),
]


@config_errors("safety")
@pydantic_dataclass(frozen=True, config=STRICT)
class SafetyConfig:
    """The measurement gate and the final command clamp (docs/runtime.md, "Safety").

    Args:
        outlier_sigmas: k of the gate: a sample further than k·σ (declared noise) plus the
            physical bound from the one predicted by the last accepted sample and the
            commands sent since is rejected [1].
        max_joint_speed: physical bound of the gate for joints without a speed limit [rad/s].
        motion_slack: factor on the physical joint bound ``max(|θ̇_cmd|, θ̇⁺)·gap`` (> 1
            tolerates servo lag and overshoot) [1].
        max_ee_speed: physical bound of the gate on the end-effector motion [m/s].
        reacquire_after: after this many outliers in a row the next sample is accepted as
            the new reference (with a warning): the gate never locks the robot out.
        stale_after: a gap without a fresh sample longer than this [s] is reported as a
            warning (``0``: 10 sampling gaps).
    """

    outlier_sigmas: PositiveFactor = 8.0
    max_joint_speed: PositiveFactor = 10.0
    motion_slack: PositiveFactor = 2.0
    max_ee_speed: PositiveFactor = 2.0
    reacquire_after: PositiveInt = 20
    stale_after: NonNegative = 0.0


@config_errors("health")
@pydantic_dataclass(frozen=True, config=STRICT)
class HealthConfig:
    """When the runtime calls a run lost (docs/runtime.md, "Health").

    The path is lost when the measured error ‖p_d − p_e‖ stays above
    ``max(loss_floor_mm, noise_factor · σ_r · √3)`` for ``loss_persistence`` seconds.

    Args:
        loss_floor_mm: floor of the loss threshold [mm].
        noise_factor: multiple of the declared camera noise in the threshold [1].
        loss_persistence: how long the error must stay above the threshold [s].
        blowup_ratio: an estimate with ‖Ĵ‖_F above this multiple of ‖J0‖_F (or
            non-finite) has blown up [1] (> 1).
        on_loss: ``continue`` (keep going, report) or ``stop`` (command zero and hold).
    """

    loss_floor_mm: NonNegative = 1.0
    noise_factor: NonNegative = 6.0
    loss_persistence: NonNegative = 0.05
    blowup_ratio: AboveOne = 1e3
    on_loss: LossPolicy = "continue"

    def threshold_mm(self, position_noise: float) -> float:
        """The loss threshold [mm] for a camera noise σ_r [m]."""
        return max(self.loss_floor_mm, self.noise_factor * 1e3 * position_noise * math.sqrt(3.0))

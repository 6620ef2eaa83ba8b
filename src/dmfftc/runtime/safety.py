"""The last thing every command passes: the safety clamp (docs/runtime.md, "Safety").

Whatever was measured and whatever the solver returned, :func:`clamp_command` makes the
command satisfy the invariants of the runtime:

1. every entry is finite (a non-finite entry becomes 0);
2. ``|θ̇_i| ≤ min(θ̇⁺_i, s̄_i)``: the speed limit and the degraded limit ``s̄_i`` in force;
3. a joint at or past an angle limit only moves back toward its range
   (``θ_i ≥ θ⁺_i ⇒ θ̇_i ≤ 0``, ``θ_i ≤ θ⁻_i ⇒ θ̇_i ≥ 0``);
4. joints known to be locked get exactly 0.

The QP (Eqs. (15), (17)) already keeps a well-posed command inside these bounds, so on a
healthy loop the clamp changes nothing (the paper's figures are unchanged); it is the one
place that holds when the inputs are not healthy (a glitch past a limit, an inf, a solver
failure). ``theta`` must be a finite sample: the runtime clamps with the last accepted one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmfftc.errors import ConfigError
from dmfftc.kernel_options import LEAF
from dmfftc.runtime.guard import is_vector

__all__ = ["clamp_command", "clamp_kernel", "violations"]


@njit(**LEAF)
def clamp_kernel(cmd, theta, lower, upper, velocity, speed_limit, locked):  # type: ignore[no-untyped-def]
    """:func:`clamp_command` in place on float64 arrays (hand-written: called by compiled loops)."""
    for i in range(cmd.shape[0]):
        c = cmd[i]
        if locked[i] or not math.isfinite(c):
            cmd[i] = 0.0
            continue
        v = min(velocity[i], speed_limit[i])
        hi = 0.0 if theta[i] >= upper[i] else v
        lo = 0.0 if theta[i] <= lower[i] else -v
        if c > hi:
            c = hi
        elif c < lo:
            c = lo
        cmd[i] = c


def clamp_command(
    command: np.ndarray,
    theta: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    velocity: np.ndarray,
    speed_limit: np.ndarray,
    locked: np.ndarray,
) -> np.ndarray:
    """``command`` [rad/s] with the invariants above enforced (a new array).

    Args:
        command: joint-velocity command (n,) [rad/s].
        theta: the joint angles it applies to (n,) [rad], finite.
        lower, upper: joint-angle limits [rad].
        velocity: joint-speed limits θ̇⁺ [rad/s] (inf for none).
        speed_limit: degraded limits in force [rad/s] (inf for none).
        locked: joints known to be locked (mask).
    """
    n = len(theta) if hasattr(theta, "__len__") else -1
    if (is_vector(command, n) and is_vector(theta, n) and is_vector(lower, n)
            and is_vector(upper, n) and is_vector(velocity, n) and is_vector(speed_limit, n)
            and type(locked) is np.ndarray and locked.dtype == np.bool_
            and locked.shape == (n,)):  # fmt: skip
        # kernel-ready already (a control loop's own arrays): the kernel without conversions
        out = command.copy()
        clamp_kernel(out, theta, lower, upper, velocity, speed_limit, locked)
        return out
    out = np.array(command, dtype=np.float64)
    if out.ndim != 1:
        raise ConfigError(f"clamp_command: command must be a vector (n,), got shape {out.shape}")
    n = out.shape[0]
    arrays = [np.asarray(a, np.float64) for a in (theta, lower, upper, velocity, speed_limit)]
    mask = np.asarray(locked, np.bool_)
    for name, a in zip(("theta", "lower", "upper", "velocity", "speed_limit", "locked"),
                       (*arrays, mask), strict=True):  # fmt: skip
        if a.shape != (n,):  # the kernel would read past the end
            raise ConfigError(f"clamp_command: {name} must have shape ({n},), got {a.shape}")
    clamp_kernel(out, *arrays, mask)
    return out


def violations(
    command: np.ndarray,
    theta: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    velocity: np.ndarray,
    speed_limit: np.ndarray,
    locked: np.ndarray,
) -> list[str]:
    """The invariants ``command`` breaks (empty: none); joints 1-based. For tests and audits."""
    out = []
    if not np.isfinite(command).all():
        out.append("non-finite command")
        return out
    v = np.minimum(velocity, speed_limit)
    for i in np.flatnonzero(np.abs(command) > v):
        out.append(f"joint {i + 1}: |{command[i]:.3g}| > limit {v[i]:.3g} rad/s")
    for i in np.flatnonzero((theta >= upper) & (command > 0)):
        out.append(f"joint {i + 1}: past its upper limit and commanded outwards")
    for i in np.flatnonzero((theta <= lower) & (command < 0)):
        out.append(f"joint {i + 1}: past its lower limit and commanded outwards")
    for i in np.flatnonzero(locked & (command != 0)):
        out.append(f"joint {i + 1}: locked but commanded {command[i]:.3g} rad/s")
    return out

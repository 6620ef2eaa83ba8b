"""The faults a caller tells the runtime: joint numbers or masks to the arrays it uses."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from dmfftc.errors import ConfigError
from dmfftc.runtime.guard import as_vector

__all__ = ["known_faults"]


def known_faults(
    n: int,
    locked: Sequence[int] | np.ndarray | None,
    speed_limit: Mapping[int, float] | Sequence[float] | np.ndarray | None,
    old_locked: np.ndarray,
    old_limit: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``(locked mask (n,), speed limits (n,) [rad/s])``; ``None`` keeps the old one.

    Args:
        n: number of joints.
        locked: a mask of n bools, or the 1-based numbers of the locked joints.
        speed_limit: (n,) limits [rad/s] (inf: none), or ``{joint (1-based): limit}``.
        old_locked, old_limit: the values in force.
    """
    mask, lim = old_locked, old_limit
    if locked is not None:
        a = np.asarray(locked)
        if a.dtype == bool:
            if a.shape != (n,):
                raise ConfigError(f"locked must be a mask of {n} bools, got shape {a.shape}")
            mask = a.copy()
        else:
            mask = np.zeros(n, dtype=bool)
            for j in a.reshape(-1).tolist():
                if not (isinstance(j, int) and 1 <= j <= n):
                    raise ConfigError(f"locked: joint numbers are 1..{n}, got {j!r}")
                mask[j - 1] = True
    if speed_limit is not None:
        if isinstance(speed_limit, Mapping):
            lim = np.full(n, np.inf)
            for j, v in speed_limit.items():
                if not (isinstance(j, int) and 1 <= j <= n):
                    raise ConfigError(f"speed_limit: joint numbers are 1..{n}, got {j!r}")
                lim[j - 1] = float(v)
        else:
            lim = as_vector(speed_limit, n, "speed_limit", ConfigError).copy()
        if np.isnan(lim).any() or (lim < 0).any():
            raise ConfigError("speed_limit must be >= 0 [rad/s] (inf for none)")
    return mask, lim

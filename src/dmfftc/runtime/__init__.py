"""The streaming runtime: :class:`Controller` for one's own control loop (docs/runtime.md).

Modules: :mod:`~dmfftc.runtime.controller` (the state machine), :mod:`~dmfftc.runtime.guard`
(entry checks and the measurement gate), :mod:`~dmfftc.runtime.safety` (the final clamp),
:mod:`~dmfftc.runtime.health` (the monitor and :class:`Health`),
:mod:`~dmfftc.runtime.config` (limits, safety and health settings),
:mod:`~dmfftc.runtime.core` (the QP controller core from its settings).

The names are imported lazily: :mod:`dmfftc.controller` uses :mod:`~dmfftc.runtime.guard`
and :mod:`~dmfftc.runtime.safety`, which must not pull in the runtime's controller.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "LOSS_POLICIES",
    "STATES",
    "STATUSES",
    "Controller",
    "Health",
    "HealthConfig",
    "JointLimits",
    "SafetyConfig",
    "Target",
]

_WHERE = {
    "LOSS_POLICIES": "config",
    "HealthConfig": "config",
    "JointLimits": "config",
    "SafetyConfig": "config",
    "STATES": "controller",
    "Controller": "controller",
    "STATUSES": "health",
    "Health": "health",
    "Target": "target",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(f"dmfftc.runtime.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'dmfftc.runtime' has no attribute {name!r}")

"""What a user can choose, as ``dmfftc list`` prints it."""

from __future__ import annotations

import importlib.util

from dmfftc.scenario.config import CONTROLLER_KINDS, PLANT_KINDS

__all__ = ["catalog_lines"]


def catalog_lines() -> list[str]:
    """The lines of ``dmfftc list``: scenarios (names aligned), then one line per kind of
    component (controllers, solvers and the missing qpsolvers backends, estimators,
    plants, robots)."""
    from dmfftc.compare import CONTROLLERS
    from dmfftc.estimator import available_estimators
    from dmfftc.robot import available_robots
    from dmfftc.scenario import SCENARIOS
    from dmfftc.solver import SOLVERS, available_solvers

    width = max(len(name) for name in SCENARIOS) + 2
    lines = ["scenarios:"]
    for name, make in SCENARIOS.items():
        lines.append(f"  {name:{width}s}{make().description}")
    ready = available_solvers()
    missing = sorted(set(SOLVERS) - set(ready))
    has_mujoco = importlib.util.find_spec("mujoco") is not None
    plants = ", ".join(PLANT_KINDS) + (
        "" if has_mujoco else " (mujoco: pip install 'dmfftc[mujoco]')"
    )
    rows = [
        ("controllers", ", ".join(CONTROLLER_KINDS)),
        (
            "  compare",
            "also "
            + ", ".join(c for c in CONTROLLERS if c.endswith("-open"))
            + " (the model's position instead of the measured r_e)",
        ),
        ("solvers", ", ".join(ready)),
        *([("  missing", ", ".join(missing) + " (pip install 'dmfftc[qp]')")] if missing else []),
        (
            "estimators",
            "auto (fused on noisy sensors, else ds1), " + ", ".join(available_estimators()),
        ),
        ("plants", plants),
        ("robots", ", ".join(available_robots())),
    ]
    label = max(len(k) for k, _ in rows) + 2
    for key, value in rows:
        lines.append(f"{key + ':':{label}s}{value}")
    return lines

"""How far two runs part when their start differs by rounding: noisy against ideal sensors.

Runs paper-B (1.5 s, the fast engine) from ``theta0`` and from ``theta0`` moved by 1e-15 rad
on every joint (a rounding-level change, like a reordered sum in a kernel), on ideal sensors
and with σr = 1e-4 m on the camera (the fused filter, ``estimator = "auto"``), the same noise
draws both times (the same seed), and prints the largest difference of the Jacobian
estimates and of the commands at some steps, with the runs' largest tracking error and
health. docs/performance.md ("The per-axis time update on its upper triangle") quotes it.
Nothing here is a test::

    python benchmarks/rounding_sensitivity.py
    python benchmarks/rounding_sensitivity.py --duration 3 --shift 1e-12
"""

from __future__ import annotations

import argparse
import dataclasses
import warnings

import numpy as np

from dmfftc.engine import simulate_fast
from dmfftc.scenario import ScenarioConfig, get_scenario

STEPS = (100, 300, 500, 800, 1000, 1400, 2000, 2900)


def pair(config: ScenarioConfig, shift: float) -> tuple[np.ndarray, np.ndarray, str]:
    """Per step, the largest |ΔĴ| [m/rad] and |Δθ̇| [rad/s] between the run of ``config`` and
    the run from ``theta0 + shift``; and a line on both runs' error and health."""
    moved = dataclasses.replace(config, theta0=tuple(t + shift for t in config.theta0))
    a, b = simulate_fast(config), simulate_fast(moved)
    dJ = np.abs(a.J_est - b.J_est).reshape(len(a.t), -1).max(axis=1)
    dcmd = np.abs(a.command - b.command).max(axis=1)
    line = (
        f"largest error {a.max_error_mm:.4f} / {b.max_error_mm:.4f} mm, "
        f"health {a.health.status} / {b.health.status}"
    )
    return dJ, dcmd, line


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.5, help="seconds (default 1.5)")
    parser.add_argument("--shift", type=float, default=1e-15, help="rad (default 1e-15)")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    base = get_scenario("paper-B").with_overrides(duration=args.duration)
    cases = {
        "ideal sensors": base,
        "σr = 1e-4 m, fused": base.with_overrides(position_noise=1e-4, estimator="auto"),
    }
    shown = [k for k in STEPS if k <= base.steps]
    print(f"paper-B, {args.duration:g} s, theta0 moved by {args.shift:g} rad")
    print("| sensors | quantity | " + " | ".join(f"step {k}" for k in shown) + " |")
    print("|---|---|" + "---|" * len(shown))
    for name, config in cases.items():
        dJ, dcmd, line = pair(config, args.shift)
        row_J = " | ".join(f"{dJ[k]:.1e}" for k in shown)
        row_cmd = " | ".join(f"{dcmd[k]:.1e}" for k in shown)
        print(f"| {name} | max abs ΔĴ [m/rad] | {row_J} |")
        print(f"| | max abs Δθ̇ [rad/s] | {row_cmd} |")
        print(f"| | {line} |" + " |" * (len(shown) - 1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

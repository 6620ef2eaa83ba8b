"""The pose task (m = 6, ``iiwa-pose``) compiled against the readable loop beside it.

The pose task ran only in the readable loop before 2026-12-25. Rows: ``iiwa-pose`` (10 s at
1 kHz, θ3 locked) with the exact and the LVI solver, and with camera noise (1e-5 on each of
the six coordinates), the fused estimator and the lock found online (``detect = true``).
Run from the repository root::

    python benchmarks/pose.py
    python benchmarks/pose.py --repeats 5

The rows are those of ``benchmarks/real_sensors.py`` (:func:`real_sensors.compare_rows`:
both loops' median ``loop_seconds``, their ratio, whether the arrays are equal; an older
dmfftc on ``PYTHONPATH`` times its readable loop only). Nothing here is a test.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_util import Table, print_measured
from real_sensors import compare_rows

from dmfftc import get_scenario
from dmfftc.scenario.config import ScenarioConfig


def settings() -> dict[str, ScenarioConfig]:
    """``iiwa-pose`` with each solver, then on noisy sensors with the lock detected."""
    pose = get_scenario("iiwa-pose")
    noisy = pose.with_overrides(estimator="auto", detect=True)
    noisy = replace(noisy, sensors=replace(noisy.sensors, position_noise=1e-5), seed=3)
    return {
        "iiwa-pose, exact": pose,
        "iiwa-pose, lvi×50": pose.with_overrides(solver="lvi", iterations=50),
        "iiwa-pose, camera noise 1e-5, fused, detect = true": noisy,
    }


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table (Markdown)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per loop (default 3)")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")

    def fill(table: Table) -> None:
        title = f"`iiwa-pose` (10 s at 1 kHz): `loop_seconds`, median of {args.repeats}"
        compare_rows(table, title, settings(), args.repeats)

    print_measured(fill)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

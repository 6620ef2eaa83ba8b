"""Scenarios of real sensors and hardware policy, compiled against the readable loop beside it.

Four settings that only the readable loop ran before 2026-12-25: the fused filter on
encoder noise (its joint-angle filter, Eq. (F0)), its revolute chain (the default where both
the camera and the encoders are noisy, Eqs. (F8)–(F10)), the same with ``detect = true``
(the detector on noisy encoders: the displacement ratio's zones, the conditioning release)
and ``health.on_loss = "stop"`` on a lost run (the runtime's hold). Run from the repository root::

    python benchmarks/real_sensors.py                 # paper-B, 20 s each
    python benchmarks/real_sensors.py --duration 5 --repeats 5

It prints, per setting, the median ``loop_seconds`` of :func:`dmfftc.engine.run` with
``engine = "fast"`` and ``"readable"`` (same process, alternating, after a warm-up run of
each, so that no compiling is timed), their ratio and whether the two gave the same arrays.
Against an older dmfftc (``PYTHONPATH=<its worktree>/src``, e.g. cd9b302, before these
settings were compiled) it times the readable loop only. Nothing here is a test.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_util import Table, print_measured

from dmfftc import get_scenario
from dmfftc.engine import run
from dmfftc.errors import ConfigError
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.trajectory import trajectory_from_config

_ARRAYS = ("theta", "command", "r_e", "J_est", "residual")


def settings(duration: float) -> dict[str, ScenarioConfig]:
    """The four settings on paper-B (seed 1), ``duration`` [s] each, after the camera-noise
    fused run that was compiled before them (the per-axis filter)."""
    base = get_scenario("paper-B").with_overrides(duration=duration, estimator="fused")
    far = trajectory_from_config({"kind": "circle", "radius": 2.0, "period": 2.0})
    plain = get_scenario("paper-B").with_overrides(duration=duration)
    return {
        "fused, camera noise 1e-4 m (per axis; compiled before, for comparison)": replace(
            base, sensors=replace(base.sensors, position_noise=1e-4), seed=1
        ),
        "fused, encoder noise 1e-4 rad": replace(
            base, sensors=replace(base.sensors, joint_noise=1e-4), seed=1
        ),
        "fused, 1e-4 m and 1e-4 rad (revolute chain)": replace(
            base, sensors=replace(base.sensors, position_noise=1e-4, joint_noise=1e-4), seed=1
        ),
        "fused, both noises, detect = true (θ3 found online)": replace(
            base,
            sensors=replace(base.sensors, position_noise=1e-4, joint_noise=1e-4),
            seed=1,
            detect=True,
        ),
        'on_loss = "stop", path out of reach': replace(
            plain, trajectory=far, health=replace(plain.health, on_loss="stop")
        ),
    }


def rows(table: Table, duration: float, repeats: int) -> None:
    """One row per setting (see the module docstring)."""
    title = f"paper-B, {duration:g} s at 1 kHz: `loop_seconds`, median of {repeats}"
    compare_rows(table, title, settings(duration), repeats)


def compare_rows(
    table: Table, title: str, configs: dict[str, ScenarioConfig], repeats: int
) -> None:
    """A section ``title`` with one row per scenario of ``configs``: the median
    ``loop_seconds`` of each loop (alternating, after a warm-up run of each) and whether
    their arrays are equal. ``benchmarks/baselines.py`` uses it too."""
    table.section(title)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, cfg in configs.items():
            try:
                fast = run(cfg, "fast")  # warm
            except ConfigError:  # an older dmfftc (PYTHONPATH): the readable loop only
                fast = None
            slow = run(cfg, "readable")
            tf, ts = [], []
            for _ in range(repeats):
                if fast is not None:
                    fast = run(cfg, "fast")
                    tf.append(fast.loop_seconds)
                slow = run(cfg, "readable")
                ts.append(slow.loop_seconds)
            s = statistics.median(ts)
            if fast is None:
                table.row(name, f"compiled: not run by this dmfftc; readable {1e3 * s:.0f} ms")
                continue
            same = all(np.array_equal(getattr(fast, a), getattr(slow, a)) for a in _ARRAYS)
            f = statistics.median(tf)
            table.row(
                name,
                f"compiled {1e3 * f:.1f} ms, readable {1e3 * s:.0f} ms: {f / s:.3f}×; "
                f"same arrays {'yes' if same else 'NO'}; {fast.status}",
            )


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table (Markdown)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="[s] (default 20)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per loop (default 3)")
    args = parser.parse_args(argv)
    if not args.duration > 0 or args.repeats < 1:
        parser.error("--duration must be > 0 and --repeats at least 1")
    print_measured(lambda t: rows(t, args.duration, args.repeats))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

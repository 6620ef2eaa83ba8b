"""The streaming runtime's ``Controller.step`` on paper-B, call by call, beside a baseline.

Each round is a fresh process that builds paper-B's runtime (``build_runtime``) on the
kinematic plant, runs 8000 control steps and times the last 5000 (``perf_counter_ns``
around ``Controller.step``). With ``--baseline-src DIR`` the rounds alternate with the same
process on another checkout's ``src`` (for example a ``git worktree`` of an older commit),
so that a change of the machine's load hits both alike. Medians of the rounds' medians and
99th percentiles are printed, and the ratio. Nothing here is a test.

Run from the repository root::

    python benchmarks/runtime_step.py
    python benchmarks/runtime_step.py --rounds 5 --baseline-src /tmp/old/src
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

_ROUND = """
import json, time
import numpy as np
from dmfftc.plant.kinematic import KinematicPlant
from dmfftc.runtime.target import Target
from dmfftc.scenario import get_scenario
from dmfftc.simulation import build_runtime

sc = get_scenario("paper-B")
plant = KinematicPlant(sc.robot, sc.integrator, task=sc.task)
meas = plant.reset(np.array(sc.theta0))
ctrl = build_runtime(sc, 3)
ctrl.start(meas)
lat = []
for k in range(8000):
    target = Target(meas.position + 0.0, np.zeros(3))
    t0 = time.perf_counter_ns()
    cmd = ctrl.step(meas, target)
    lat.append(time.perf_counter_ns() - t0)
    meas = plant.step(cmd, sc.dt)
us = np.array(lat[-5000:]) / 1e3
print(json.dumps({"median": float(np.median(us)), "p99": float(np.percentile(us, 99)),
                  "state": ctrl.state}))
"""


def _round(src: str) -> dict[str, float]:
    """One process on the package in ``src``; its median and p99 [µs]."""
    env = dict(os.environ, PYTHONPATH=src)
    out = subprocess.run([sys.executable, "-c", _ROUND], capture_output=True, text=True,
                         env=env, check=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3, help="processes per checkout")
    parser.add_argument("--baseline-src", help="another checkout's src folder, run beside")
    args = parser.parse_args()
    here = str(Path(__file__).resolve().parents[1] / "src")
    sources = {"this checkout": here}
    if args.baseline_src:
        sources["baseline"] = str(Path(args.baseline_src).resolve())
    for src in sources.values():
        _round(src)  # numba's cache filled (compiled if cold), outside the timed rounds
    rounds: dict[str, list[dict[str, float]]] = {name: [] for name in sources}
    for _ in range(args.rounds):
        for name, src in sources.items():
            rounds[name].append(_round(src))
    medians = {}
    print(f"paper-B runtime, Controller.step, medians of {args.rounds} processes:")
    for name, rs in rounds.items():
        medians[name] = statistics.median(r["median"] for r in rs)
        p99 = statistics.median(r["p99"] for r in rs)
        print(f"  {name:14s} median {medians[name]:6.1f} µs   p99 {p99:6.1f} µs   "
              f"(state: {rs[-1]['state']})")  # fmt: skip
    if "baseline" in medians:
        ratio = medians["this checkout"] / medians["baseline"]
        print(f"  ratio (this / baseline, medians): {ratio:.2f}×")


if __name__ == "__main__":
    main()

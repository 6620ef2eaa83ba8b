"""The sweep's episodes (most lose their path) in the fast engine, beside a baseline checkout.

Each round is a fresh process that runs the first ``--episodes`` episodes of
``examples/sweep.toml`` through the fast engine and reports:

* the loop's CPU time per episode (``benchmarks/run.py``'s ``loop_cpu_ms``: ``time.thread_time``
  around the compiled loop, the median of 3 runs), summed over the episodes;
* for the first ``--lost`` episodes that lose their path, the exact QP kernel alone on the
  QPs they solved (rebuilt from the result, as ``benchmarks/run.py`` does): the time of
  ``exact_kernel`` (its first step unrolled) over that of ``exact_kernel_loops``;
* a digest of the episodes' results (status, RMSE and largest error, ``repr``), so that two
  checkouts can be seen to give the same ones;
* with ``--outcomes K`` (this checkout only, no timing): for the first ``K`` episodes that
  lose their path, how their QPs end when ``ExactSolver`` solves them again in order
  (warm-started as in the loop): certified infeasible, converged, at ``max_iterations``.

With ``--baseline-src DIR`` the rounds alternate with the same process on another
checkout's ``src`` (a ``git worktree`` of an older commit), so that a change of the
machine's load hits both alike. Nothing here is a test.

Run from the repository root::

    python benchmarks/lost_episodes.py
    python benchmarks/lost_episodes.py --rounds 3 --baseline-src /tmp/old/src
    python benchmarks/lost_episodes.py --rounds 0 --outcomes 5
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

_HERE = Path(__file__).resolve().parent

_ROUND = """
import hashlib, json, sys, warnings
sys.path.insert(0, {bench!r})
from run import SWEEP, loop_cpu_ms, rebuild_qps
from unrolled_kernels import exact_kernel_times
from dmfftc.campaign import episodes, load_sweep_spec
from dmfftc.engine import simulate_fast
from dmfftc.errors import DmfftcError

warnings.simplefilter("ignore")
spec = load_sweep_spec(SWEEP)
base = spec.base_config()
loop, kernel, loops, lost, digest = 0.0, 0.0, 0.0, 0, hashlib.sha256()
for ep in episodes(spec)[:{episodes}]:
    cfg = ep.config(base, spec)
    try:
        result = simulate_fast(cfg)  # warm, and the results
    except DmfftcError:  # e.g. a rank-deficient lock: a sweep row, not timed
        continue
    digest.update(repr((result.status, result.rmse_mm, result.max_error_mm)).encode())
    loop += loop_cpu_ms(cfg, 3, warm=False) / 1e3
    if result.status == "tracking_lost" and lost < {lost}:
        lost += 1
        t, _ = exact_kernel_times(rebuild_qps(result), 3)
        kernel += t["unrolled"]
        loops += t["loops"]
print(json.dumps({{"loop": loop, "kernel": kernel, "loops": loops, "lost": lost,
                  "digest": digest.hexdigest()[:16]}}))
"""


def outcomes(count: int) -> None:
    """Print how the QPs of the first ``count`` lost sweep episodes end (see the docstring)."""
    import collections
    import warnings

    import numpy as np

    sys.path.insert(0, str(_HERE))
    from run import SWEEP, rebuild_qps

    from dmfftc.campaign import episodes, load_sweep_spec
    from dmfftc.engine import simulate_fast
    from dmfftc.errors import DmfftcError
    from dmfftc.solver.exact import ExactSolver
    from dmfftc.solver.exact_kernel import EXACT_CONVERGED, EXACT_INFEASIBLE, exact_kernel

    warnings.simplefilter("ignore")
    spec = load_sweep_spec(SWEEP)
    base = spec.base_config()
    print(f"how the QPs of the first {count} lost episodes of examples/sweep.toml end "
          "(ExactSolver, in order, warm-started):")  # fmt: skip
    found = 0
    for index, ep in enumerate(episodes(spec)):
        if found == count:
            break
        try:
            result = simulate_fast(ep.config(base, spec))
        except DmfftcError:
            continue
        if result.status != "tracking_lost":
            continue
        found += 1
        solver = ExactSolver()
        tally: collections.Counter[str] = collections.Counter()
        for C, d, lower, upper in rebuild_qps(result):
            u, work, H = solver.workspace(*C.shape)
            x = np.empty(C.shape[1])
            k, res, status = exact_kernel(C, d, lower, upper, u, x, solver.max_iterations,
                                          solver.tol, work, H)  # fmt: skip
            solver.record(0, k, res, status)  # the warm start kept or dropped, as in the loop
            if status == EXACT_INFEASIBLE:
                tally["infeasible after 1 step" if k <= 1 else "infeasible after more"] += 1
            elif status == EXACT_CONVERGED:
                tally["converged in 0 steps" if k == 0 else
                      "converged in 1-10" if k <= 10 else "converged in more"] += 1  # fmt: skip
            elif k >= solver.max_iterations:
                tally[f"at max_iterations ({solver.max_iterations})"] += 1
            else:
                tally["stalled or non-finite"] += 1
        faults = "+".join(str(j) for j in ep.faults)
        print(f"  episode {index} (locked {faults}): "
              + ", ".join(f"{key} {value}" for key, value in sorted(tally.items())))  # fmt: skip


def _round(src: str, episodes: int, lost: int) -> dict[str, float | str]:
    """One process on the package in ``src``: its figures (seconds) and digest."""
    env = dict(os.environ, PYTHONPATH=src)
    code = _ROUND.format(bench=str(_HERE), episodes=episodes, lost=lost)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3, help="processes per checkout")
    parser.add_argument("--episodes", type=int, default=40, help="first episodes of the sweep")
    parser.add_argument("--lost", type=int, default=6, help="lost episodes whose QPs are timed")
    parser.add_argument("--baseline-src", help="another checkout's src folder, run beside")
    parser.add_argument("--outcomes", type=int, default=0, help="lost episodes' QP outcomes")
    args = parser.parse_args()
    if args.outcomes:
        outcomes(args.outcomes)
    if args.rounds < 1:
        return
    sources = {"this checkout": str(_HERE.parent / "src")}
    if args.baseline_src:
        sources["baseline"] = str(Path(args.baseline_src).resolve())
    for src in sources.values():  # numba's cache filled (compiled if cold), outside the rounds
        _round(src, 1, 0)
    rounds: dict[str, list[dict[str, float | str]]] = {name: [] for name in sources}
    for _ in range(args.rounds):
        for name, src in sources.items():
            rounds[name].append(_round(src, args.episodes, args.lost))
    loops = {}
    print(f"the first {args.episodes} episodes of examples/sweep.toml, {args.rounds} rounds:")
    for name, rs in rounds.items():
        loops[name] = statistics.median(float(r["loop"]) for r in rs)
        ratio = statistics.median(float(r["kernel"]) / float(r["loops"]) for r in rs)
        print(f"  {name:14s} loop CPU {1e3 * loops[name]:7.0f} ms (median of the rounds' sums); "
              f"exact_kernel / its loops on {rs[-1]['lost']} lost episodes' QPs {ratio:.3f}×; "
              f"results {rs[-1]['digest']}")  # fmt: skip
    if "baseline" in loops:
        same = rounds["this checkout"][-1]["digest"] == rounds["baseline"][-1]["digest"]
        print(
            f"  loop CPU, this / baseline: {loops['this checkout'] / loops['baseline']:.2f}×; "
            f"same results: {'yes' if same else 'NO'}"
        )


if __name__ == "__main__":
    main()

"""The compiled loop, this checkout against another one, in alternating processes.

For a change to the loop too small for ``benchmarks/run.py`` to resolve on a shared
machine: each round runs one child process per tree (this checkout's ``src`` and
``--baseline-src``), and each child times ``--runs`` loops by the CPU time of its thread
(``time.thread_time`` around ``PreparedEpisode.run``, after a warm run: compilation is never
timed): paper-B (``--case paper-B``, the default), or each of the first 6 episodes of
``run.py``'s noisy detected campaign (``--case noisy-campaign``: σr = 1e-4 m, the fused
filter, ``detect = true``; the episodes' figures added up). The minimum is the least
disturbed figure; the median is printed beside it. Each child also prints the sum of its
commands, so that a change meant to keep the bits can be seen to keep them.

Run from the repository root::

    python benchmarks/loop_ab.py --baseline-src /tmp/old/src
    python benchmarks/loop_ab.py --baseline-src /tmp/old/src --solver lvi --rounds 3
    python benchmarks/loop_ab.py --baseline-src /tmp/old/src --case noisy-campaign

Nothing here is a test.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

_SRC = Path(__file__).resolve().parents[1] / "src"


def child(case: str, solver: str, runs: int) -> None:
    """Print ``min median checksum`` [ms, ms, rad/s] of ``runs`` loops of each episode, summed.

    ``case`` ``paper-B``: paper-B with ``solver`` (50 iterations for lvi); ``noisy-campaign``:
    the first 6 episodes of ``benchmarks/run.py``'s noisy campaign row (σr = 1e-4 m, fused,
    ``detect = true``), the minima and medians of the episodes added up.
    """
    import warnings

    import numpy as np

    from dmfftc.scenario import get_scenario

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from run import loop_thread_times, noisy_campaign_configs  # beside this script

    warnings.simplefilter("ignore")
    if case == "paper-B":
        configs = [get_scenario("paper-B").with_overrides(solver=solver, iterations=50)]
    else:
        configs = noisy_campaign_configs(6)[0]
    low = mid = check = 0.0
    for config in configs:
        times, prep = loop_thread_times(config, runs)  # compiled or loaded first
        low, mid = low + min(times), mid + statistics.median(times)
        check += float(np.sum(prep.result(0.0, 0.0).command))
    print(f"{1e3 * low:.3f} {1e3 * mid:.3f} {check:.17g}")


def main(argv: list[str] | None = None) -> int:
    """Run the rounds and print the table (Markdown)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline-src", type=Path, help="the other checkout's src/")
    parser.add_argument("--case", choices=("paper-B", "noisy-campaign"), default="paper-B")
    parser.add_argument("--solver", choices=("exact", "lvi"), default="exact")
    parser.add_argument("--runs", type=int, help="loops per process (paper-B 101, else 5)")
    parser.add_argument("--rounds", type=int, default=2, help="processes per tree (2)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.runs is None:
        args.runs = 101 if args.case == "paper-B" else 5
    if args.child:
        child(args.case, args.solver, args.runs)
        return 0
    if args.runs < 1 or args.rounds < 1:
        parser.error("--runs and --rounds must be at least 1")
    if args.baseline_src is None or not (args.baseline_src / "dmfftc").is_dir():
        parser.error("--baseline-src must be the src/ folder of another dmfftc checkout")
    trees = {"this checkout": _SRC, "baseline": args.baseline_src.resolve()}
    out: dict[str, list[list[str]]] = {name: [] for name in trees}
    for _ in range(args.rounds):
        for name, src in trees.items():
            env = {**os.environ, "PYTHONPATH": str(src)}
            cmd = [sys.executable, __file__, "--child", "--case", args.case]
            cmd += ["--solver", args.solver, "--runs", str(args.runs)]
            text = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            out[name].append(text.stdout.split()[-3:])
    what = f"paper-B {args.solver}" if args.case == "paper-B" else "6 noisy detected sweep episodes"
    print(f"{what}, thread CPU of the loop [ms], {args.runs} loops per process (and episode)")
    print("| tree | min per process | median per process | sum of commands |")
    print("|---|---|---|---|")
    for name, rows in out.items():
        mins = " / ".join(r[0] for r in rows)
        meds = " / ".join(r[1] for r in rows)
        print(f"| {name} | {mins} | {meds} | {', '.join(sorted({r[2] for r in rows}))} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

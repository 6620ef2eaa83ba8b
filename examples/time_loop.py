"""Time a scenario's compiled control loop yourself, apart from its preparation and compilation.

``dmfftc.engine.prepare`` does what ``simulate_fast`` does before its loop (motor babbling,
the path samples, the controller, the kernel's arguments); ``load_kernel`` compiles the loop
or loads it from numba's cache; ``run`` runs every step once. So a comparison of controllers,
solvers or estimators can time exactly the loop, by the CPU time of its thread (on a shared
machine the wall time also counts the time the thread waited for a core)::

    python examples/time_loop.py paper-B --runs 5
    python examples/time_loop.py paper-B --solver lvi --iterations 50 --duration 5
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from typing import Any

from dmfftc import ConfigError, DmfftcError, get_scenario
from dmfftc.cli import EXIT_NOT_OK
from dmfftc.engine import prepare
from dmfftc.result import Result


def time_loop(
    name: str, runs: int = 5, **overrides: Any
) -> tuple[list[float], list[float], Result]:
    """Run scenario ``name`` (with ``overrides``, as ``ScenarioConfig.with_overrides`` takes
    them) ``runs`` times in the compiled loop.

    Returns:
        The loop's CPU times [s] (this thread's ``time.thread_time``) and wall times [s],
        one per run, and the last run's :class:`~dmfftc.result.Result`.
    """
    if runs < 1:
        raise ValueError(f"runs must be at least 1, got {runs}")
    config = get_scenario(name).with_overrides(**overrides)
    if "iterations" in overrides and config.controller.solver != "lvi":  # as `dmfftc run` says
        raise ConfigError(
            "iterations applies to the lvi solver only, and the solver is "
            f"{config.controller.solver!r}: add solver='lvi' (--solver lvi)"
        )
    cpu, wall = [], []
    result = None
    for _ in range(runs):
        episode = prepare(config)  # an episode runs once: prepare one per run
        episode.load_kernel()  # compiled (first time) or loaded: not timed
        c0, w0 = time.thread_time(), time.perf_counter()
        episode.run()
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - w0)
        result = episode.result(loop_seconds=wall[-1], compile_seconds=0.0)
    assert result is not None
    return cpu, wall, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="paper-B")
    parser.add_argument("--runs", type=int, default=5, help="timed runs (default 5)")
    parser.add_argument("--solver", choices=("exact", "lvi"), help="the QP solver")
    parser.add_argument("--iterations", type=int, help="LVI iterations per step")
    parser.add_argument("--duration", type=float, help="seconds of simulated time")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error(f"--runs must be at least 1, got {args.runs}")
    overrides: dict[str, Any] = {
        k: v
        for k, v in (
            ("solver", args.solver),
            ("iterations", args.iterations),
            ("duration", args.duration),
        )
        if v is not None
    }
    try:
        cpu, wall, result = time_loop(args.scenario, args.runs, **overrides)
    except DmfftcError as exc:  # a bad scenario name or setting: one line, exit status 2
        print(f"time_loop.py: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    steps = result.config.steps
    print(
        f"{args.scenario}: {steps} steps, median over {args.runs} runs: loop "
        f"{1e3 * statistics.median(cpu):.2f} ms CPU ({1e6 * statistics.median(cpu) / steps:.3f} "
        f"µs per step), {1e3 * statistics.median(wall):.2f} ms wall; status {result.status}, "
        f"RMSE {result.rmse_mm:.3g} mm"
    )
    health = result.health
    if health.status != "ok":  # a lost path or a blown-up estimate: said, as `dmfftc run` does
        print(f"time_loop.py: status {health.status}: {health.reason}", file=sys.stderr)
        raise SystemExit(EXIT_NOT_OK)


if __name__ == "__main__":
    main()

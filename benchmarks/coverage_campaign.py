"""The coverage campaign's episodes, compiled against the readable loop beside it.

``examples/sweep_kalman_hessian_margin.toml`` (docs/campaigns.md: the best model-free
controller measured) runs the Kalman filter with its Hessian state under the
``speed-margin`` objective; both run in the fast engine since 2026-12-24. Run from the
repository root::

    python benchmarks/coverage_campaign.py            # its first 10 episodes
    python benchmarks/coverage_campaign.py --limit 40

It prints episode-steps per second of one :func:`~dmfftc.batch.simulate_many` call (both
cores, median of 3, after a warm-up call) and of the readable loop on the first two
episodes (one process), their ratio, and whether the two loops gave the same arrays there.
Nothing here is a test.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_util import Table, print_measured

from dmfftc.batch import simulate_many
from dmfftc.campaign import episodes, load_sweep_spec
from dmfftc.result import Result
from dmfftc.simulation import simulate

SPEC = Path(__file__).resolve().parents[1] / "examples" / "sweep_kalman_hessian_margin.toml"
_ARRAYS = ("theta", "command", "r_e", "J_est", "residual")


def coverage_rows(table: Table, limit: int, repeats: int = 3) -> None:
    """The rows of the first ``limit`` episodes of :data:`SPEC` (see the module docstring)."""
    spec = load_sweep_spec(SPEC)
    base = spec.base_config()
    configs = [ep.config(base, spec) for ep in episodes(spec)[:limit]]
    steps = configs[0].steps
    table.section(
        f"coverage campaign `{SPEC.name}` (Kalman + Hessian state, speed-margin): first "
        f"{limit} episodes of {steps} steps"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_many(configs[:2])  # compile or load the kernel first
        walls = []
        for _ in range(repeats):
            start = time.perf_counter()
            out = simulate_many(configs)
            walls.append(time.perf_counter() - start)
        start = time.perf_counter()
        readable = [simulate(cfg) for cfg in configs[:2]]
        slow = (time.perf_counter() - start) / len(readable)
    same = all(
        isinstance(fast, Result)
        and all(np.array_equal(getattr(fast, a), getattr(ref, a)) for a in _ARRAYS)
        for fast, ref in zip(out, readable, strict=False)
    )
    rate = len(configs) * steps / statistics.median(walls) / 1e6
    slow_rate = steps / slow / 1e6
    statuses = [o.status if isinstance(o, Result) else "error" for o in out]
    table.row(
        f"compiled (`simulate_many`, both cores), median of {repeats}",
        f"{rate:.3f} M steps/s ({statistics.median(walls):.2f} s; "
        f"{statuses.count('ok')} of {len(statuses)} ok)",
    )
    table.row("readable loop, one process, first 2 episodes", f"{slow_rate:.4f} M steps/s")
    table.row(
        "compiled / readable (steps per second); same arrays on those 2",
        f"{rate / slow_rate:.1f}×; {'yes' if same else 'NO'}",
    )


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table (Markdown)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=int, default=10, help="episodes (default 10)")
    args = parser.parse_args(argv)
    if args.limit < 2:
        parser.error("--limit must be at least 2")
    print_measured(lambda t: coverage_rows(t, args.limit))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The baselines of Sec. VI-D, compiled against the readable loop beside it.

The model-based QP (closed loop and open loop, ``feedback = "model"``) and the pseudoinverse
scheme on paper-D's biased model, and the true-model reference run that campaigns with
``reference = true`` or ``oracle = true`` add to every episode (the first episodes of
``examples/sweep_oracle.toml``). All ran only in the readable loop before 2026-12-25.
Run from the repository root::

    python benchmarks/baselines.py
    python benchmarks/baselines.py --repeats 5 --episodes 6

Per row: the median ``loop_seconds`` of :func:`dmfftc.engine.run` with ``engine = "fast"``
and ``"readable"`` (same process, alternating, after a warm-up run of each), their ratio and
whether the arrays are equal (:func:`real_sensors.compare_rows`). Against an older dmfftc
(``PYTHONPATH=<its worktree>/src``) the rows it cannot compile time the readable loop only.
Nothing here is a test.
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
from dmfftc.campaign import episodes, load_sweep_spec
from dmfftc.scenario.config import ScenarioConfig

_ORACLE = Path(__file__).resolve().parents[1] / "examples" / "sweep_oracle.toml"


def settings(count: int) -> dict[str, ScenarioConfig]:
    """paper-D's three baselines, then the reference runs of ``count`` campaign episodes."""
    d = get_scenario("paper-D")
    out = {
        "paper-D, model-based QP (biased model)": d,
        'paper-D, model-based open loop (feedback = "model")': replace(
            d, controller=replace(d.controller, feedback="model")
        ),
        "paper-D, pseudoinverse (biased model)": replace(
            d, controller=replace(d.controller, kind="pseudoinverse")
        ),
    }
    spec = load_sweep_spec(_ORACLE)
    base = spec.base_config()
    for i, ep in enumerate(episodes(spec)[:count]):
        cfg = ep.config(base, spec)  # the reference of coverage_columns: true model, min-norm
        out[f"`sweep_oracle.toml` episode {i + 1}: true-model reference"] = cfg.with_overrides(
            controller="model-based", objective="min-norm"
        )
    return out


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table (Markdown)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per loop (default 3)")
    parser.add_argument("--episodes", type=int, default=3, help="reference runs (default 3)")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.episodes < 0:
        parser.error("--repeats must be at least 1 and --episodes at least 0")

    def fill(table: Table) -> None:
        title = f"the full runs at 1 kHz: `loop_seconds`, median of {args.repeats}"
        compare_rows(table, title, settings(args.episodes), args.repeats)

    print_measured(fill)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

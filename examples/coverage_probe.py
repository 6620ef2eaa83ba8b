"""Run a candidate controller on the coverage probe set of issue 14 (docs/campaigns.md).

    python examples/coverage_probe.py examples/sweep_kalman_agile.toml --jobs 2

The probe set is chosen by a rule from the best campaign so far (``--best``, default
docs/campaigns/kalman-agile) pooled with every folder of docs/campaigns/ (the coverage
table's witnesses and true-model reference): every feasible single-lock episode that
the best run lost, plus every 10th feasible single lock it kept (in campaign order).
Each probe episode is run with the candidate spec's settings (its base scenario and
estimator; the same start pose, lock and path) and printed next to the best run's RMSE.
The last line counts the kept and lost ones. No rows are written.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from dmfftc.campaign.coverage import feasible_episodes, physical, pooled_rows
from dmfftc.campaign.spec import Episode, episodes, load_sweep_spec

CAMPAIGNS = Path(__file__).resolve().parent.parent / "docs" / "campaigns"


def probe_set(best: str) -> list[tuple[str, int, float, bool]]:
    """``(faults, pose, best RMSE [mm], best kept)`` of the probe episodes, campaign order."""
    folders = sorted(str(p) for p in CAMPAIGNS.iterdir() if (p / "episodes.csv").exists())
    rows, _ = pooled_rows(folders)
    won = feasible_episodes(rows)
    keys = {line.split(",", 1)[0] for line in (Path(best) / "episodes.csv").open()}
    mine = [r for r in rows if r["key"] in keys]
    single = [r for r in mine if "+" not in r["faults"] and physical(r) in won]
    lost = [r for r in single if r["success"] != "True"]
    kept = [r for r in single if r["success"] == "True"][::10]
    chosen = {(r["faults"], int(r["pose"])) for r in lost + kept}
    out = []
    for r in single:
        if (r["faults"], int(r["pose"])) in chosen:
            out.append((r["faults"], int(r["pose"]), float(r["rmse_mm"]), r["success"] == "True"))
    return out


def _run(args: tuple[Episode, Any]) -> tuple[float, str, float]:
    from dmfftc.engine import run

    ep, spec = args
    t0 = time.process_time()
    try:
        res = run(ep.config(spec.base_config(), spec))
        return res.rmse_mm, res.status, time.process_time() - t0
    except Exception as exc:  # a failed run is a lost episode, shown with its error
        return math.nan, type(exc).__name__, time.process_time() - t0


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("spec", help="candidate campaign spec (.toml)")
    ap.add_argument("--best", default=str(CAMPAIGNS / "kalman-agile"))
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    spec = load_sweep_spec(a.spec)
    probe = probe_set(a.best)
    eps = {(("+".join(map(str, e.faults))), e.pose): e for e in episodes(spec)}
    todo = [eps[(f, p)] for f, p, _, _ in probe]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.jobs) as pool:
        results = list(pool.map(_run, [(e, spec) for e in todo]))
    wall = time.perf_counter() - t0
    ok = lambda x: math.isfinite(x) and x <= spec.success_rmse_mm  # noqa: E731
    kept = lost = rescued = 0
    print("| locked | pose | best [mm] | candidate [mm] | status | CPU [s] |")
    print("|---|---|---|---|---|---|")
    for (f, p, best_rmse, best_ok), (rmse, status, cpu) in zip(probe, results, strict=True):
        good = ok(rmse)
        kept += good
        lost += best_ok and not good
        rescued += good and not best_ok
        mark = "" if good == best_ok else (" **rescued**" if good else " **lost**")
        print(f"| θ{f} | {p} | {best_rmse:.4g} | {rmse:.4g}{mark} | {status} | {cpu:.1f} |")
    cpus = sorted(c for _, _, c in results)
    print(
        f"\n{kept}/{len(probe)} kept; {rescued} rescued, {lost} lost against the best; "
        f"median CPU {cpus[len(cpus) // 2]:.1f} s an episode, wall {wall:.0f} s (--jobs {a.jobs})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

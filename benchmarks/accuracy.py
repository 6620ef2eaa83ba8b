"""``paper-exp-accuracy`` over seeds: the registered preset beside the previous one.

Runs the full 300 s scenario (10 Hz camera, σ = 0.2 mm, one frame late) for seeds
0…N−1 with the registered settings (μ1 = 5 s⁻¹ on the fused posterior,
:data:`~dmfftc.scenario.experiments.ACCURACY_FUSED`) and, unless ``--no-baseline``,
with the preset it replaced (:data:`PREVIOUS`: μ1 = 1 s⁻¹, 0.7 of the frame tracked,
``hessian = 0.01``, ``drift = 0.003``), and prints RMSE and largest error [mm] per seed,
the median and maximum of each, and their ratio. The goal of issue 9: RMSE ≤ 0.1 mm.
Serial (the machine is shared); RMSE is measured against the true pen tip.

    python benchmarks/accuracy.py [--seeds N] [--no-baseline]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
import warnings

from dmfftc.scenario import get_scenario
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.simulation import simulate

GOAL_MM = 0.1
#: The preset of 1d9ed41 (RMSE 0.104 mm on seed 0), for the side-by-side run.
PREVIOUS: dict[str, float | str] = {
    "hessian": 0.01,
    "drift": 0.003,
    "track": "frame",
    "frame_weight": 0.7,
}
PREVIOUS_MU1 = 1.0


def previous(cfg: ScenarioConfig) -> ScenarioConfig:
    """``cfg`` with the preset it replaced (:data:`PREVIOUS`, μ1 = 1 s⁻¹)."""
    est = dataclasses.replace(cfg.estimator, params={**cfg.estimator.params, **PREVIOUS})
    ctl = dataclasses.replace(cfg.controller, mu1=PREVIOUS_MU1)
    return dataclasses.replace(cfg, estimator=est, controller=ctl)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default 10)")
    ap.add_argument("--no-baseline", action="store_true", help="skip the previous preset")
    args = ap.parse_args(argv)
    variants = {"registered": lambda c: c}
    if not args.no_baseline:
        variants["previous"] = previous
    rows: dict[str, list[float]] = {k: [] for k in variants}
    print("seed | " + " | ".join(f"{k} RMSE, max [mm]" for k in variants))
    start = time.perf_counter()
    for seed in range(args.seeds):
        base = get_scenario("paper-exp-accuracy").with_overrides(seed=seed)
        cells = []
        for name, make in variants.items():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = simulate(make(base))
            rows[name].append(res.rmse_mm)
            flag = "" if res.status == "ok" else f" ({res.status})"
            cells.append(f"{res.rmse_mm:.4f}, {res.max_error_mm:.3f}{flag}")
        print(f"{seed} | " + " | ".join(cells), flush=True)
    for name, vals in rows.items():
        med, mx = statistics.median(vals), max(vals)
        verdict = "ok" if mx <= GOAL_MM else ("median ok" if med <= GOAL_MM else "MISSED")
        print(f"# {name}: median {med:.4f} mm, max {mx:.4f} mm (goal ≤ {GOAL_MM} mm: {verdict})")
    if len(rows) == 2:
        ratio = statistics.median(rows["registered"]) / statistics.median(rows["previous"])
        print(f"# registered / previous (medians): {ratio:.2f}")
    print(f"# {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The estimator tuning sweeps quoted in docs/estimators.md and docs/experiments.md, rerun.

Each sweep varies one setting of one scenario and prints RMSE and largest error [mm] per
value (and the status when a run is not ``ok``); everything else is the scenario's own.

* ``paper-B``: the secant-type estimators on paper-B (ideal sensors, 20 s at 1 kHz):
  Broyden's ``gain`` γ, Kalman's ``q``, RLS's ``forgetting`` λ (docs/estimators.md).
* ``accuracy``: the fused filter's ``hessian`` and ``drift`` and the gain μ1 [1/s] of the
  registered ``paper-exp-accuracy`` preset, seed 0 (300 s on MuJoCo: ~6 s a run).
* ``paper-B-hessian``: the fused filter's Hessian state on paper-B with σr = 1e-4 m (the
  ``--variant hessian`` settings of benchmarks/noise.py), median of seeds 0–2.
* ``accuracy-previous``: the same settings around the preset it replaced (μ1 = 1 s⁻¹, 0.7
  of the frame tracked; :data:`accuracy.PREVIOUS`), the history in docs/estimators.md.

    python benchmarks/tuning.py {paper-B,paper-B-hessian,accuracy,accuracy-previous}
        [--only SETTING]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

from dmfftc.scenario import get_scenario
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.simulation import simulate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from accuracy import previous  # the sibling benchmarks' settings
from noise import VARIANTS

Transform = Callable[[ScenarioConfig, float], ScenarioConfig]


def _param(kind: str | None, name: str) -> Transform:
    """Set ``estimator.params[name]`` (and the estimator ``kind`` when given)."""

    def apply(cfg: ScenarioConfig, value: float) -> ScenarioConfig:
        est = cfg.estimator
        if kind is not None:
            est = dataclasses.replace(est, kind=kind, params={})
        est = dataclasses.replace(est, params={**est.params, name: value})
        return dataclasses.replace(cfg, estimator=est)

    return apply


def _broyden_gain(cfg: ScenarioConfig, value: float) -> ScenarioConfig:
    """Broyden's gain γ = μ2 φ (set through ``estimator.mu2``, which the scenario gives)."""
    est = dataclasses.replace(cfg.estimator, kind="broyden", params={}, mu2=value / cfg.dt)
    return dataclasses.replace(cfg, estimator=est)


def _mu1(cfg: ScenarioConfig, value: float) -> ScenarioConfig:
    return dataclasses.replace(cfg, controller=dataclasses.replace(cfg.controller, mu1=value))


def _noisy_hessian(cfg: ScenarioConfig) -> ScenarioConfig:
    """``cfg`` with σr = 1e-4 m and the fused filter of ``noise.py --variant hessian``."""
    cfg = cfg.with_overrides(position_noise=1e-4, estimator="fused")
    est = dataclasses.replace(cfg.estimator, params=dict(VARIANTS["hessian"]))
    return dataclasses.replace(cfg, estimator=est)


#: sweep → (scenario, base transform, {setting: (transform, values)}); seeds of each run
SWEEPS: dict[str, tuple[str, Callable[[ScenarioConfig], ScenarioConfig], dict]] = {
    "paper-B": (
        "paper-B",
        lambda c: c,
        {
            "broyden gain": (_broyden_gain, [0.03, 0.1, 0.2, 0.5, 1.0]),
            "kalman q": (_param("kalman", "q"), [1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0]),
            "rls forgetting": (
                _param("rls", "forgetting"),
                [0.9, 0.95, 0.98, 0.99, 0.995, 0.999],
            ),
        },
    ),
    "paper-B-hessian": (
        "paper-B",
        _noisy_hessian,
        {
            "hessian": (_param(None, "hessian"), [0.01, 0.03, 0.3]),
            "p_hessian": (_param(None, "p_hessian"), [0.03, 0.1, 0.3]),
            "drift": (_param(None, "drift"), [0.001, 0.003]),
        },
    ),
    "accuracy": (
        "paper-exp-accuracy",
        lambda c: c,
        {
            "hessian": (_param(None, "hessian"), [0.01, 0.03, 0.1]),
            "drift": (_param(None, "drift"), [0.0003, 0.001, 0.003]),
            "mu1": (_mu1, [2.5, 3.0, 5.0, 7.0, 10.0]),
        },
    ),
    "accuracy-previous": (
        "paper-exp-accuracy",
        previous,
        {
            "hessian": (_param(None, "hessian"), [0.003, 0.01, 0.03, 0.3]),
            "drift": (_param(None, "drift"), [0.001, 0.003, 0.005]),
            "frame_weight": (_param(None, "frame_weight"), [1.0, 0.8, 0.6, 0.4]),
            "mu1": (_mu1, [0.7, 0.85, 1.0, 1.2]),
        },
    ),
}

#: seeds of each sweep's runs (default: seed 0 only)
SEEDS: dict[str, tuple[int, ...]] = {"paper-B-hessian": (0, 1, 2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", choices=sorted(SWEEPS), help="which sweep")
    ap.add_argument("--only", help="run only this setting (e.g. 'kalman q')")
    args = ap.parse_args(argv)
    scenario, base_of, settings = SWEEPS[args.sweep]
    if args.only is not None and args.only not in settings:
        ap.error(f"--only: {args.only!r} is not a setting of {args.sweep} ({', '.join(settings)})")
    base = base_of(get_scenario(scenario))
    seeds = SEEDS.get(args.sweep, (0,))
    start = time.perf_counter()
    for name, (apply, values) in settings.items():
        if args.only is not None and name != args.only:
            continue
        cells = []
        for value in values:
            rmse, worst, flags = [], [], set()
            for seed in seeds:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    res = simulate(apply(base.with_overrides(seed=seed), value))
                rmse.append(res.rmse_mm)
                worst.append(res.max_error_mm)
                if res.status != "ok":
                    flags.add(res.status)
            flag = f" ({', '.join(sorted(flags))})" if flags else ""
            cells.append(f"{value:g} → {statistics.median(rmse):.3g}, {max(worst):.2g}{flag}")
        what = "RMSE, max [mm]" if len(seeds) == 1 else f"median RMSE, max [mm] of seeds {seeds}"
        print(f"{scenario} {name} ({what}): " + "; ".join(cells), flush=True)
    print(f"# {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

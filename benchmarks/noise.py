"""Tracking under sensor noise: the fused default beside the noise floor and the true model.

For each case (paper-B; the 7-joint iiwa14 on paper-B's path, position task; paper-G's
Eq. (68) path with θ3 locked over 8–12 s and θ4 from 12 s) and each noise setting,
seeds 0–9, it prints the median RMSE [mm] of

* ``floor``: σ·√(μ1φ/(2 − μ1φ))·√3, the steady error of a loop with the true Jacobian on
  raw samples of noise σ per axis (issue 9; for σθ it is not defined: the goal is 0.02 mm);
* ``model``: the model-based controller (true DH table) on the same noisy measurements;
* ``fused``: the default model-free run (``estimator.kind = "auto"`` → ``fused``);

and ``fused/floor``, ``fused/model``, the goal (on the median), how many runs lost the path
(RMSE > 1 mm), how many fused runs the health monitor flagged (status not ``ok``,
e.g. the motion check of docs/runtime.md, Eq. (H1)) and the largest fused RMSE over the
seeds. ``--quick``: seeds 0–2, 5 s per
run. Serial (the machine is shared); the simulation loop time is not what is measured.

``--variant hessian`` runs the fused filter with the Hessian state and a partial frame
weight (:data:`VARIANTS`, docs/estimators.md, Eqs. (F1h), (F7)) instead of its defaults;
``--variant revolute`` the revolute-chain prediction of ``J`` with learnt axes
(``structure = "revolute"``, Eqs. (F8)–(F10)); ``--seeds N`` runs seeds 0…N−1 (default
10, 3 with ``--quick``); ``--settings 4,5`` only those rows of :data:`SETTINGS` (1-based:
1–3 σr = 1e-5, 1e-4, 1e-3 m; 4 σθ = 1e-4 rad; 5 both 1e-4); ``--no-model`` skips the
model-based runs (``model`` then reads nan; the fused runs do not depend on them).

    python benchmarks/noise.py [--quick] [--seeds N] [--variant default|hessian|revolute]
        [--cases paper-B,iiwa14-B,paper-G] [--settings 1,2,3,4,5] [--no-model]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import sys
import time
import warnings

from dmfftc.result import Result
from dmfftc.robot import iiwa14
from dmfftc.scenario import get_scenario
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.simulation import simulate

#: (σr [m], σθ [rad], goal as a multiple of the floor, or an absolute goal [mm])
SETTINGS: tuple[tuple[float, float, float | None, float | None], ...] = (
    (1e-5, 0.0, 1.0, None),
    (1e-4, 0.0, 0.9, None),
    (1e-3, 0.0, 1.0, None),
    (0.0, 1e-4, None, 0.02),
    (1e-4, 1e-4, None, 0.02),
)
LOST_MM = 1.0
#: Fused-filter settings beyond the defaults, by ``--variant`` name (``estimator.params``).
VARIANTS: dict[str, dict[str, float | str]] = {
    "default": {},
    "hessian": {
        "hessian": 0.03,
        "p_hessian": 0.1,
        "drift": 0.001,
        "drift_rate": 0.0,
        "track": "frame",
        "frame_weight": 0.15,
    },
    "revolute": {"structure": "revolute"},
}


def _iiwa_b() -> ScenarioConfig:
    """paper-B's path and fault (θ3 locked) on the 7-joint iiwa14, position task."""
    base = get_scenario("paper-B")
    return dataclasses.replace(
        base,
        name="iiwa14-B",
        robot=iiwa14(),
        theta0=(0.3, 0.7, -0.2, -1.3, 0.4, 0.9, 0.2),
        description="iiwa14, paper-B's path, θ3 locked",
    )


CASES = {"paper-B": lambda: get_scenario("paper-B"), "iiwa14-B": _iiwa_b}
CASES["paper-G"] = lambda: get_scenario("paper-G")


def floor_mm(cfg: ScenarioConfig, sigma: float) -> float:
    """σ·√(μ1φ/(2 − μ1φ))·√3 [mm] (the issue's noise floor)."""
    k = cfg.controller.mu1 * cfg.dt
    return 1e3 * sigma * math.sqrt(k / (2.0 - k)) * math.sqrt(3.0)


def _run(cfg: ScenarioConfig) -> Result:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(cfg)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="seeds 0-2, 5 s per run")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    ap.add_argument("--seeds", type=int, default=None, help="seeds 0..N-1 (default 10)")
    ap.add_argument("--variant", default="default", choices=sorted(VARIANTS))
    ap.add_argument(
        "--settings", default=None, help="comma-separated 1-based rows of SETTINGS (default all)"
    )
    ap.add_argument("--no-model", action="store_true", help="skip the model-based runs")
    args = ap.parse_args(argv)
    seeds = range(args.seeds if args.seeds else (3 if args.quick else 10))
    rows = [SETTINGS[int(i) - 1] for i in args.settings.split(",")] if args.settings else SETTINGS
    extra = VARIANTS[args.variant]
    print(
        f"# noise benchmark, seeds {seeds.start}–{seeds.stop - 1}"
        + (" (quick)" if args.quick else "")
        + f", fused variant {args.variant!r} {extra if extra else ''}"
    )
    print(
        "case | σr [m] | σθ [rad] | floor | model | fused | fused/floor | fused/model | goal | "
        "lost | flagged | loop µs (model, fused) | fused max"
    )
    failures = 0
    start = time.perf_counter()
    for name in args.cases.split(","):
        base = CASES[name]()
        if args.quick:
            base = base.with_overrides(duration=5.0)
        for sr, st, rel, absolute in rows:
            fused, model, lost, flagged, t_f, t_m = [], [], 0, 0, [], []
            for seed in seeds:
                cfg = base.with_overrides(position_noise=sr, joint_noise=st, seed=seed)
                rm = None if args.no_model else _run(cfg.with_overrides(controller="model-based"))
                if extra:
                    est = cfg.estimator
                    params = {**est.params, **extra}
                    cfg = dataclasses.replace(
                        cfg, estimator=dataclasses.replace(est, kind="fused", params=params)
                    )
                rf = _run(cfg)
                f = rf.rmse_mm
                fused.append(f)
                model.append(math.nan if rm is None else rm.rmse_mm)
                t_f.append(1e6 * rf.loop_seconds / rf.steps)
                t_m.append(math.nan if rm is None else 1e6 * rm.loop_seconds / rm.steps)
                lost += int(not (f <= LOST_MM))
                flagged += int(rf.status != "ok")
            fl = floor_mm(base, sr) if sr > 0 and st == 0 else math.nan
            mf, mm = statistics.median(fused), statistics.median(model)
            goal = rel * fl if rel is not None else absolute
            assert goal is not None
            ok = mf <= goal and lost == 0 and flagged == 0
            failures += int(not ok)
            goal_txt = f"≤ {rel:g}× floor" if rel is not None else f"≤ {absolute:g} mm"
            print(
                f"{name} | {sr:g} | {st:g} | {fl:.4f} | {mm:.4f} | {mf:.4f} | {mf / fl:.2f} | "
                f"{mf / mm:.2f} | {goal_txt} {'ok' if ok else 'MISSED'} | {lost} | {flagged} | "
                f"{statistics.median(t_m):.0f}, {statistics.median(t_f):.0f} | {max(fused):.4f}",
                flush=True,
            )
    print(f"# {failures} setting(s) missed their goal; {time.perf_counter() - start:.0f} s")
    _deliberate_failures()
    return 0


def _deliberate_failures() -> None:
    """Runs that must fail, and must be seen to (RMSE > 1 mm or non-finite: ``lost``)."""
    from dmfftc.trajectory import Paper67

    base = get_scenario("paper-B").with_overrides(duration=2.0)
    cases = {
        "ds1 on σr = 1e-5 m (differences the noise twice)": base.with_overrides(
            position_noise=1e-5, estimator="ds1"
        ),
        "path out of reach (r = 2 m)": dataclasses.replace(
            base, trajectory=Paper67(r=2.0, T_d=2.0)
        ),
    }
    print("deliberate failure | RMSE [mm] | lost | status | motion check")
    for label, cfg in cases.items():
        res = _run(cfg)
        lost = not (res.rmse_mm <= LOST_MM)
        motion = any("no longer predicts" in w for w in res.warnings)
        print(
            f"{label} | {res.rmse_mm:.3g} | {'lost' if lost else 'NOT LOST'} | {res.status} | "
            f"{'flagged' if motion else '-'}"
        )


if __name__ == "__main__":
    sys.exit(main())

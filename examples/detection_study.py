"""Detection under sensor noise: false alarms, misses, latency against the physical bound.

For each sensor setting (encoder noise σθ [rad], end-effector noise σr [m]):

* ``--runs`` healthy runs from seeded random start poses on random circles: any event
  is a false alarm; tracking is the RMSE of the true end effector;
* ``--lock-runs`` runs per joint 1..6 of the Jaco2, each with that joint locking at a
  random instant in [0.3, 0.7] of the run: the latency of its ``locked`` event,
  compared with the physical bound of :func:`dmfftc.displacement.lock_bound` (the
  first instant the commands sent after the onset have a centred energy of K σθ,
  docs/observer.md; ``–``: the test fired before the commands reached it), and the
  tracking through detection beside the same run with the fault told.

Every run uses the default estimator (``auto``): DS-I on ideal sensors, the fused estimator
(docs/estimators.md) on declared noise; ``--estimator kalman`` gives the Kalman estimator
behind a 5 ms prefilter instead (the setting of the first noisy study).

Run:  python examples/detection_study.py [--runs 100] [--lock-runs 3] [--duration 6]
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from typing import Any

import numpy as np

from dmfftc import simulate
from dmfftc.campaign import SweepSpec, start_poses
from dmfftc.displacement import lock_bound
from dmfftc.faults import Fault
from dmfftc.scenario import ScenarioConfig, get_scenario
from dmfftc.trajectory import Circle

#: (σθ [rad], σr [m]) settings of the study.
SETTINGS = ((0.0, 0.0), (1e-5, 0.0), (1e-4, 0.0), (1e-4, 1e-4))
#: Commanded speed [rad/s] above which a lock must be found within 100 ms (issue 15).
FAST = 0.05


def _config(
    noise: tuple[float, float],
    duration: float,
    seed: int,
    theta0: tuple[float, ...],
    traj: Circle,
    faults: tuple[Fault, ...] = (),
    estimator: str = "auto",
) -> ScenarioConfig:
    base = get_scenario("paper-A")
    cfg = replace(
        base,
        theta0=theta0,
        trajectory=traj,
        faults=faults,
        detect=True,
        seed=seed,
        duration=duration,
        name=f"study-{seed}",
    )
    if noise[0] > 0 or noise[1] > 0:
        cfg = cfg.with_overrides(joint_noise=noise[0], position_noise=noise[1])
        if estimator == "kalman":
            cfg = cfg.with_overrides(estimator="kalman")
            cfg = replace(cfg, estimator=replace(cfg.estimator, filter_tau=0.005))
    return cfg


def _cases(count: int, seed: int) -> list[tuple[tuple[float, ...], Circle]]:
    robot = get_scenario("paper-A").robot
    spec = SweepSpec(poses=count, pose_seed=seed, min_sigma=0.05, pose_margin=0.3)
    poses = start_poses(robot, spec, [()])
    rng = np.random.default_rng(seed)
    out = []
    for q in poses:
        normal = rng.normal(size=3)
        out.append(
            (
                q,
                Circle(
                    radius=float(rng.uniform(0.01, 0.02)),
                    period=10.0,
                    normal=tuple(normal / np.linalg.norm(normal)),
                ),
            )
        )
    return out


def lock_case(res: Any, joint: int, onset: float) -> dict[str, Any]:
    """Latency, physical bound and commanded speed of one lock run (``joint`` 1-based)."""
    cfg = res.config
    dt, obs = cfg.dt, cfg.observer
    k0 = round(onset / dt)
    hits = [e for e in res.detections if e.kind == "locked" and e.joint == joint]
    latency = hits[0].latency_s if hits else None
    # the commands sent until the detection (after it the joint is commanded 0)
    stop = None if latency is None else k0 + round(latency / dt)
    u = res.command[k0:stop, joint - 1]
    bound = lock_bound(
        u,
        dt,
        cfg.sensors.joint_noise,
        sigmas=obs.fast_sigmas,
        window=obs.fast_window,
        min_step=max(1e-9, dt * 1e-4),
        ratio=obs.fast_ratio,
        conf=obs.confidence,
    )
    speed = float(np.abs(u[: max(1, round(0.02 / dt))]).mean())  # first 20 ms
    return {
        "joint": joint,
        "onset_s": onset,
        "latency_s": latency,
        "bound_s": bound,
        "speed_rad_s": speed,
        "rmse_mm": res.rmse_mm,
        "other_events": [
            e.describe() for e in res.detections if not (e.kind == "locked" and e.joint == joint)
        ],
    }


def study(
    runs: int = 100,
    lock_runs: int = 3,
    duration: float = 6.0,
    settings: tuple[tuple[float, float], ...] = SETTINGS,
    seed: int = 0,
    estimator: str = "auto",
) -> list[dict[str, Any]]:
    """One row per sensor setting (see the module docstring)."""
    rows = []
    healthy = _cases(runs, seed)
    locking = _cases(6 * lock_runs, seed + 1)
    rng = np.random.default_rng(seed + 2)
    onsets = rng.uniform(0.3 * duration, 0.7 * duration, 6 * lock_runs)
    for noise in settings:
        alarms: list[str] = []
        rmse = []
        for i, (q, traj) in enumerate(healthy):
            res = simulate(_config(noise, duration, seed + i, q, traj, estimator=estimator))
            alarms.extend(f"run {i}: {e.describe()}" for e in res.detections)
            rmse.append(res.rmse_mm)
        cases = []
        for c, ((q, traj), onset) in enumerate(zip(locking, onsets, strict=True)):
            joint = 1 + c % 6
            fault = (Fault("lock", (joint,), float(onset)),)
            cfg = _config(noise, duration, seed + 100 + c, q, traj, fault, estimator)
            case = lock_case(simulate(cfg), joint, float(onset))
            case["told_rmse_mm"] = simulate(replace(cfg, detect=False)).rmse_mm
            cases.append(case)
        rows.append(
            {
                "joint_noise": noise[0],
                "position_noise": noise[1],
                "healthy_runs": len(healthy),
                "false_alarm_runs": len({a.split(":")[0] for a in alarms}),
                "false_alarms": alarms,
                "healthy_rmse_mm_median": float(np.median(rmse)),
                "healthy_rmse_mm_max": float(np.max(rmse)),
                "tracked": int(np.sum(np.array(rmse) < 0.05)),
                "locks": cases,
            }
        )
    return rows


def verdict(case: dict[str, Any]) -> str:
    """``ok`` when found within bound + 20 ms (and ≤ 100 ms if commanded ≥ 0.05 rad/s).

    A bound of ``inf`` with a detection means the test fired before the commands sent
    reached it (a lucky noise sample): ok.
    """
    lat, bound = case["latency_s"], case["bound_s"]
    if lat is None:
        return "miss" if math.isfinite(bound) else "unobservable"
    late = (math.isfinite(bound) and lat > bound + 0.020 + 1e-9) or (
        case["speed_rad_s"] >= FAST and lat > 0.100 + 1e-9
    )
    return "late" if late else "ok"


def table(rows: list[dict[str, Any]]) -> str:
    """The rows as Markdown: one summary table and one line per lock."""

    def ms(v: float | None) -> str:
        return "–" if v is None or not math.isfinite(v) else f"{1e3 * v:.0f}"

    out = [
        "| σθ [rad] | σr [m] | healthy runs with a false alarm | healthy RMSE median / max "
        "[mm] | locks of θ1–θ5 ok / late / missed | latency − bound, θ1–θ5 max [ms] |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        five = [c for c in r["locks"] if c["joint"] <= 5]
        v = [verdict(c) for c in five]
        over = [
            c["latency_s"] - c["bound_s"]
            for c in five
            if c["latency_s"] is not None and math.isfinite(c["bound_s"])
        ]
        out.append(
            f"| {r['joint_noise']:g} | {r['position_noise']:g} | {r['false_alarm_runs']} of "
            f"{r['healthy_runs']} | {r['healthy_rmse_mm_median']:.4f} / "
            f"{r['healthy_rmse_mm_max']:.4f} | {v.count('ok')} / {v.count('late')} / "
            f"{v.count('miss')} | {ms(max(over)) if over else '–'} |"
        )
    out += [
        "",
        "| σθ [rad] | σr [m] | joint | speed [rad/s] | latency [ms] | bound [ms] | verdict "
        "| RMSE [mm] | RMSE, fault told [mm] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        for c in r["locks"]:
            out.append(
                f"| {r['joint_noise']:g} | {r['position_noise']:g} | θ{c['joint']} | "
                f"{c['speed_rad_s']:.3f} | {ms(c['latency_s'])} | {ms(c['bound_s'])} | "
                f"{verdict(c)} | {c['rmse_mm']:.4f} | {c['told_rmse_mm']:.4f} |"
            )
    return "\n".join(out)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=100, help="healthy runs per setting")
    ap.add_argument("--lock-runs", type=int, default=3, help="lock runs per joint and setting")
    ap.add_argument("--duration", type=float, default=6.0, help="run length [s]")
    ap.add_argument("--noisy-only", action="store_true", help="only σθ = 1e-4 rad settings")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    ap.add_argument(
        "--estimator",
        choices=("auto", "kalman"),
        default="auto",
        help="noisy runs: the default (fused) or kalman behind a 5 ms prefilter",
    )
    args = ap.parse_args()
    chosen = tuple(s for s in SETTINGS if s[0] == 1e-4) if args.noisy_only else SETTINGS
    result = study(args.runs, args.lock_runs, args.duration, chosen, estimator=args.estimator)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=1, default=float)
    print(table(result))

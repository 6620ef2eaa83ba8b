"""Detection latency and false alarms at several encoder-noise levels (issue 3's table).

For each noise level: ``--runs`` healthy runs from seeded random start poses and
random circles (any event is a false alarm), and one run per joint 1..6 of the
Jaco2 with that joint locking at a random instant (the latency of its detection).
Noise-free runs use DS-I; noisy ones the Kalman estimator behind a 5 ms prefilter
(DS-I does not survive 1e-5 rad of encoder noise at 1 kHz: docs/observer.md).

Run:  python examples/detection_study.py [--runs 50] [--duration 10]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

import numpy as np

from dmfftc import simulate
from dmfftc.campaign import SweepSpec, start_poses
from dmfftc.faults import Fault
from dmfftc.scenario import ScenarioConfig, get_scenario
from dmfftc.trajectory import Circle

NOISES = (0.0, 1e-5, 1e-4)


def _config(noise: float, duration: float, seed: int, theta0: tuple[float, ...],
            traj: Circle, faults: tuple[Fault, ...] = ()) -> ScenarioConfig:
    base = get_scenario("paper-A")
    cfg = replace(base, theta0=theta0, trajectory=traj, faults=faults, detect=True, seed=seed,
                  duration=duration, name=f"study-{seed}")
    if noise > 0:
        cfg = cfg.with_overrides(joint_noise=noise, estimator="kalman")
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
        out.append((q, Circle(radius=float(rng.uniform(0.01, 0.02)), period=10.0,
                              normal=tuple(normal / np.linalg.norm(normal)))))
    return out


def study(runs: int = 50, duration: float = 10.0, noises: tuple[float, ...] = NOISES,
          seed: int = 0) -> list[dict[str, object]]:
    """One row per noise level: false alarms in healthy runs, latency per locked joint."""
    rows = []
    healthy = _cases(runs, seed)
    locking = _cases(6, seed + 1)
    rng = np.random.default_rng(seed + 2)
    onsets = rng.uniform(0.3 * duration, 0.7 * duration, 6)
    for noise in noises:
        alarms, tracked = 0, 0
        for i, (q, traj) in enumerate(healthy):
            res = simulate(_config(noise, duration, seed + i, q, traj))
            alarms += bool(res.detections)
            tracked += res.rmse_mm < 0.05
        latency: dict[int, float] = {}
        for j, ((q, traj), onset) in enumerate(zip(locking, onsets, strict=True), start=1):
            fault = (Fault("lock", (j,), float(onset)),)
            res = simulate(_config(noise, duration, seed + 100 + j, q, traj, fault))
            hits = [e for e in res.detections if e.kind == "locked" and e.joint == j]
            latency[j] = hits[0].latency_s if hits and hits[0].latency_s is not None \
                else math.nan
        rows.append({"noise": noise, "healthy_runs": len(healthy), "false_alarms": alarms,
                     "tracked": tracked, "latency_s": latency})
    return rows


def table(rows: list[dict[str, object]]) -> str:
    """The rows as Markdown."""
    lines = ["| encoder noise [rad] | healthy runs with a false alarm | healthy runs tracked "
             "(RMSE < 0.05 mm) | latency θ1 … θ6 [ms] (– : not detected) |",
             "|---|---|---|---|"]
    for r in rows:
        lat = r["latency_s"]
        assert isinstance(lat, dict)
        cells = " / ".join("–" if math.isnan(v) else f"{1e3 * v:.0f}" for v in lat.values())
        lines.append(f"| {r['noise']:g} | {r['false_alarms']} of {r['healthy_runs']} | "
                     f"{r['tracked']} of {r['healthy_runs']} | {cells} |")
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=50, help="healthy runs per noise level")
    ap.add_argument("--duration", type=float, default=10.0, help="run length [s]")
    args = ap.parse_args()
    print(table(study(args.runs, args.duration)))

"""The bound of the revolute-chain prediction: the fused filter with the TRUE joint axes.

An experiment, not a controller: at every prediction the true axes of the plant's DH table
at the filter's joint angles are written into the axis states of ``structure = "revolute"``
(Eqs. (F8)–(F10), docs/estimators.md) and their covariance is zeroed, so the filter knows
exactly how ``J`` changes with ``θ`` and learns only ``p`` and ``J``. Beside it, the same
filter with the axes learnt from the frames (the registered setting) and the defaults.
paper-B by default, σr = σθ = 1e-4, full duration, seeds 0–2; prints RMSE [mm] per seed
and the medians. (The oracle takes the angles at the step's start from the filter's
clock, so it is meant for cases without camera latency, where nothing is replayed.)

``--param key=value`` (repeatable) adds a fused option to every row; ``--rows`` picks rows.

    python benchmarks/revolute_bound.py [--case paper-B] [--seeds 3] [--sr 1e-4] [--st 1e-4]
        [--param drift=1e-4] [--rows true,learnt,defaults]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

import dmfftc.estimator as registry
from dmfftc.estimator.fused import FusedEstimator
from dmfftc.robot import DHRobot
from dmfftc.simulation import simulate

sys.path.insert(0, str(Path(__file__).parent))
from noise import CASES


class _TrueAxes(FusedEstimator):
    """``structure = "revolute"`` with the plant's true axes (reads the model: oracle only)."""

    robot: DHRobot

    def _predict(self, x: np.ndarray, P: np.ndarray, dtheta: np.ndarray, q: Any) -> None:
        oz = self.m + self.m * self.n
        frames = self.robot.frames(self._theta - dtheta)  # the angles at the step's start
        x[oz:] = (frames[:-1, :3, 2] * np.asarray(self.robot.sign)[:, None]).ravel()
        P[oz:, :] = 0.0
        P[:, oz:] = 0.0
        super()._predict(x, P, dtheta, (q[0], q[1], q[2], 0.0))


def _run(cfg: Any, params: dict[str, Any], oracle: DHRobot | None) -> float:
    est = cfg.estimator
    cfg = dataclasses.replace(
        cfg, estimator=dataclasses.replace(est, kind="fused", params={**est.params, **params})
    )
    make = registry.make_estimator
    if oracle is not None:

        def make_oracle(name: str, dt: float, **options: Any) -> Any:
            e = _TrueAxes(dt, **options)
            e.robot = oracle
            return e

        registry.make_estimator = make_oracle  # type: ignore[assignment]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return simulate(cfg).rmse_mm
    finally:
        registry.make_estimator = make


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="paper-B", choices=sorted(CASES))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--sr", type=float, default=1e-4, help="camera noise σr [m]")
    ap.add_argument("--st", type=float, default=1e-4, help="encoder noise σθ [rad]")
    ap.add_argument("--param", action="append", default=[], help="key=value fused option")
    ap.add_argument("--rows", default="true,learnt,defaults")
    args = ap.parse_args()
    extra: dict[str, Any] = {}
    for item in args.param:
        key, _, value = item.partition("=")
        try:
            extra[key] = float(value)
        except ValueError:
            extra[key] = value
    base = CASES[args.case]()
    rows = {
        "true": ({"structure": "revolute", **extra}, base.robot),
        "learnt": ({"structure": "revolute", **extra}, None),
        "defaults": (extra, None),
    }
    print(f"# {args.case}, σr = {args.sr:g} m, σθ = {args.st:g} rad, {extra}, RMSE [mm]")
    for label in args.rows.split(","):
        params, oracle = rows[label]
        out = []
        for seed in range(args.seeds):
            cfg = base.with_overrides(position_noise=args.sr, joint_noise=args.st, seed=seed)
            out.append(_run(cfg, params, oracle))
        seeds = " ".join(f"{v:.4f}" for v in out)
        print(f"{label}: {seeds} | median {statistics.median(out):.4f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

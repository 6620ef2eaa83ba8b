"""RMSE of every Jacobian estimator on paper-B, paper-C and paper-E, with and
without end-effector position noise (issue 4's estimator table).

Noise-free runs use each estimator as it is; noisy runs (Gaussian camera noise at
every step, seeded) put every estimator behind the same 5 ms prefilter and give
the Kalman filter the matching measurement variance ``r = 2σ²``.

Run:  python examples/estimator_study.py [--duration SECONDS]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from dmfftc import simulate
from dmfftc.scenario import get_scenario

ESTIMATORS = ("ds1", "ds2", "broyden", "kalman", "rls")
SCENARIOS = ("paper-B", "paper-C", "paper-E")
NOISES = (0.0, 1e-5, 1e-4)  # [m]: none, 0.01 mm, 0.1 mm


def run(
    scenario: str,
    estimator: str,
    noise: float,
    duration: float | None = None,
    filter_tau: float = 0.005,
) -> tuple[float, int]:
    """(RMSE [mm], estimator resets) of one combination."""
    cfg = get_scenario(scenario).with_overrides(
        estimator=estimator, position_noise=noise, duration=duration, seed=1
    )
    if noise > 0:
        params = {"r": 2 * noise**2} if estimator == "kalman" else {}
        cfg = replace(cfg, estimator=replace(cfg.estimator, filter_tau=filter_tau, params=params))
    res = simulate(cfg)
    return res.rmse_mm, res.estimator_failures


def main(duration: float | None = None) -> str:
    """The table as Markdown."""
    head = "| scenario | position noise [mm] | " + " | ".join(ESTIMATORS) + " |"
    lines = [head, "|---|---|" + "---|" * len(ESTIMATORS)]
    for sc in SCENARIOS:
        for noise in NOISES:
            cells = []
            for est in ESTIMATORS:
                rmse, resets = run(sc, est, noise, duration)
                cells.append(f"{rmse:.2g}" + (f" ({resets} resets)" if resets else ""))
            lines.append(f"| {sc} | {1e3 * noise:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=None, help="shorten every run [s]")
    print(main(ap.parse_args().duration))

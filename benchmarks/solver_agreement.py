"""Do the QP backends agree on the QPs of a real run? (issue 4's solver table)

Runs paper-B once with the exact solver, rebuilds the QP2 of every k-th step
from the logged measurements and Jacobian estimates, and solves each with
every backend, cold, one call at a time. Prints, per backend, the largest
difference to the exact solver's answer [rad/s] and the median time per solve.

    python benchmarks/solver_agreement.py [--every 10]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import dmfftc
from dmfftc.controller import assemble_qp
from dmfftc.solver import available_solvers, make_solver


def problems(every: int) -> list[tuple[np.ndarray, ...]]:
    res = dmfftc.simulate(dmfftc.get_scenario("paper-B").with_overrides(solver="exact"))
    cfg, robot = res.config, res.config.robot
    out = []
    for k in range(0, res.steps, every):
        locked = res.locked[k]
        idx = np.flatnonzero(locked)
        C = np.zeros((3 + len(idx), robot.n))
        for r, j in enumerate(idx):
            C[3 + r, j] = 1.0
        d = np.zeros(3 + len(idx))
        lo, hi = np.zeros(robot.n), np.zeros(robot.n)
        assemble_qp(
            res.J_est[k + 1],
            locked,
            res.r_d[k],
            res.rd_dot[k],
            res.r_e[k],
            res.theta[k],
            cfg.controller.mu1,
            cfg.controller.beta,
            np.array(robot.lower),
            np.array(robot.upper),
            np.array(robot.velocity_limit),
            res.speed_limit[k],
            C,
            d,
            lo,
            hi,
        )
        out.append((C, d, lo, hi))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--every", type=int, default=10, help="use every k-th step's QP")
    args = ap.parse_args()
    qps = problems(args.every)
    exact = make_solver("exact")
    ref = [exact.solve(*qp) for qp in qps]
    names = [n for n in available_solvers() if n != "lvi"]
    print(f"{len(qps)} QPs of paper-B (n = 6, p = 4, every {args.every}th step)")
    print(f"{'solver':22s} {'max |x - x_exact| [rad/s]':>26s} {'median solve [µs]':>18s}")
    for name in ["lvi:50", "lvi:2000", *names]:
        solver = (
            make_solver("lvi", iterations=int(name[4:]))
            if name.startswith("lvi:")
            else make_solver(name)
        )
        worst, times = 0.0, []
        for qp, x_ref in zip(qps, ref, strict=True):
            solver.reset()  # cold: no warm start across these independent QPs
            t0 = time.perf_counter()
            x = solver.solve(*qp)
            times.append(time.perf_counter() - t0)
            worst = max(worst, float(np.abs(x - x_ref).max()))
        print(f"{name:22s} {worst:26.2e} {1e6 * np.median(times):18.1f}")


if __name__ == "__main__":
    main()

"""Kernels run with their sizes as constants against their loops: the exact QP kernel.

``dmfftc.solver.exact_kernel.exact_kernel`` (what the solver and the compiled loop call) runs
a call that converges at the warm start or after one full Newton step with the sizes as
constants, for the shapes of ``UNROLLED_SIZES`` (paper-B: n = 6, p = 4), and hands every
other call to ``exact_kernel_loops``, the loop version. Both run here over the same
warm-started sequence of QPs, from a compiled loop, timed by the CPU time of this thread
(compilation outside), in alternating rounds::

    python benchmarks/unrolled_kernels.py
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from bench_util import stack_qps  # beside this script
from numba import njit

from dmfftc.solver.exact_kernel import EXACT_CONVERGED, exact_kernel, exact_kernel_loops

__all__ = ["exact_kernel_times"]


def _runner(kernel):  # type: ignore[no-untyped-def]
    """A compiled loop calling ``kernel`` on every QP in turn, warm-started, ``x`` logged."""

    @njit
    def run(Cs, ds, los, his, ps, out):  # type: ignore[no-untyped-def]
        n, P = Cs.shape[2], Cs.shape[1]
        u = np.zeros(P)
        x = np.zeros(n)
        work = np.empty(7 * n + 4 * P)
        H = np.empty((P, P))
        last = -1
        for k in range(Cs.shape[0]):
            p = ps[k]
            if p != last:  # ExactSolver: a new warm start when p changes
                u[:] = 0.0
                last = p
            _, _, status = kernel(Cs[k, :p], ds[k, :p], los[k], his[k], u[:p], x, 50, 1e-13,
                                  work, H[:p, :p])  # fmt: skip
            if status != EXACT_CONVERGED:
                u[:] = 0.0
            out[k] = x
        return out

    return run


_RUN = {"unrolled": _runner(exact_kernel), "loops": _runner(exact_kernel_loops)}


def exact_kernel_times(
    qps: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]], repeats: int
) -> tuple[dict[str, float], bool]:
    """Median CPU time [s] of one solve of every QP, per kernel, and whether equal.

    Args:
        qps: ``(C, d, lower, upper)`` per control step (``benchmarks/run.py``'s ``rebuild_qps``).
        repeats: Alternating rounds.

    Returns:
        ``({"unrolled": s, "loops": s}, same)``: ``same`` says whether every logged ``x`` of
        the two kernels is equal (``==``).
    """
    Cs, ds, los, his, ps = stack_qps(qps)
    K, _, n = Cs.shape
    outs = {name: np.zeros((K, n)) for name in _RUN}
    for name, run in _RUN.items():
        run(Cs, ds, los, his, ps, outs[name])  # compile, warm
    times: dict[str, list[float]] = {name: [] for name in _RUN}
    for _ in range(repeats):
        for name, run in _RUN.items():
            start = time.thread_time()
            run(Cs, ds, los, his, ps, outs[name])
            times[name].append(time.thread_time() - start)
    same = bool(np.array_equal(outs["unrolled"], outs["loops"]))
    return {name: statistics.median(v) for name, v in times.items()}, same


def main() -> None:
    """Print the two kernels' times on paper-B's 20 000 QPs (15 alternating rounds)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from run import paper_b, rebuild_qps

    from dmfftc.engine import simulate_fast

    qps = rebuild_qps(simulate_fast(paper_b("exact")))
    times, same = exact_kernel_times(qps, 15)
    for name, t in times.items():
        print(f"{name}: {1e3 * t:.2f} ms ({1e9 * t / len(qps):.0f} ns per QP)")
    print(f"unrolled / loops: {times['unrolled'] / times['loops']:.2f}×; same x: {same}")


if __name__ == "__main__":
    main()

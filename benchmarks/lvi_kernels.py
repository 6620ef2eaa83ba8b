"""The LVI kernel alone on paper-B's QPs: the unrolled kernel against the loops beside it.

``dmfftc.solver.lvi.lvi_kernel`` (what the solver and the compiled loop call) runs the unrolled
kernel of ``dmfftc.solver.lvi_unrolled`` for paper-B's shape (n = 6, p = 4);
``lvi_kernel_loops`` is the loop version it replaced. Both run here over the same warm-started
sequence of QPs, from a compiled loop, timed by the CPU time of this thread (compilation
outside), in alternating rounds.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence

import numpy as np
from bench_util import stack_qps  # beside this script
from numba import njit

from dmfftc.solver.lvi import lvi_kernel, lvi_kernel_loops

__all__ = ["lvi_kernel_times"]


def _runner(kernel):  # type: ignore[no-untyped-def]
    """A compiled loop calling ``kernel`` on every QP in turn, warm-started, ``y`` logged."""

    @njit
    def run(Cs, ds, los, his, ps, iterations, out):  # type: ignore[no-untyped-def]
        n = Cs.shape[2]
        y = np.zeros(n + Cs.shape[1])
        work = np.empty(3 * n + 2 * Cs.shape[1])
        last = -1
        for k in range(Cs.shape[0]):
            p = ps[k]
            if p != last:  # LVISolver.solve: keep x, restart u when p changes
                y[n:] = 0.0
                last = p
            kernel(Cs[k, :p], ds[k, :p], los[k], his[k], y[: n + p], iterations, 0.0, work)
            out[k, : n + p] = y[: n + p]
        return out

    return run


_RUN = {"unrolled": _runner(lvi_kernel), "loops": _runner(lvi_kernel_loops)}


def lvi_kernel_times(
    qps: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    iterations: int,
    repeats: int,
) -> tuple[dict[str, float], bool]:
    """Median CPU time [s] of ``iterations`` steps on every QP, per kernel, and whether equal.

    Args:
        qps: ``(C, d, lower, upper)`` per control step (``benchmarks/run.py``'s ``rebuild_qps``).
        iterations: Steps of Eq. (28) per QP.
        repeats: Alternating rounds.

    Returns:
        ``({"unrolled": s, "loops": s}, same)``: ``same`` says whether every logged iterate of
        the two kernels is equal (``==``).
    """
    Cs, ds, los, his, ps = stack_qps(qps)
    K, P, n = Cs.shape
    outs = {name: np.zeros((K, n + P)) for name in _RUN}
    for name, run in _RUN.items():
        run(Cs, ds, los, his, ps, iterations, outs[name])  # compile, warm
    times: dict[str, list[float]] = {name: [] for name in _RUN}
    for _ in range(repeats):
        for name, run in _RUN.items():
            start = time.thread_time()
            run(Cs, ds, los, his, ps, iterations, outs[name])
            times[name].append(time.thread_time() - start)
    same = bool(np.array_equal(outs["unrolled"], outs["loops"]))
    return {name: statistics.median(v) for name, v in times.items()}, same

"""Kernels run with their sizes as constants (unrolled by LLVM) against their loops: same bits.

:func:`dmfftc.solver.exact_kernel.exact_kernel` runs a call that converges at the warm start
or after one full Newton step, or is certified infeasible after it, with the sizes as
constants and hands every other call to
:func:`~dmfftc.solver.exact_kernel.exact_kernel_loops`. Both must give the same ``u``, ``x``,
step count, residual and status (``==``), whichever way a call goes.
"""

from __future__ import annotations

import numpy as np
import pytest

from dmfftc.solver.exact_kernel import (
    EXACT_CONVERGED,
    EXACT_INFEASIBLE,
    UNROLLED_SIZES,
    exact_kernel,
    exact_kernel_loops,
    make_exact_workspace,
)


def _sequence(n: int, p: int, seed: int, steps: int = 300):
    """A control-loop-like sequence of QPs: C and d drift, the bounds sometimes bind."""
    rng = np.random.default_rng(seed)
    C = rng.normal(size=(p, n))
    d = rng.normal(size=p)
    for k in range(steps):
        C = C + 0.02 * rng.normal(size=(p, n))
        d = d + 0.05 * rng.normal(size=p)
        if k % 50 == 25:  # a jump: the active set changes, the line search runs
            d = 3.0 * rng.normal(size=p)
        width = 0.3 + 2.0 * rng.random(n)
        lower, upper = -width, width * (0.5 + rng.random(n))
        if k % 40 == 7:  # a pinned joint (lower = upper), as a locked or clamped one
            lower[k % n] = upper[k % n] = 0.0
        if k % 50 in (30, 31, 32):  # out of reach in the box: infeasible, then a cold start
            yield np.ascontiguousarray(C), 30.0 * d, lower, upper
            continue
        yield np.ascontiguousarray(C), d.copy(), lower, upper


@pytest.mark.parametrize(("n", "p"), UNROLLED_SIZES)
def test_unrolled_calls_equal_the_loops_bit_for_bit(n: int, p: int):
    us = [np.zeros(p), np.zeros(p)]
    works = [make_exact_workspace(n, p), make_exact_workspace(n, p)]
    steps, infeasible = [], []
    for C, d, lower, upper in _sequence(n, p, seed=10 * n + p):
        outs = []
        for kernel, u, (work, H) in zip((exact_kernel, exact_kernel_loops), us, works, strict=True):
            x = np.empty(n)
            k, res, status = kernel(C, d, lower, upper, u, x, 50, 1e-13, work, H)
            outs.append((k, res, status, x, u.copy()))
            if status != EXACT_CONVERGED:
                u[:] = 0.0  # ExactSolver: no warm start from a diverging u
        (k1, r1, s1, x1, u1), (k2, r2, s2, x2, u2) = outs
        assert (k1, s1) == (k2, s2)
        assert r1 == r2 or (np.isnan(r1) and np.isnan(r2))
        np.testing.assert_array_equal(x1, x2)
        np.testing.assert_array_equal(u1, u2)
        steps.append(k1)
        if s1 == EXACT_INFEASIBLE:
            infeasible.append(k1)
    # both ways through exact_kernel were taken: the unrolled call (0 or 1 Newton step)
    # and the hand-over to the loops (line searches, several steps), for infeasible QPs too
    assert sum(k <= 1 for k in steps) > 100
    assert sum(k >= 2 for k in steps) >= 3
    assert 1 in infeasible and len(infeasible) >= 6


def test_other_sizes_run_the_loops():
    """A size without an unrolled call (n = 5) gives the loops' result."""
    rng = np.random.default_rng(3)
    n, p = 5, 3
    C, d = rng.normal(size=(p, n)), rng.normal(size=p)
    lower, upper = -np.ones(n), np.ones(n)
    got = []
    for kernel in (exact_kernel, exact_kernel_loops):
        u, x = np.zeros(p), np.empty(n)
        work, H = make_exact_workspace(n, p)
        k, res, status = kernel(C, d, lower, upper, u, x, 50, 1e-13, work, H)
        got.append((k, res, status, x.tolist(), u.tolist()))
    assert got[0] == got[1]

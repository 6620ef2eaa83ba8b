"""The unrolled LVI kernels (Eqs. (26)-(29) for fixed sizes) against the loops they replace.

:func:`~dmfftc.solver.lvi.lvi_kernel` dispatches to :mod:`dmfftc.solver.lvi_unrolled` for the
sizes of :data:`~dmfftc.solver.lvi_codegen.SIZES`; those kernels claim the same floating-point
operations in the same order as :func:`~dmfftc.solver.lvi.lvi_kernel_loops`, so the same
iterates. Tolerance: none (``==`` entry by entry, which also holds for ``0.0 == -0.0``). The
iteration amplifies a rounding difference about 2× per step on paper-B's problems, so a kernel
that only reassociated a sum would fail these comparisons by far.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dmfftc.solver import lvi_unrolled
from dmfftc.solver.lvi import LVISolver, lvi_kernel, lvi_kernel_loops, make_lvi_workspace
from dmfftc.solver.lvi_codegen import SIZES, kernel_name, module_source


def random_problem(
    rng: np.random.Generator, n: int, p: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``C = [J; A]`` with unit rows for locked joints, ``d`` and a box around 0."""
    locked = rng.integers(0, p)
    J = rng.standard_normal((p - locked, n)) * rng.uniform(0.1, 1.0)
    A = np.zeros((locked, n))
    A[np.arange(locked), rng.choice(n, size=locked, replace=False)] = 1.0
    C = np.vstack([J, A])
    d = np.concatenate([rng.standard_normal(p - locked) * 0.05, np.zeros(locked)])
    lower = -rng.uniform(0.01, 0.8, n)
    upper = rng.uniform(0.01, 0.8, n)
    return C, d, lower, upper


def both(
    C: np.ndarray,
    d: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    y: np.ndarray,
    iterations: int,
    tol: float,
) -> tuple[tuple[object, ...], tuple[object, ...]]:
    """Run the dispatching kernel and the loops from the same ``y``; return both outcomes."""
    p, n = C.shape
    y1, y2 = y.copy(), y.copy()
    work = np.full(3 * n + 2 * p, np.nan)
    r1 = lvi_kernel(C, d, lower, upper, y1, iterations, tol, work)
    r2 = lvi_kernel_loops(C, d, lower, upper, y2, iterations, tol, make_lvi_workspace(n, p))
    return (*r1, y1, work), (*r2, y2)


def assert_same(a: tuple[object, ...], b: tuple[object, ...]) -> None:
    """Same step count, residual, finiteness flag and iterate (``==``, NaN equal to NaN)."""
    assert a[0] == b[0]
    assert a[1] == b[1] or (np.isnan(a[1]) and np.isnan(b[1]))
    assert a[2] == b[2]
    np.testing.assert_array_equal(a[3], b[3])


def test_module_is_the_generator_output() -> None:
    path = Path(lvi_unrolled.__file__)
    assert path.read_text(encoding="utf-8") == module_source(), (
        "run `python -m dmfftc.solver.lvi_codegen` to regenerate lvi_unrolled.py"
    )
    for n, p in SIZES:
        assert hasattr(lvi_unrolled, kernel_name(n, p))


@pytest.mark.parametrize(("n", "p"), SIZES)
def test_unrolled_equals_loops_on_random_problems(n: int, p: int) -> None:
    rng = np.random.default_rng(100 * n + p)
    for trial in range(40):
        C, d, lower, upper = random_problem(rng, n, p)
        y = np.zeros(n + p) if trial % 4 == 0 else rng.standard_normal(n + p)  # out of the box too
        iterations = int(rng.choice([1, 2, 7, 50, 300]))
        tol = 0.0 if trial % 3 else float(rng.choice([1e-3, 1e-8]))
        fast, ref = both(C, d, lower, upper, y, iterations, tol)
        assert_same(fast, ref)
        assert np.isnan(fast[4]).all()  # the unrolled kernel ran: the workspace is untouched


@pytest.mark.parametrize(("n", "p"), SIZES)
def test_unrolled_equals_loops_along_a_warm_started_sequence(n: int, p: int) -> None:
    """A drifting problem solved 300 times at 50 iterations from the previous ``y`` (a run)."""
    rng = np.random.default_rng(7 * n + p)
    C0, d0, lower, upper = random_problem(rng, n, p)
    dC, dd = rng.standard_normal(C0.shape) * 1e-3, rng.standard_normal(p) * 1e-3
    y1 = np.zeros(n + p)
    y2 = np.zeros(n + p)
    w1, w2 = make_lvi_workspace(n, p), make_lvi_workspace(n, p)
    for k in range(300):
        C, d = C0 + np.sin(0.01 * k) * dC, d0 + np.cos(0.02 * k) * dd
        r1 = lvi_kernel(C, d, lower, upper, y1, 50, 0.0, w1)
        r2 = lvi_kernel_loops(C, d, lower, upper, y2, 50, 0.0, w2)
        assert_same((*r1, y1), (*r2, y2))


def test_unrolled_edge_cases_match_loops() -> None:
    rng = np.random.default_rng(3)
    C, d, lower, upper = random_problem(rng, 6, 4)
    # an exact solution (e = 0: no step), a zero-width box (a locked joint's bounds), NaN data
    x = np.zeros(6)
    y = np.concatenate([x, np.zeros(4)])
    assert_same(*both(C, C @ x, lower, upper, y, 50, 0.0))
    lo, hi = lower.copy(), upper.copy()
    lo[2] = hi[2] = 0.0
    assert_same(*both(C, d, lo, hi, rng.standard_normal(10), 50, 0.0))
    bad = d.copy()
    bad[1] = np.nan
    fast, ref = both(C, bad, lower, upper, np.zeros(10), 50, 0.0)
    assert_same(fast, ref)
    assert np.isnan(fast[1])  # ‖e‖ is NaN: no step is taken
    y = np.zeros(10)
    y[7] = np.inf
    fast, ref = both(C, d, lower, upper, y, 50, 0.0)
    assert_same(fast, ref)
    assert fast[2] is False  # a non-finite multiplier is reported
    # a C view with strides (as benchmarks/lvi_kernels.py slices a stack of QPs); a
    # Fortran-ordered C never reaches the kernels (LVISolver makes it C-contiguous), and
    # each layout compiles every kernel again (about 10 s)
    big = np.zeros((6, 8))
    big[:4, :6] = C
    assert_same(*both(big[:4, :6], d, lower, upper, np.zeros(10), 20, 0.0))
    # a y longer than n + p: both kernels read and write only its first n + p entries
    long = np.concatenate([rng.standard_normal(10), [7.0, -3.0]])
    fast, ref = both(C, d, lower, upper, long, 20, 0.0)
    assert_same(fast, ref)
    np.testing.assert_array_equal(fast[3][10:], [7.0, -3.0])


def test_sizes_without_an_unrolled_kernel_run_the_loops() -> None:
    rng = np.random.default_rng(5)
    for n, p in ((5, 3), (6, 2), (7, 6), (3, 1)):
        assert (n, p) not in SIZES
        C, d, lower, upper = random_problem(rng, n, p)
        fast, ref = both(C, d, lower, upper, np.zeros(n + p), 30, 0.0)
        assert_same(fast, ref)
        assert not np.isnan(fast[4]).all()  # the loops used the workspace


def test_lvi_solver_uses_the_same_iterates() -> None:
    """The readable wrapper's warm-started calls equal the loops run by hand."""
    rng = np.random.default_rng(11)
    C, d, lower, upper = random_problem(rng, 6, 4)
    solver = LVISolver(iterations=50)
    y = np.zeros(10)
    work = make_lvi_workspace(6, 4)
    for k in range(20):
        dk = d * (1.0 + 0.01 * k)
        x = solver.solve(C, dk, lower, upper)
        lvi_kernel_loops(C, dk, lower, upper, y, 50, 0.0, work)
        np.testing.assert_array_equal(x, y[:6])
        np.testing.assert_array_equal(solver.multipliers, y[6:])

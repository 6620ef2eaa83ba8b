"""Tests of the QP2 solvers (Eqs. (18)-(30)) and their registry."""

from __future__ import annotations

import re
import sys

import numpy as np
import pytest

from dmfftc.errors import (
    BackendNotInstalledError,
    ConfigError,
    InfeasibleError,
    UnknownNameError,
)
from dmfftc.solver import (
    SOLVERS,
    ExactSolver,
    LVISolver,
    Solver,
    available_solvers,
    kkt_residual,
    make_solver,
    solver_options,
)
from dmfftc.solver.exact import cholesky_solve
from dmfftc.solver.lvi import lvi_kernel, make_lvi_workspace
from dmfftc.solver.qpsolvers_backend import backend_available

N = 6

# ---------------------------------------------------------------------------------------------
# Problem generators and independent checks
# ---------------------------------------------------------------------------------------------


def make_problem(
    seed: int, p: int, locked: int = 0, n: int = N, margin: tuple[float, float] = (0.02, 0.3)
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A feasible QP2 instance whose bounds are active at the solution.

    ``C = [J; A]`` with ``p − locked`` random task rows and ``locked`` unit rows; ``d = C x_f``
    with ``x_f`` strictly inside a box that is tight around ``x_f`` (so the unconstrained
    minimum-norm solution violates it).
    """
    rng = np.random.default_rng(seed)
    m = p - locked
    for _ in range(1000):
        J = rng.standard_normal((m, n))
        joints = rng.choice(n, size=locked, replace=False)
        A = np.zeros((locked, n))
        A[np.arange(locked), joints] = 1.0
        C = np.vstack([J, A])
        x_f = rng.uniform(-0.5, 0.5, n)
        x_f[joints] = 0.0
        d = C @ x_f
        lower = x_f - rng.uniform(*margin, n)
        upper = x_f + rng.uniform(*margin, n)
        x_mn = min_norm(C, d)
        if np.any((x_mn < lower - 1e-6) | (x_mn > upper + 1e-6)):
            return C, d, lower, upper
    raise AssertionError("no problem with active bounds drawn")  # pragma: no cover


def min_norm(C: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The unconstrained minimum-norm solution of ``C x = d``."""
    return np.linalg.lstsq(C, d, rcond=None)[0]


def kkt_violation(
    C: np.ndarray,
    d: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    active_tol: float = 1e-12,
) -> dict[str, float]:
    """Violations of the KKT conditions of QP2 with multipliers ``u``, ``μ_u``, ``μ_l``.

    Stationarity ``x − Cᵀu + μ_u − μ_l = 0`` with ``μ_u, μ_l ≥ 0`` nonzero only on active
    bounds (complementarity), primal feasibility ``Cx = d`` and ``lower ≤ x ≤ upper``.
    """
    r = C.T @ u - x  # = μ_u − μ_l
    at_upper = x >= upper - active_tol
    at_lower = x <= lower + active_tol
    mu_u = np.where(at_upper, np.maximum(r, 0.0), 0.0)
    mu_l = np.where(at_lower, np.maximum(-r, 0.0), 0.0)
    return {
        "stationarity": float(np.max(np.abs(x - C.T @ u + mu_u - mu_l))),
        "complementarity": float(max(np.max(mu_u * (upper - x)), np.max(mu_l * (x - lower)), 0.0)),
        "equality": float(np.max(np.abs(C @ x - d), initial=0.0)),
        "bounds": float(max(np.max(lower - x), np.max(x - upper), 0.0)),
    }


def reference_solution(
    C: np.ndarray, d: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """QP2 by an independent solver: qpsolvers + quadprog, else scipy's SLSQP."""
    n = C.shape[1]
    try:
        import qpsolvers

        if "quadprog" in qpsolvers.available_solvers:
            x = qpsolvers.solve_qp(
                np.eye(n), np.zeros(n), A=C, b=d, lb=lower, ub=upper, solver="quadprog"
            )
            assert x is not None
            return np.asarray(x)
    except ImportError:
        pass
    optimize = pytest.importorskip("scipy.optimize")
    res = optimize.minimize(
        lambda x: 0.5 * x @ x,
        np.clip(np.zeros(n), lower, upper),
        jac=lambda x: x,
        method="SLSQP",
        bounds=list(zip(lower, upper, strict=True)),
        constraints=[{"type": "eq", "fun": lambda x: C @ x - d, "jac": lambda x: C}],
        options={"ftol": 1e-15, "maxiter": 1000},
    )
    assert res.success, res.message
    return np.asarray(res.x)


def lvi_step_reference(
    C: np.ndarray, d: np.ndarray, lower: np.ndarray, upper: np.ndarray, y: np.ndarray
) -> np.ndarray:
    """One step of Eqs. (26)-(29) with ``Q`` formed explicitly (the paper's notation)."""
    p, n = C.shape
    Q = np.block([[np.eye(n), -C.T], [C, np.zeros((p, p))]])
    z = np.concatenate([np.zeros(n), -d])
    y_lo = np.concatenate([lower, np.full(p, -np.inf)])
    y_hi = np.concatenate([upper, np.full(p, np.inf)])

    def P(v: np.ndarray) -> np.ndarray:
        return np.clip(v, y_lo, y_hi)

    e = y - P(y - (Q @ y + z))  # (26)
    g = Q.T @ e + (Q @ y + z)  # (27)
    rho = (e @ e) / np.sum(((Q.T + np.eye(n + p)) @ e) ** 2)  # (29)
    return P(y - rho * g)  # (28)


PROBLEMS = [(seed, p, locked) for p in range(1, 6) for locked in range(0, p) for seed in range(4)]


# ---------------------------------------------------------------------------------------------
# kkt_residual
# ---------------------------------------------------------------------------------------------


def test_kkt_residual_matches_definition_with_explicit_q() -> None:
    C, d, lower, upper = make_problem(0, 4, locked=1)
    rng = np.random.default_rng(1)
    p, n = C.shape
    for _ in range(5):
        x = rng.uniform(-1, 1, n)
        u = rng.standard_normal(p)
        y = np.concatenate([x, u])
        Q = np.block([[np.eye(n), -C.T], [C, np.zeros((p, p))]])
        z = np.concatenate([np.zeros(n), -d])
        proj = np.clip(
            y - (Q @ y + z),
            np.concatenate([lower, np.full(p, -np.inf)]),
            np.concatenate([upper, np.full(p, np.inf)]),
        )
        expected = np.linalg.norm(y - proj)
        assert kkt_residual(C, d, lower, upper, x, u) == pytest.approx(expected, rel=1e-12)


def test_kkt_residual_rejects_bad_shapes() -> None:
    C, d, lower, upper = make_problem(0, 3)
    with pytest.raises(ValueError, match="shape"):
        kkt_residual(C, d, lower, upper, np.zeros(N + 1), np.zeros(3))


# ---------------------------------------------------------------------------------------------
# ExactSolver
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "p", "locked"), PROBLEMS)
def test_exact_satisfies_kkt_and_matches_reference(seed: int, p: int, locked: int) -> None:
    C, d, lower, upper = make_problem(seed, p, locked)
    solver = ExactSolver()
    x = solver.solve(C, d, lower, upper)
    u = solver.multipliers
    assert solver.converged
    assert np.all(np.isfinite(x))
    for name, value in kkt_violation(C, d, lower, upper, x, u).items():
        assert value <= 1e-10, name
    assert solver.residual <= 1e-12
    assert solver.residual == pytest.approx(kkt_residual(C, d, lower, upper, x, u), abs=1e-15)
    np.testing.assert_allclose(x, reference_solution(C, d, lower, upper), rtol=0, atol=1e-7)


def test_generated_problems_have_active_bounds() -> None:
    """The problems above exercise the bounds: the minimum-norm solution violates them."""
    n_active = 0
    for seed, p, locked in PROBLEMS:
        C, d, lower, upper = make_problem(seed, p, locked)
        x_mn = min_norm(C, d)
        assert np.any((x_mn < lower - 1e-6) | (x_mn > upper + 1e-6))
        x = ExactSolver().solve(C, d, lower, upper)
        n_active += int(np.sum((x <= lower) | (x >= upper)))
    assert n_active >= len(PROBLEMS)


def test_exact_returns_clipped_x_and_pinned_values_exactly() -> None:
    C, d, lower, upper = make_problem(3, 3, locked=1)
    x_f = min_norm(C, d)
    lower[4] = upper[4] = float(np.clip(x_f[4], lower[4], upper[4]))
    # keep feasibility: recompute d from a point of the new box
    x_in = np.clip(x_f, lower, upper)
    d = C @ x_in
    solver = ExactSolver()
    x = solver.solve(C, d, lower, upper)
    assert solver.converged
    assert x[4] == lower[4]  # exactly
    x_u = np.clip(C.T @ solver.multipliers, lower, upper)
    np.testing.assert_allclose(x, x_u, rtol=0, atol=1e-15)  # up to the summation order
    assert np.all(x >= lower) and np.all(x <= upper)


def test_exact_warm_start_needs_no_or_few_newton_steps() -> None:
    C, d, lower, upper = make_problem(5, 4, locked=1)
    solver = ExactSolver()
    solver.solve(C, d, lower, upper)
    assert 1 <= solver.iterations <= 10
    solver.solve(C, d, lower, upper)
    assert solver.converged
    assert solver.iterations == 0
    rng = np.random.default_rng(0)
    for _ in range(20):  # slowly varying problems, as in a control loop
        C[:3] += 1e-3 * rng.standard_normal((3, N))
        x = solver.solve(C, d, lower, upper)
        assert solver.converged
        assert solver.iterations <= 3
        assert np.max(np.abs(C @ x - d)) <= 1e-12
    solver.reset()
    solver.solve(C, d, lower, upper)
    assert solver.iterations >= 1


def test_exact_handles_change_of_constraint_count() -> None:
    C, d, lower, upper = make_problem(7, 4, locked=1)
    solver = ExactSolver()
    solver.solve(C[:3], d[:3], lower, upper)
    assert solver.converged
    x = solver.solve(C, d, lower, upper)
    assert solver.converged
    assert solver.multipliers.shape == (4,)
    np.testing.assert_allclose(x, reference_solution(C, d, lower, upper), rtol=0, atol=1e-7)


def test_exact_degenerate_singular_newton_matrix() -> None:
    """Locked joint that is also pinned and a duplicated row: C_F C_Fᵀ is singular."""
    C, d, lower, upper = make_problem(11, 4, locked=1)
    locked = int(np.argmax(C[3]))
    lower[locked] = upper[locked] = 0.0
    C = np.vstack([C, 2.0 * C[0]])  # rank-deficient, d consistent
    d = np.concatenate([d, [2.0 * d[0]]])
    solver = ExactSolver()
    x = solver.solve(C, d, lower, upper)
    assert solver.converged
    assert x[locked] == 0.0
    for name, value in kkt_violation(C, d, lower, upper, x, solver.multipliers).items():
        assert value <= 1e-10, name
    np.testing.assert_allclose(x, reference_solution(C[:4], d[:4], lower, upper), rtol=0, atol=1e-7)


def test_exact_without_equality_constraints() -> None:
    lower = np.array([-1.0, 0.5, -2.0])
    upper = np.array([1.0, 1.0, -0.5])
    solver = ExactSolver()
    x = solver.solve(np.zeros((0, 3)), np.zeros(0), lower, upper)
    assert solver.converged
    np.testing.assert_array_equal(x, [0.0, 0.5, -0.5])


@pytest.mark.parametrize(
    "case",
    ["box", "rank_deficient", "too_many_locked"],
)
def test_exact_infeasible_returns_finite_x_or_raises_when_strict(case: str) -> None:
    lower, upper = -np.ones(3), np.ones(3)
    if case == "box":  # C x = d unreachable inside the box
        C, d = np.array([[1.0, 1.0, 1.0]]), np.array([10.0])
    elif case == "rank_deficient":  # d outside the range of C
        C, d = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), np.array([0.1, 0.2])
    else:  # a task row needing the locked joints only
        C = np.array([[1.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        d = np.array([0.5, 0.0, 0.0])
    solver = ExactSolver()
    x = solver.solve(C, d, lower, upper)
    assert not solver.converged
    assert np.all(np.isfinite(x))
    assert np.all(x >= lower) and np.all(x <= upper)
    assert np.isfinite(solver.residual) and solver.residual > 1e-3
    assert solver.iterations <= 50
    with pytest.raises(InfeasibleError, match="no solution"):
        ExactSolver(strict=True).solve(C, d, lower, upper)
    # a feasible problem afterwards is solved (the diverged warm start is dropped)
    d_ok = C @ np.array([0.0, 0.0, 0.3])
    x = solver.solve(C, d_ok, lower, upper)
    assert solver.converged
    assert np.max(np.abs(C @ x - d_ok)) <= 1e-12


def test_exact_random_feasible_and_infeasible_problems() -> None:
    """Never fails on a feasible problem; never claims convergence on an infeasible one."""
    rng = np.random.default_rng(2024)
    for _ in range(300):
        n = int(rng.integers(2, 9))
        p = int(rng.integers(1, n + 1))
        C = rng.standard_normal((p, n))
        half = rng.uniform(0.1, 1.0, n)
        x_f = rng.uniform(-half, half) if rng.random() < 0.7 else rng.uniform(-3 * half, 3 * half)
        d = C @ x_f
        solver = ExactSolver()
        x = solver.solve(C, d, -half, half)
        assert np.all(np.isfinite(x))
        feasible = bool(np.all(np.abs(x_f) <= half))
        if feasible:
            assert solver.converged
        if solver.converged:
            assert np.max(np.abs(C @ x - d)) <= 1e-11 * max(1.0, np.max(np.abs(d)))


def test_exact_rejects_malformed_problems() -> None:
    C, d, lower, upper = make_problem(0, 3)
    solver = ExactSolver()
    with pytest.raises(ValueError, match="shapes"):
        solver.solve(C, d[:2], lower, upper)
    with pytest.raises(ValueError, match="finite"):
        solver.solve(C, np.array([np.nan, 0.0, 0.0]), lower, upper)
    with pytest.raises(ValueError, match="lower"):
        solver.solve(C, d, upper, lower)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"tol": -1.0}, "solver.tol"),
        ({"tol": float("nan")}, "solver.tol"),
        ({"max_iterations": 0}, "solver.max_iterations"),
        ({"max_iterations": 2.5}, "solver.max_iterations"),
    ],
)
def test_exact_config_errors(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(field)):
        ExactSolver(**kwargs)  # type: ignore[arg-type]


def test_cholesky_solve() -> None:
    rng = np.random.default_rng(3)
    M = rng.standard_normal((4, 4))
    A = M @ M.T + 0.1 * np.eye(4)
    b = rng.standard_normal(4)
    x, ok = cholesky_solve(A, b, 0.0)
    assert ok
    np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-12)
    _, ok = cholesky_solve(-A, b, 0.0)
    assert not ok


# ---------------------------------------------------------------------------------------------
# LVISolver
# ---------------------------------------------------------------------------------------------


def test_lvi_one_step_is_eqs_26_to_29() -> None:
    C, d, lower, upper = make_problem(1, 4, locked=1)
    solver = LVISolver(iterations=1)
    y = np.concatenate([np.clip(np.zeros(N), lower, upper), np.zeros(4)])  # y⁰ = P_Ω(0)
    for _ in range(25):
        x = solver.solve(C, d, lower, upper)
        y = lvi_step_reference(C, d, lower, upper, y)
        np.testing.assert_allclose(x, y[:N], rtol=0, atol=1e-13)
        np.testing.assert_allclose(solver.multipliers, y[N:], rtol=0, atol=1e-12)
        assert solver.iterations == 1


@pytest.mark.parametrize(("seed", "p", "locked"), [(s, p, 1) for s in range(3) for p in (2, 4)])
def test_lvi_converges_to_exact(seed: int, p: int, locked: int) -> None:
    C, d, lower, upper = make_problem(seed, p, locked, margin=(0.1, 0.3))
    exact = ExactSolver()
    x_star = exact.solve(C, d, lower, upper)
    lvi = LVISolver(iterations=20_000, tol=1e-12)
    x = lvi.solve(C, d, lower, upper)
    assert lvi.converged
    assert lvi.residual <= 1e-12
    assert lvi.iterations < 20_000
    np.testing.assert_allclose(x, x_star, rtol=0, atol=1e-6)
    assert lvi.residual == pytest.approx(
        kkt_residual(C, d, lower, upper, x, lvi.multipliers), rel=1e-6, abs=1e-15
    )


def test_lvi_distance_to_solution_is_nonincreasing() -> None:
    """Eq. (30): ‖y^{k+1} − y*‖ ≤ ‖y^k − y*‖."""
    C, d, lower, upper = make_problem(2, 4, locked=1)
    exact = ExactSolver()
    y_star = np.concatenate([exact.solve(C, d, lower, upper), exact.multipliers])
    solver = LVISolver(iterations=1)
    dist = [float(np.linalg.norm(y_star))]  # y⁰ = 0
    for _ in range(2000):
        x = solver.solve(C, d, lower, upper)
        dist.append(float(np.linalg.norm(np.concatenate([x, solver.multipliers]) - y_star)))
    steps = np.diff(dist)
    assert np.all(steps <= 1e-12 * dist[0])
    assert dist[-1] < 0.5 * dist[0]


def test_lvi_warm_start_continues_from_previous_state() -> None:
    C, d, lower, upper = make_problem(4, 3, locked=1)
    warm = LVISolver(iterations=50)
    x1 = warm.solve(C, d, lower, upper)
    r1 = warm.residual
    # the residual reported is that of the returned pair, the state kept for the next call
    assert kkt_residual(C, d, lower, upper, x1, warm.multipliers) == pytest.approx(r1, rel=1e-12)
    x2 = warm.solve(C, d, lower, upper)
    once = LVISolver(iterations=100)
    x100 = once.solve(C, d, lower, upper)
    np.testing.assert_array_equal(x2, x100)  # 50 + 50 steps == 100 steps
    assert warm.residual == once.residual
    assert warm.residual < r1
    cold = LVISolver(iterations=50, warm_start=False)
    cold.solve(C, d, lower, upper)
    cold.solve(C, d, lower, upper)
    assert cold.residual == pytest.approx(r1, rel=0, abs=0)
    warm.reset()
    warm.solve(C, d, lower, upper)
    assert warm.residual == r1


def test_lvi_change_of_constraint_count_keeps_x_and_resets_u() -> None:
    C, d, lower, upper = make_problem(6, 4, locked=1)
    solver = LVISolver(iterations=30)
    x_prev = solver.solve(C[:3], d[:3], lower, upper)
    assert solver.multipliers.shape == (3,)
    y = np.concatenate([x_prev, np.zeros(4)])  # the documented restart: x kept, u = 0
    lvi_kernel(C, d, lower, upper, y, 1, 0.0, make_lvi_workspace(N, 4))
    expected = y[:N]
    solver.iterations_per_call = 1
    x = solver.solve(C, d, lower, upper)
    np.testing.assert_array_equal(x, expected)
    assert solver.multipliers.shape == (4,)


def test_lvi_stops_early_on_tol_and_never_returns_nonfinite() -> None:
    C, d, lower, upper = make_problem(8, 2, margin=(0.2, 0.4))
    solver = LVISolver(iterations=100_000, tol=1e-6)
    solver.solve(C, d, lower, upper)
    assert solver.converged
    assert solver.residual <= 1e-6
    assert solver.iterations < 100_000
    # infeasible: x stays finite and inside the box
    bad = LVISolver(iterations=500)
    x = bad.solve(np.array([[1.0, 1.0, 1.0]]), np.array([1e6]), -np.ones(3), np.ones(3))
    assert np.all(np.isfinite(x))
    assert np.all(np.abs(x) <= 1.0)
    assert not bad.converged


def test_lvi_returns_x_inside_moved_bounds_even_without_a_step() -> None:
    C, d, lower, upper = make_problem(9, 3, locked=1, margin=(0.2, 0.4))
    solver = LVISolver(iterations=5000, tol=1e-3)
    x = solver.solve(C, d, lower, upper)
    shift = 0.5 * (upper - lower)
    solver.iterations_per_call = 1
    x_new = solver.solve(C, d, lower + shift, upper + shift)
    assert np.all(x_new >= lower + shift) and np.all(x_new <= upper + shift)
    assert np.any(x < lower + shift)  # the warm start was outside the new box


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"iterations": 0}, "solver.iterations"),
        ({"iterations": 2.0}, "solver.iterations"),
        ({"iterations": True}, "solver.iterations"),
        ({"tol": -1e-3}, "solver.tol"),
        ({"tol": float("inf")}, "solver.tol"),
    ],
)
def test_lvi_config_errors(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(field)):
        LVISolver(**kwargs)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# Registry
# ---------------------------------------------------------------------------------------------


def test_registry_names_and_factories() -> None:
    names = available_solvers()
    assert names == sorted(names)
    assert {"exact", "lvi"} <= set(names)
    assert {"exact", "lvi", "qpsolvers:daqp", "qpsolvers:quadprog"} <= set(SOLVERS)
    lvi = make_solver("lvi", iterations=7, tol=1e-9)
    assert isinstance(lvi, LVISolver) and isinstance(lvi, Solver)
    assert lvi.name == "lvi"
    assert lvi.iterations_per_call == 7 and lvi.tol == 1e-9
    exact = make_solver("exact", strict=True)
    assert isinstance(exact, ExactSolver) and exact.strict and exact.name == "exact"
    assert solver_options("lvi") == ["iterations", "tol", "warm_start"]
    assert solver_options("exact") == ["tol", "max_iterations", "strict"]


def test_registry_unknown_name() -> None:
    with pytest.raises(UnknownNameError) as info:
        make_solver("foo")
    message = str(info.value)
    assert message.startswith("solver 'foo' is unknown; valid: exact, lvi")
    assert isinstance(info.value, KeyError) and isinstance(info.value, ConfigError)


def test_registry_unknown_option() -> None:
    with pytest.raises(ConfigError, match=r"'iters'.*allowed: iterations, tol, warm_start"):
        make_solver("lvi", iters=5)
    with pytest.raises(ConfigError, match=r"solver\.iterations"):
        make_solver("lvi", iterations=0)


def test_qpsolvers_backend_missing_package(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "qpsolvers", None)  # import qpsolvers → ImportError
    assert "qpsolvers:daqp" not in available_solvers()
    with pytest.raises(BackendNotInstalledError, match=r"pip install 'dmfftc\[qp\]'"):
        make_solver("qpsolvers:daqp")


@pytest.mark.parametrize("backend", ["osqp", "proxqp"])
def test_qpsolvers_backend_not_installed(backend: str, monkeypatch: pytest.MonkeyPatch) -> None:
    qpsolvers = pytest.importorskip("qpsolvers")
    # the test extra installs every backend: hide this one as if it were missing
    others = [b for b in qpsolvers.available_solvers if b != backend]
    monkeypatch.setattr(qpsolvers, "available_solvers", others)
    assert not backend_available(backend)
    with pytest.raises(BackendNotInstalledError, match=r"pip install 'dmfftc\[qp\]'"):
        make_solver(f"qpsolvers:{backend}")


@pytest.mark.parametrize("backend", ["daqp", "quadprog", "proxqp", "osqp"])
def test_qpsolvers_backends_agree_with_exact(backend: str) -> None:
    if not backend_available(backend):
        pytest.skip(f"qpsolvers backend {backend} not installed")
    solver = make_solver(f"qpsolvers:{backend}")
    assert solver.name == f"qpsolvers:{backend}"
    for seed, p, locked in PROBLEMS[::3]:
        C, d, lower, upper = make_problem(seed, p, locked)
        x_exact = ExactSolver().solve(C, d, lower, upper)
        x = solver.solve(C, d, lower, upper)
        assert solver.converged
        np.testing.assert_allclose(x, x_exact, rtol=0, atol=1e-8)
        assert solver.residual <= 1e-7
    infeasible = make_solver(f"qpsolvers:{backend}", strict=False)
    x = infeasible.solve(np.array([[1.0, 1.0, 1.0]]), np.array([10.0]), -np.ones(3), np.ones(3))
    assert np.all(np.isfinite(x))
    assert not infeasible.converged

"""QP2 objectives (issue 14): registry, the θ̇ = p + S y substitution against a second solver."""

import numpy as np
import pytest
from qpsolvers import solve_qp

from dmfftc import ConfigError
from dmfftc.objective import make_objective, objective_names, solve_with_objective
from dmfftc.objective.builtin import MidRange
from dmfftc.robot import jaco2
from dmfftc.scenario import load_scenario
from dmfftc.scenario.parts import ControllerConfig
from dmfftc.simulation import simulate
from dmfftc.solver.exact import ExactSolver


def test_unknown_objective_is_a_config_error_listing_the_valid_ones():
    with pytest.raises(ConfigError, match="valid: min-norm, excite, limit-aware, mid-range"):
        make_objective("nope", lower=np.zeros(2), upper=np.ones(2), velocity_limit=np.ones(2), dt=1)
    with pytest.raises(ConfigError, match="controller.objective: 'x' is unknown"):
        ControllerConfig(objective="x")
    assert objective_names()[0] == "min-norm"
    with pytest.raises(ConfigError, match="'reference' follows a given joint trajectory"):
        simulate(load_scenario("paper-B").with_overrides(duration=0.01, objective="reference"))
    assert make_objective("min-norm") is None  # the paper's QP, untouched


class _Fixed:
    """An objective with given p and S."""

    def __init__(self, p, s):
        self.p, self.s, self.k = p, s, 0

    def preference(self, theta, lo, hi):
        return self.p, self.s

    def solved(self, command):
        self.command = command


class _Ctrl:
    def __init__(self, C, d, lo, hi, locked_idx, objective):
        self._C, self._d, self._lo, self._hi = C, d, lo, hi
        self._locked_idx = locked_idx
        self.objective = objective
        self.solver = ExactSolver()


@pytest.mark.parametrize("seed", range(8))
def test_substitution_solves_the_weighted_qp_like_a_second_solver(seed):
    """min ½‖S⁻¹(θ̇ − p)‖² s.t. Cθ̇ = d, bounds: ours against quadprog's direct solution."""
    rng = np.random.default_rng(seed)
    n, m = 6, 3
    C = np.vstack([rng.normal(size=(m, n)), np.eye(n)[[2]]])  # one locked joint (row of A)
    lo, hi = -rng.uniform(0.3, 1.0, n), rng.uniform(0.3, 1.0, n)
    x_feas = rng.uniform(0.5 * lo, 0.5 * hi)
    x_feas[2] = 0.0
    d = C @ x_feas
    p = rng.normal(scale=0.5, size=n)
    s = rng.uniform(0.3, 2.0, n)
    ctrl = _Ctrl(C, d, lo, hi, np.array([2]), _Fixed(p.copy(), s))
    x = solve_with_objective(ctrl, np.zeros(n))
    pc = np.clip(p, lo, hi)
    pc[2] = 0.0  # the clipped, lock-respecting preference the objective uses
    W = np.diag(1.0 / s**2)
    ref = solve_qp(W, -W @ pc, A=C, b=d, lb=lo, ub=hi, solver="quadprog")
    assert ref is not None
    np.testing.assert_allclose(x, ref, atol=1e-7)
    np.testing.assert_allclose(C @ x, d, atol=1e-9)
    assert np.all(x >= lo - 1e-9) and np.all(x <= hi + 1e-9)


def test_mid_range_preference_is_the_scaled_negative_gradient():
    """p_i = −κ v_i ∂H/∂θ_i · h_i with H = ½ Σ ((θ−mid)/h)² (finite differences, 1e-6)."""
    r = jaco2()
    lo, hi, v = np.array(r.lower), np.array(r.upper), np.array(r.velocity_limit)
    obj = MidRange(lo, hi, v, 1e-3)
    fin = np.isfinite(lo)
    mid, half = (lo[fin] + hi[fin]) / 2, (hi[fin] - lo[fin]) / 2
    assert fin.sum() == 2  # joints 2 and 3

    def H(q):
        return 0.5 * np.sum(((q[fin] - mid) / half) ** 2)

    q = np.array([0.3, 1.0, 3.5, -1.0, 0.5, 2.0])
    p, s = obj.preference(q, -np.ones(6), np.ones(6))
    assert s is None or np.all(s == 1.0)  # S = I (the compiled built-ins give ones)
    g = np.array([(H(q + 1e-6 * e) - H(q - 1e-6 * e)) / 2e-6 for e in np.eye(6)])
    h = np.where(fin, (np.where(fin, hi, 0) - np.where(fin, lo, 0)) / 2, 0.0)
    np.testing.assert_allclose(p, -obj.gain * v * h * g, atol=1e-6)  # 0 on unlimited joints
    assert np.all(p[~fin] == 0.0)


@pytest.mark.parametrize("name", ["mid-range", "speed-margin", "limit-aware", "smooth", "excite"])
def test_objectives_keep_the_safety_invariants_and_track(name):
    cfg = load_scenario("paper-B").with_overrides(duration=2.0, objective=name)
    res = simulate(cfg)
    v = np.array(cfg.robot.velocity_limit)
    assert np.all(np.isfinite(res.command))
    assert np.all(np.abs(res.command) <= v + 1e-12)
    assert np.all(res.command[:, 2] == 0.0)  # θ3 locked: exactly 0
    assert res.rmse_mm < 0.01


def test_smooth_prefers_a_fraction_of_the_last_command():
    from dmfftc.objective.builtin import Smooth

    obj = Smooth(-np.ones(3), np.ones(3), np.ones(3), 1e-3)
    p, s = obj.preference(np.zeros(3), -np.ones(3), np.ones(3))
    np.testing.assert_array_equal(p, 0.0)  # no command yet
    obj.solved(np.array([0.2, -0.4, 0.0]))
    p, s = obj.preference(np.zeros(3), -np.ones(3), np.ones(3))
    np.testing.assert_allclose(p, obj.memory * np.array([0.2, -0.4, 0.0]), rtol=1e-15)
    assert s is None or np.all(s == 1.0)  # S = I (the compiled built-ins give ones)


def test_an_objective_on_the_pseudoinverse_is_refused():
    cfg = load_scenario("paper-B").with_overrides(
        controller="pseudoinverse", objective="mid-range", duration=0.01
    )
    with pytest.raises(ConfigError, match="needs a QP controller"):
        simulate(cfg)


def test_excite_prefers_a_small_sinusoid_per_joint_and_passes_it_in_the_null_space():
    from dmfftc.objective.builtin import Excite

    v = np.array([0.5, 1.0, np.inf])
    obj = Excite(-np.ones(3), np.ones(3), v, 1e-3)
    obj.k = 250  # t = 0.25 s
    p, s = obj.preference(np.zeros(3), -np.ones(3), np.ones(3))
    f = np.array(Excite.frequencies[:3])
    want = Excite.amplitude * np.array([0.5, 1.0, 1.0]) * np.sin(2 * np.pi * f * 0.25)
    np.testing.assert_allclose(p, want, rtol=1e-12)  # an unlimited joint: amplitude of 1 rad/s
    assert s is None or np.all(s == 1.0)  # S = I (the compiled built-ins give ones)
    # with a task row C θ̇ = 0 the QP keeps p's null-space part: θ̇ = (I − C⁺C) p
    C, d = np.array([[1.0, 1.0, 0.0]]), np.zeros(1)
    ctrl = _Ctrl(C, d, -10 * np.ones(3), 10 * np.ones(3), np.array([], dtype=int), obj)
    x = solve_with_objective(ctrl, np.zeros(3))
    P = np.eye(3) - np.linalg.pinv(C) @ C
    np.testing.assert_allclose(x, P @ want, atol=1e-9)


def _limits(rng, n):
    """Joint limits with some joints unlimited and speed limits with some infinite."""
    lower = np.where(rng.uniform(size=n) < 0.3, -np.inf, -rng.uniform(1.0, 3.0, n))
    upper = np.where(np.isfinite(lower), rng.uniform(1.0, 3.0, n), np.inf)
    vmax = np.where(rng.uniform(size=n) < 0.2, np.inf, rng.uniform(0.5, 1.5, n))
    return lower, upper, vmax


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_preferences_equal_the_numpy_formulas(seed):
    """Each built-in's (p, S) from its kernel against the formula of its docstring in numpy
    (the implementation before the kernels): equal bit for bit (excite: to 1e-15, libm's
    sine against numpy's)."""
    from dmfftc.objective.builtin import Excite, LimitAware, Smooth, SpeedMargin

    rng = np.random.default_rng(seed)
    n = 7
    lower, upper, vmax = _limits(rng, n)
    theta = np.clip(rng.uniform(-2.5, 2.5, n), lower + 0.1, upper - 0.1)
    v = np.where(np.isfinite(vmax), vmax, 1.0)
    fin = np.isfinite(lower) & np.isfinite(upper)
    theta[np.flatnonzero(fin)[0]] = lower[fin][0] + 0.01  # limit-aware's floor of 0.05 binds
    mid = np.where(fin, 0.5 * (np.where(fin, lower, 0) + np.where(fin, upper, 0)), 0.0)
    half = np.where(fin, 0.5 * (np.where(fin, upper, 0) - np.where(fin, lower, 0)), np.inf)
    drift = -MidRange.gain * v * (theta - mid) / half
    args = (lower, upper, vmax, 1e-3)
    p, s = MidRange(*args).preference(theta, lower, upper)
    assert np.array_equal(p, drift) and np.all(s == 1.0)
    p, s = SpeedMargin(*args).preference(theta, lower, upper)
    assert np.all(p == 0.0) and np.array_equal(s, v)
    p, s = LimitAware(*args).preference(theta, lower, upper)
    dist = np.minimum(theta - lower, upper - theta)
    assert np.array_equal(p, drift)
    assert np.array_equal(s, v * np.clip(dist / LimitAware.margin, 0.05, 1.0))
    smooth = Smooth(*args)
    smooth.solved(rng.normal(size=n))
    p, _ = smooth.preference(theta, lower, upper)
    assert np.array_equal(p, Smooth.memory * smooth.last)
    excite = Excite(*args)
    excite.k = int(rng.integers(0, 100_000))
    p, _ = excite.preference(theta, lower, upper)
    f = np.array([Excite.frequencies[i % len(Excite.frequencies)] for i in range(n)])
    want = Excite.amplitude * v * np.sin(2 * np.pi * f * excite.k * 1e-3)
    np.testing.assert_allclose(p, want, rtol=1e-15, atol=1e-17)


@pytest.mark.parametrize("seed", range(4))
def test_the_substitution_kernel_equals_its_numpy_formulas(seed):
    """``objective_problem``: p clipped and zero on locks, C S, d − C p (to 1e-15 of the
    sum: another summation order), (ξ± − p)/S; ``objective_command``: p + S y."""
    from dmfftc.objective.kernels import objective_command, objective_problem

    rng = np.random.default_rng(seed)
    n, q = 6, 4
    C, d = rng.normal(size=(q, n)), rng.normal(size=q)
    lo, hi = -rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)
    p, s = rng.normal(size=n), rng.uniform(0.3, 2.0, n)
    locked = rng.uniform(size=n) < 0.3
    want_p = np.clip(p, lo, hi)
    want_p[locked] = 0.0
    Cs, ds, los, his = np.empty_like(C), np.empty(q), np.empty(n), np.empty(n)
    objective_problem(C, d, lo, hi, p, s, locked, Cs, ds, los, his)
    assert np.array_equal(p, want_p)
    assert np.array_equal(Cs, C * s[None, :])
    np.testing.assert_allclose(ds, d - C @ want_p, rtol=0, atol=1e-15 * (1 + np.abs(C).sum()))
    assert np.array_equal(los, (lo - want_p) / s) and np.array_equal(his, (hi - want_p) / s)
    y, x = rng.normal(size=n), np.empty(n)
    objective_command(p, s, y, x)
    assert np.array_equal(x, p + s * y)


def test_the_compiled_preferences_and_the_substitution_refuse_wrong_shapes():
    """Shapes are checked before the kernels (which do not bounds-check) see them."""
    lower, upper, vmax = -np.ones(3), np.ones(3), np.ones(3)
    obj = MidRange(lower, upper, vmax, 1e-3)
    with pytest.raises(ConfigError, match="must have 3 entries"):
        obj.preference(np.zeros(4), lower, upper)
    ctrl = _Ctrl(np.ones((1, 4)), np.zeros(1), -np.ones(3), np.ones(3), np.array([], int), obj)
    with pytest.raises(ConfigError, match=r"C \(1, 3\)"):
        solve_with_objective(ctrl, np.zeros(3))

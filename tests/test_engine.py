"""The fast engine (:mod:`dmfftc.engine`) against the readable loop (:func:`dmfftc.simulate`).

Timing is never asserted here: ``benchmarks/run.py`` measures it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dmfftc import ConfigError, InfeasibleError
from dmfftc.engine import prepare, simulate_fast, supports, unsupported_reason
from dmfftc.estimator import available_estimators
from dmfftc.faults import Fault
from dmfftc.result import Result
from dmfftc.scenario import SCENARIOS, ScenarioConfig, get_scenario
from dmfftc.simulation import simulate  # the readable loop (dmfftc.simulate picks the fast one)

TOL = 1e-9
SOLVERS = [("lvi", 50), ("exact", None)]
ESTIMATORS = ["ds1", "ds2", "broyden", "rls", "kalman", "fused"]


def early_faults(name: str, scale: float, duration: float) -> ScenarioConfig:
    """Scenario ``name`` with its fault times multiplied by ``scale``, run for ``duration`` [s]."""
    config = get_scenario(name)
    faults = tuple(
        dataclasses.replace(f, start=f.start * scale, end=f.end * scale) for f in config.faults
    )
    return dataclasses.replace(config, faults=faults, duration=duration)


CASES = {
    "paper-A": lambda: get_scenario("paper-A").with_overrides(duration=3.0),
    "paper-B": lambda: get_scenario("paper-B").with_overrides(duration=3.0),
    # Changes at 1 s (θ3 locked) and 2 s (θ3 free, θ4 and θ5 locked) instead of 10 s and 20 s.
    "paper-E": lambda: early_faults("paper-E", 0.1, 3.0),
    # θ3 speed-limited until 1.5 s, then locked (instead of 15 s).
    "paper-F": lambda: early_faults("paper-F", 0.1, 3.0),
}


def assert_same(fast: Result, ref: Result) -> None:
    """The two results agree to ``TOL`` (arrays) or exactly (inputs, counts)."""
    assert isinstance(fast, Result)
    for name in ("theta", "command", "r_e", "J_est", "r_d", "rd_dot", "J0"):
        a, b = getattr(fast, name), getattr(ref, name)
        assert a.shape == b.shape, name
        diff = float(np.max(np.abs(a - b)))
        assert diff <= TOL, f"{name}: max |fast - readable| = {diff:.3g}"
    np.testing.assert_allclose(fast.residual, ref.residual, rtol=0, atol=TOL, equal_nan=True)
    np.testing.assert_array_equal(fast.t, ref.t)
    np.testing.assert_array_equal(fast.locked, ref.locked)
    np.testing.assert_array_equal(fast.speed_limit, ref.speed_limit)
    assert fast.rejected_measurements == ref.rejected_measurements
    assert fast.estimator_failures == ref.estimator_failures
    np.testing.assert_array_equal(fast.theta_measured, fast.theta)  # ideal sensors
    np.testing.assert_array_equal(fast.r_measured, fast.r_e)
    assert fast.config is ref.config
    assert fast.loop_seconds > 0.0


@pytest.mark.parametrize("estimator", ESTIMATORS)
@pytest.mark.parametrize(("solver", "iterations"), SOLVERS)
@pytest.mark.parametrize("case", sorted(CASES))
def test_matches_readable_path(case: str, solver: str, iterations: int | None, estimator: str):
    config = CASES[case]().with_overrides(solver=solver, iterations=iterations, estimator=estimator)
    assert supports(config)
    assert_same(simulate_fast(config), simulate(config))


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_kalman_hessian_state_matches_readable_path(case: str):
    """The Kalman filter with its Hessian state (Eqs. (K1h), (K2h)), through locks and
    releases (the restarts of the differences)."""
    config = CASES[case]().with_overrides(estimator="kalman")
    params = {"hessian": 0.03}
    config = dataclasses.replace(
        config, estimator=dataclasses.replace(config.estimator, params=params)
    )
    assert supports(config)
    assert_same(simulate_fast(config), simulate(config))


OBJECTIVES = ["mid-range", "speed-margin", "limit-aware", "smooth", "excite"]


@pytest.mark.parametrize("objective", OBJECTIVES)
@pytest.mark.parametrize(("case", "solver"), [("paper-B", "exact"), ("paper-E", "lvi")])
def test_the_objectives_match_readable_path(objective: str, case: str, solver: str):
    """QP2 under each built-in objective (dmfftc.objective.kernels in both loops), through
    paper-E's lock and release."""
    config = CASES[case]().with_overrides(objective=objective, solver=solver, iterations=50)
    assert supports(config)
    assert_same(simulate_fast(config), simulate(config))


def test_an_objective_the_loop_does_not_mirror_runs_readable(monkeypatch):
    """A registered objective that is not a compiled built-in: refused by the fast engine
    with its reason, run by ``run`` (engine "auto") in the readable loop."""
    from dmfftc.engine import run
    from dmfftc.objective import OBJECTIVES as REGISTRY
    from dmfftc.objective import Objective

    class Still(Objective):  # p = 0, S = 1: the paper's QP
        name = "still"

        def preference(self, theta, lo, hi):
            return None, None

    monkeypatch.setitem(REGISTRY, "still", Still)
    config = CASES["paper-B"]().with_overrides(objective="still", duration=0.5)
    reason = unsupported_reason(config)
    assert reason is not None and "built-in objectives only, not 'still'" in reason
    with pytest.raises(ConfigError, match="built-in objectives only"):
        simulate_fast(config)
    result = run(config)
    ref = simulate(config.with_overrides(objective="min-norm"))
    assert np.array_equal(result.command, ref.command)  # p = 0, S = 1: the paper's QP


def test_matches_on_the_real_paper_e_transition():
    """paper-E as it is, past its first fault change at 10 s."""
    config = get_scenario("paper-E").with_overrides(duration=10.5, estimator="ds2")
    assert_same(simulate_fast(config), simulate(config))


def test_lvi_keeps_its_multipliers_when_p_is_unchanged():
    """paper-G swaps θ3 for θ4 at once (same number of rows): lvi keeps all of y."""
    config = early_faults("paper-G", 0.1, 2.0).with_overrides(solver="lvi", iterations=20)
    assert_same(simulate_fast(config), simulate(config))


@pytest.mark.parametrize(("solver", "iterations"), SOLVERS)
def test_taylor_zhang_central_babbling_effectiveness_and_tol(solver: str, iterations: int | None):
    base = get_scenario("paper-A")
    faults = (
        Fault("degrade", (2,), 0.0, 1.0, effectiveness=0.5),
        Fault("degrade", (1, 4), 0.5, 1.5, speed_limit=0.05, effectiveness=0.8),
        Fault("lock", (5,), 1.2),
    )
    config = dataclasses.replace(
        base,
        integrator="taylor-zhang",
        faults=faults,
        duration=2.0,
        estimator=dataclasses.replace(base.estimator, kind="ds1", babble_scheme="central"),
        controller=dataclasses.replace(base.controller, solver=solver, tol=1e-7),
    ).with_overrides(iterations=iterations)
    assert_same(simulate_fast(config), simulate(config))


@pytest.mark.parametrize(("solver", "iterations"), SOLVERS)
def test_infeasible_qps_and_the_exact_solver_reset(solver: str, iterations: int | None):
    """Speed limits no velocity can meet: the solvers fail (exact restarts from u = 0)."""
    faults = (
        Fault("lock", (3,)),
        Fault("degrade", (1, 2, 4, 5), 0.2, 0.6, speed_limit=1e-3),
    )
    config = dataclasses.replace(
        get_scenario("paper-A").with_overrides(duration=1.0, solver=solver, iterations=iterations),
        faults=faults,
    )
    fast, ref = simulate_fast(config), simulate(config)
    assert np.nanmax(ref.residual) > 1e-3  # the failure path was taken
    assert_same(fast, ref)


@pytest.mark.parametrize(
    ("solver", "iterations", "duration"), [("lvi", 50, 2.0), ("exact", None, 4.0)]
)
def test_fall_back_to_the_last_finite_estimate(
    solver: str, iterations: int | None, duration: float
):
    """Taylor–Zhang plant, DS-II without a dead band: the estimate overflows and is reset.

    With either solver the steps run in the leaf loop of the commonest episode
    (``engine_plain.plain_steps``), whose fall-back branch this reaches.
    """
    base = get_scenario("paper-A")
    config = dataclasses.replace(
        base,
        integrator="taylor-zhang",
        duration=duration,
        estimator=dataclasses.replace(base.estimator, kind="ds2", min_speed=0.0),
    ).with_overrides(solver=solver, iterations=iterations)
    fast, ref = simulate_fast(config), simulate(config)
    assert ref.estimator_failures > 0  # the fall-back was taken
    assert fast.estimator_failures == ref.estimator_failures
    for name in ("theta", "command", "r_e"):
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), rtol=0, atol=TOL)
    np.testing.assert_allclose(fast.J_est, ref.J_est, rtol=1e-12, atol=TOL)  # up to 1e293


@pytest.mark.parametrize("start", [0.0, 0.3])
@pytest.mark.parametrize(("solver", "iterations"), SOLVERS)
def test_rank_deficient_lock_raises_the_controllers_error(
    start: float, solver: str, iterations: int | None
):
    """θ1-θ3 locked: joint 6 does not move the end-effector, so rank(Ĵ_free) < 3."""
    base = get_scenario("paper-A").with_overrides(
        duration=0.5, solver=solver, iterations=iterations
    )
    config = dataclasses.replace(base, faults=(Fault("lock", (1, 2, 3), start),))
    with pytest.raises(InfeasibleError) as ref:
        simulate(config)
    with pytest.raises(InfeasibleError) as fast:
        simulate_fast(config)
    assert str(fast.value) == str(ref.value)
    assert "joints 1, 2, 3 are locked" in str(fast.value)


def test_unsupported_solver_is_a_clear_config_error():
    config = get_scenario("paper-B").with_overrides(solver="qpsolvers:daqp")
    assert not supports(config)
    reason = unsupported_reason(config)
    assert reason is not None and "qpsolvers:daqp" in reason and "dmfftc.simulate" in reason
    with pytest.raises(ConfigError, match="fast engine supports the solvers"):
        simulate_fast(config)


def test_every_estimator_runs_compiled_and_an_unknown_one_is_refused():
    assert sorted(available_estimators()) == sorted(ESTIMATORS)  # the matrix above has them all
    with pytest.raises(ConfigError, match="estimator 'no-such-estimator' is unknown"):
        get_scenario("paper-B").with_overrides(estimator="no-such-estimator")  # refused up front


@pytest.mark.parametrize("name", ["paper-A", "paper-B", "paper-C", "paper-E", "paper-F", "paper-G"])
def test_the_papers_model_free_scenarios_are_supported(name: str):
    assert supports(get_scenario(name))
    assert unsupported_reason(get_scenario(name)) is None


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_every_built_in_scenario_is_run_or_refused_with_a_reason(name: str):
    config = get_scenario(name).with_overrides(duration=max(0.05, get_scenario(name).dt))
    reason = unsupported_reason(config)
    if reason is None:
        assert_same(simulate_fast(config), simulate(config))
    else:
        assert "fast engine" in reason
        with pytest.raises(ConfigError, match="fast engine"):
            simulate_fast(config)


def test_unsupported_plant():
    base = get_scenario("paper-B")
    config = dataclasses.replace(base, plant=dataclasses.replace(base.plant, kind="mujoco"))
    assert not supports(config)
    with pytest.raises(ConfigError, match="fast engine runs"):
        simulate_fast(config)


def test_a_prepared_episode_runs_as_simulate_fast_and_prepare_checks_its_input():
    """``prepare`` / ``load_kernel`` / ``run`` / ``result``: the pieces of simulate_fast."""
    config = CASES["paper-E"]()  # a change of the locked set: the kernel pauses for Python
    episode = prepare(config)
    episode.load_kernel()
    before = episode.args[8][2].copy()  # the command log, untouched until the run
    episode.run()
    result = episode.result(loop_seconds=0.25, compile_seconds=0.5)
    assert not np.any(before[1:]) and np.any(result.command[1:])
    reference = simulate_fast(config)
    for name in ("theta", "command", "J_est", "r_e", "residual"):
        np.testing.assert_array_equal(getattr(result, name), getattr(reference, name), name)
    assert (result.loop_seconds, result.compile_seconds) == (0.25, 0.5)
    assert result.status == reference.status
    for again in (episode.run, episode.load_kernel):  # its arguments hold the finished run
        with pytest.raises(ConfigError, match="is 'done', not 'prepared'.*prepare\\(config\\)"):
            again()
    with pytest.raises(ConfigError, match="result\\(\\) on an episode that is 'prepared'"):
        prepare(config).result(0.0, 0.0)  # not run: its logs are empty
    with pytest.raises(ConfigError, match="config must be a ScenarioConfig.*got dict"):
        prepare({"name": "paper-B"})  # type: ignore[arg-type]
    base = get_scenario("paper-B")
    mujoco = dataclasses.replace(base, plant=dataclasses.replace(base.plant, kind="mujoco"))
    with pytest.raises(ConfigError, match="fast engine runs"):
        prepare(mujoco)


def test_an_episode_whose_run_raised_gives_no_result():
    """A run stopped by an error (the task infeasible at a change of the faults) leaves a
    half-filled log: its ``result`` is refused, as is a second run."""
    base = get_scenario("paper-A").with_overrides(duration=2.0)
    cfg = dataclasses.replace(base, faults=(Fault("lock", (1, 2, 3), 1.0),))  # rank 2 < 3
    episode = prepare(cfg)
    with pytest.raises(InfeasibleError, match="rank"):
        episode.run()
    assert episode.state == "failed"
    with pytest.raises(ConfigError, match="'failed', not 'done'"):
        episode.result(0.0, 0.0)
    with pytest.raises(ConfigError, match="'failed', not 'prepared'"):
        episode.run()


def test_results_do_not_share_the_cached_path():
    config = CASES["paper-B"]().with_overrides(duration=0.2)
    first = simulate_fast(config)
    first.r_d[:] = 0.0
    first.rd_dot[:] = 0.0
    second = simulate_fast(config)
    assert_same(second, simulate(config))
    assert second.r_d.flags.writeable


def test_kept_path_samples_give_the_bits_of_sampling_the_moved_path():
    """The engine adds the start to kept origin-free samples of Eq. (67): the same bits."""
    from dmfftc.engine_inputs import path_samples as _sample

    rng = np.random.default_rng(7)
    traj = get_scenario("paper-B").trajectory
    for origin in rng.uniform(-0.8, 0.8, size=(5, 3)):
        moved = traj.anchored(origin)
        P, V = _sample(moved, 2000, 0.001)
        P_ref, V_ref = moved.sample(np.arange(2001) * 0.001)
        np.testing.assert_array_equal(P, P_ref)
        np.testing.assert_array_equal(V, V_ref)

"""``health.on_loss = "stop"`` in the fast engine against the readable loop (the runtime's hold).

Timing is never asserted here: ``benchmarks/run.py`` measures it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from compare_runs import assert_same_runs
from dmfftc import InfeasibleError, get_scenario
from dmfftc.engine import simulate_fast, unsupported_reason
from dmfftc.engine_health import monitor_flag
from dmfftc.faults import Fault
from dmfftc.result import Result
from dmfftc.runtime.config import HealthConfig
from dmfftc.runtime.health import HealthMonitor
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.simulation import simulate
from dmfftc.trajectory import trajectory_from_config


def _stopping(config: ScenarioConfig) -> ScenarioConfig:
    return replace(config, health=replace(config.health, on_loss="stop"))


def _out_of_reach(
    duration: float = 1.5, scenario: str = "paper-B", **overrides: object
) -> ScenarioConfig:
    """``scenario`` on a 2 m circle: lost within its first tenth of a second."""
    base = get_scenario(scenario).with_overrides(duration=duration, **overrides)
    traj = trajectory_from_config({"kind": "circle", "radius": 2.0, "period": 2.0})
    return _stopping(replace(base, trajectory=traj, name="far"))


def _held_from(result: Result) -> int:
    """The first step from which every command is zero (the hold)."""
    moving = np.flatnonzero(np.any(result.command[:-1] != 0.0, axis=1))
    return int(moving[-1]) + 1 if moving.size else 0


@pytest.mark.parametrize(("solver", "iterations"), [("exact", None), ("lvi", 50)])
def test_a_lost_run_holds_in_the_fast_engine_as_in_the_readable_loop(
    solver: str, iterations: int | None
) -> None:
    cfg = _out_of_reach(solver=solver, iterations=iterations)
    assert unsupported_reason(cfg) is None
    fast, readable = simulate_fast(cfg), simulate(cfg)
    assert_same_runs(fast, readable, runtime=True)
    assert readable.runtime_health is not None
    assert readable.runtime_health.status == "tracking_lost"
    assert readable.runtime_health.reason.startswith("tracking error above")
    # the hold starts at the step the monitor called the run lost: its run of `need` samples
    need = math.ceil(cfg.health.loss_persistence / cfg.dt - 1e-9)
    first = readable.runtime_health.first_loss_s
    assert first is not None
    k = round(first / cfg.dt) + need - 1
    assert _held_from(fast) == k
    assert np.all(fast.command[k:] == 0.0)
    assert np.all(fast.theta[k + 1 :] == fast.theta[k + 1])  # the arm holds still
    # under "continue" the same run goes on moving after that step
    going = simulate_fast(replace(cfg, health=replace(cfg.health, on_loss="continue")))
    np.testing.assert_array_equal(going.command[:k], fast.command[:k])
    assert np.any(going.command[k:] != 0.0)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_run_stopped_by_the_motion_check_holds_in_both_loops() -> None:
    """DS-I differencing 10 µm camera noise: Ĵ is garbage; no error reaches the threshold."""
    base = get_scenario("paper-B").with_overrides(duration=3.0, estimator="ds1")
    cfg = replace(base, sensors=replace(base.sensors, position_noise=1e-5), seed=7)
    cfg = _stopping(replace(cfg, health=replace(cfg.health, loss_floor_mm=1e9)))
    fast, readable = simulate_fast(cfg), simulate(cfg)
    assert readable.runtime_health is not None
    assert readable.runtime_health.reason.startswith("the Jacobian estimate no longer predicts")
    assert_same_runs(fast, readable, runtime=True)
    first = readable.runtime_health.first_loss_s
    assert first is not None and _held_from(fast) == round(first / cfg.dt)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_noisy_detected_run_with_rejected_samples_holds_in_both_loops() -> None:
    """The noisy campaign's setting (camera noise, fused, detect = true), lost: the gate's
    rejections before the loss are counted, none after it."""
    cfg = _out_of_reach(duration=1.0, estimator="fused")
    cfg = replace(cfg, sensors=replace(cfg.sensors, position_noise=1e-4), detect=True, seed=3)
    # a gate tighter than the noise: outliers, and samples arriving late
    cfg = replace(cfg, safety=replace(cfg.safety, outlier_sigmas=1.0, max_ee_speed=0.05))
    fast, readable = simulate_fast(cfg), simulate(cfg)
    assert_same_runs(fast, readable, runtime=True)
    assert readable.outlier_measurements > 0
    assert _held_from(fast) < cfg.steps - 100


def test_a_task_infeasible_after_the_loss_is_held_not_raised() -> None:
    """θ1–θ3 lock after the runtime stopped (joint 6 alone does not move the end-effector
    then: rank(Ĵ_free) < 3): it holds and never checks the task."""
    cfg = replace(_out_of_reach(scenario="paper-A"), faults=(Fault("lock", (1, 2, 3), 1.0),))
    readable = simulate(cfg)
    fast = simulate_fast(cfg)
    assert_same_runs(fast, readable, runtime=True)
    going = replace(cfg, health=replace(cfg.health, on_loss="continue"))
    with pytest.raises(InfeasibleError):
        simulate_fast(going)
    with pytest.raises(InfeasibleError):
        simulate(going)


@pytest.mark.parametrize("seed", range(6))
def test_the_monitor_replay_flags_where_the_runtimes_monitor_does(seed: int) -> None:
    """monitor_flag on a logged series against HealthMonitor.update sample by sample."""
    rng = np.random.default_rng(seed)
    cfg = replace(get_scenario("paper-B").with_overrides(duration=0.4), health=HealthConfig())
    N, dt = cfg.steps, cfg.dt
    P = np.zeros((N + 1, 3))
    err_m = np.where(rng.random(N + 1) < 0.2 + 0.15 * seed, 2e-3, 5e-4)  # 2 mm or 0.5 mm
    if seed == 0:
        err_m[N // 2 :] = np.nan  # a non-finite position counts as above
    r = np.zeros((N + 1, 3))
    r[:, 1] = err_m
    accepted = rng.random(N + 1) < 0.9
    args: list[object] = [None] * 12
    args[1] = (P,)
    args[8] = (None, r)
    sense: list[object] = [None] * 21
    sense[20] = accepted
    args[9] = tuple(sense)
    k, start, threshold, need = monitor_flag(cfg, tuple(args))
    monitor = HealthMonitor(threshold, cfg.health.loss_persistence, dt)
    assert need == monitor.need
    want_k, want_start = -1, math.nan
    for j in range(N):
        if accepted[j] and monitor.update(j * dt, 1e3 * abs(float(err_m[j]))):
            want_k, want_start = j, monitor.first_loss_s
            break
    assert k == want_k
    if k >= 0:
        assert start == want_start

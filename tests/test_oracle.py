"""Feasibility oracle (issue 14): witnesses checked against the true FK, limits, certificates."""

from dataclasses import replace

import numpy as np
import pytest

from dmfftc import ConfigError
from dmfftc.faults import Fault
from dmfftc.oracle import feasibility, tracking_problem, within_limits
from dmfftc.oracle.scp import knot_problem, optimise, project_feasible
from dmfftc.scenario import load_scenario


def _episode(joints=(6,), duration=4.0):
    cfg = load_scenario("paper-B").with_overrides(duration=duration)
    return replace(cfg, faults=(Fault("lock", joints, 0.0),))


@pytest.fixture(scope="module")
def verdict_from_scratch():
    """No controller run given: the optimiser must find the witness itself."""
    cfg = _episode()
    return cfg, feasibility(cfg, 0.01)


def test_witness_is_checked_against_the_true_forward_kinematics(verdict_from_scratch):
    cfg, v = verdict_from_scratch
    assert v.feasible is True and v.witness is not None
    p = tracking_problem(cfg)
    # an independent recomputation: the DH table's FK at every sample against r_d
    pairs = zip(v.witness, p.r_d, strict=True)
    err = np.array([np.linalg.norm(cfg.robot.position(q) - rd) for q, rd in pairs])
    rmse = 1e3 * np.sqrt(np.mean(err**2))
    assert rmse == pytest.approx(v.rmse_mm, rel=1e-9)
    assert rmse <= 0.01
    np.testing.assert_array_equal(v.witness[0], p.theta_start)
    assert np.all(v.witness[:, 5] == v.witness[0, 5])  # the locked joint never moved
    rate = np.abs(np.diff(v.witness, axis=0)) / cfg.dt
    assert np.all(rate <= np.array(cfg.robot.velocity_limit) * (1 + 1e-9))
    assert within_limits(p, v.witness)


def test_within_limits_rejects_a_too_fast_or_moving_locked_trajectory():
    cfg = _episode(duration=0.5)
    p = tracking_problem(cfg)
    still = np.repeat(p.theta_start[None], len(p.times), axis=0)
    assert within_limits(p, still)
    fast = still.copy()
    fast[:, 0] += 1.01 * cfg.robot.velocity_limit[0] * p.times  # 1 % over the limit
    assert not within_limits(p, fast)
    moved = still.copy()
    moved[:, 5] += 1e-3 * p.times  # the locked θ6 creeps
    assert not within_limits(p, moved)


def test_a_controller_run_within_the_threshold_is_a_witness_as_it_is():
    cfg = _episode(duration=0.5)
    p = tracking_problem(cfg)
    still = np.repeat(p.theta_start[None], len(p.times), axis=0)
    v = feasibility(cfg, 1e9, [("still", still)])  # any error is within this threshold
    assert v.feasible is True and "still" in v.reason


def test_too_few_free_joints_is_refused_before_the_oracle_runs():
    with pytest.raises(ConfigError, match="leaving 2 free"):
        feasibility(_episode(joints=(1, 2, 3, 4)), 0.01)


def test_knot_optimiser_keeps_speed_and_angle_bounds():
    cfg = _episode(joints=(3,), duration=4.0)
    p = tracking_problem(cfg)
    kp = knot_problem(p, 0.2)
    rng = np.random.default_rng(0)
    wild = p.theta_start + rng.normal(scale=1.0, size=(len(kp.tau), 6))
    proj = project_feasible(kp, wild)
    assert np.all(np.abs(np.diff(proj, axis=0)) <= kp.step + 1e-12)
    near = p.theta_start + rng.normal(scale=0.02, size=(len(kp.tau), 6))
    res = optimise(p, kp, near, iterations=30)
    assert np.all(np.abs(np.diff(res.theta, axis=0)) <= kp.step + 1e-12)
    assert np.all(res.theta[:, 2] == p.theta_start[2])  # locked θ3
    assert res.knot_rmse_mm < 1e-3  # this 4-s stretch is easy: the knots track it


def test_fast_settings_find_the_easy_witness_and_a_skipped_check_is_never_a_yes(
    verdict_from_scratch,
):
    cfg, full = verdict_from_scratch
    fast = feasibility(cfg, 0.01, h=0.5, starts=1, check_within=100.0)  # oracle_effort fast
    assert full.feasible is True and fast.feasible is True
    assert fast.rmse_mm <= 0.01 and list(fast.tried) == ["scp from hold"]  # one start
    skipped = feasibility(cfg, 0.01, h=0.5, starts=1, check_within=0.0)  # never checked
    assert skipped.feasible is None and skipped.tried == {}

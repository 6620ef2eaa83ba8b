"""The controller in the loop: model-free tracking, faults, limits, safety."""

import math
from dataclasses import replace

import numpy as np
import pytest

from dmfftc import ConfigError, InfeasibleError, simulate
from dmfftc.controller import DMFFTCController
from dmfftc.estimator import make_estimator
from dmfftc.faults import Fault
from dmfftc.plant import Measurement
from dmfftc.robot import random_dh_robot
from dmfftc.scenario import ControllerConfig, EstimatorConfig, ScenarioConfig, get_scenario
from dmfftc.solver import make_solver
from dmfftc.trajectory import Circle, Paper67


def _controller(n=6, m=3, **kw):
    args = dict(
        n_joints=n,
        task_dim=m,
        dt=1e-3,
        mu1=100.0,
        beta=10.0,
        joint_lower=np.full(n, -math.inf),
        joint_upper=np.full(n, math.inf),
        velocity_limit=np.full(n, math.inf),
        solver=make_solver("exact"),
        estimator=make_estimator("ds1", 1e-3),
    )
    args.update(kw)
    return DMFFTCController(**args)


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_tracks_a_robot_whose_model_it_cannot_know(seed):
    """Model-free by construction: a random (seeded) 7-joint DH arm, one joint locked."""
    robot = random_dh_robot(seed, n=7)
    rng = np.random.default_rng(seed)
    theta0 = tuple(rng.uniform(-1.0, 1.0, 7))
    J = robot.jacobian(np.array(theta0))
    assert np.linalg.svd(J, compute_uv=False)[-1] > 1e-2  # a non-singular start pose
    cfg = ScenarioConfig(
        name=f"random-{seed}",
        robot=robot,
        theta0=theta0,
        trajectory=Circle(radius=0.02, period=5.0),
        duration=5.0,
        faults=(Fault("lock", (2,), 1.0),),
    )
    res = simulate(cfg)
    # the controller's inputs were measurements only; it still tracks to a micrometre
    assert res.rmse_mm < 1e-3
    assert res.max_error_mm < 0.05
    assert all(lm["max_motion_rad"] <= 1e-12 for lm in res.locked_motion())


def test_controller_never_receives_the_robot():
    """The controller's construction takes limits only, no DH table or plant."""
    import inspect

    params = set(inspect.signature(DMFFTCController).parameters)
    assert params == {
        "n_joints",
        "task_dim",
        "dt",
        "mu1",
        "beta",
        "joint_lower",
        "joint_upper",
        "velocity_limit",
        "solver",
        "estimator",
        "rank_tol",
        "position_model",
    }
    # position_model is the model-based baseline's hook; the model-free build leaves it unset
    from dmfftc.simulation import build_controller

    ctrl = build_controller(get_scenario("paper-B"), 6, 3)
    assert ctrl.position_model is None


def test_paper_b_end_to_end_with_both_solvers():
    base = get_scenario("paper-B")
    for solver, target in (("exact", 0.0006), ("lvi", 0.0006)):
        res = simulate(base.with_overrides(solver=solver, iterations=50))
        assert res.rmse_mm <= target, (solver, res.rmse_mm)
        (lock,) = res.locked_motion()
        assert lock["joint"] == 3 and lock["max_motion_rad"] <= 1e-12
        assert np.all(res.command[:, 2] == 0.0)
        assert np.isfinite(res.command).all()


def test_speed_limited_joint_never_exceeds_its_limit():
    base = get_scenario("paper-F").with_overrides(duration=16.0)
    res = simulate(base)
    limits = res.speed_limit_report()
    assert limits and limits[0]["joint"] == 3
    assert limits[0]["max_command_over_limit"] <= 1e-12
    # the limit is active: the healthy run would go faster
    on = np.isfinite(res.speed_limit[:-1, 2])
    assert np.abs(res.command[:-1, 2][on]).max() >= 0.1 - 1e-9
    assert res.rmse_mm < 0.0006


def test_joint_limits_are_respected_via_eq_17():
    base = get_scenario("paper-A").with_overrides(duration=6.0)
    robot = base.robot
    # put a limit on joint 4 just below where the healthy run takes it
    healthy = simulate(base)
    reach = healthy.theta[:, 3].max()
    start = healthy.theta[0, 3]
    upper = start + 0.5 * (reach - start)
    lim = list(robot.upper)
    lim[3] = upper
    res = simulate(replace(base, robot=replace(robot, upper=tuple(lim))))
    assert res.theta[:, 3].max() <= upper + 1e-9
    assert res.rmse_mm < 0.01  # redundancy absorbs it


def test_too_many_locked_joints_is_refused_before_running():
    base = get_scenario("paper-A")
    with pytest.raises(ConfigError, match="leaving 2 free joint"):
        replace(base, faults=(Fault("lock", (1, 2, 3, 4)),))


def test_rank_deficient_free_joints_raise_infeasible_without_nan():
    # joints 1, 2, 3 locked leave 4, 5, 6: three joints, but joint 6 cannot move the
    # end-effector point, so the free Jacobian has rank 2 < 3
    base = get_scenario("paper-A").with_overrides(duration=2.0)
    cfg = replace(base, faults=(Fault("lock", (1, 2, 3), 1.0),))
    with pytest.raises(InfeasibleError, match="rank"):
        simulate(cfg)


def test_check_rank_refuses_what_cannot_serve_the_task_and_checks_its_inputs():
    """``DMFFTCController.check_rank`` (the fast engine calls it at a change of the faults):
    fewer free joints than the task, a rank-deficient free block, a blown-up estimate, and
    malformed arguments, each with its own error; a servable set passes."""
    from dmfftc import EstimatorDivergedError

    ctrl = _controller()
    J0 = np.hstack([np.eye(3), np.eye(3)])  # columns 4-6 repeat columns 1-3
    ctrl.reset(Measurement(np.zeros(6), np.zeros(3)), J0)
    assert ctrl.J0_norm == pytest.approx(math.sqrt(6.0), rel=1e-15)
    ctrl.check_rank(np.array([True, True, True, False, False, False]))  # 4-6 free: rank 3
    with pytest.raises(InfeasibleError, match="2 free joint"):
        ctrl.check_rank(np.array([True, True, True, True, False, False]))
    rank2 = J0.copy()
    rank2[:, 5] = 0.0  # joint 6 moves nothing: joints 4-6 free have rank 2
    with pytest.raises(InfeasibleError, match="rank < 3"):
        ctrl.check_rank(np.array([True, True, True, False, False, False]), rank2)
    with pytest.raises(EstimatorDivergedError, match="blew up"):
        ctrl.check_rank(np.zeros(6, dtype=bool), J0 * ctrl.blowup_ratio * 1.01)
    with pytest.raises(ConfigError, match="locked must be 6 booleans, got shape \\(5,\\)"):
        ctrl.check_rank(np.zeros(5, dtype=bool))
    with pytest.raises(ConfigError, match="locked must be 6 booleans.*float64"):
        ctrl.check_rank(np.zeros(6))
    with pytest.raises(ConfigError, match="J must be 3×6"):
        ctrl.check_rank(np.zeros(6, dtype=bool), np.zeros((6, 3)))


def test_a_non_finite_fused_position_falls_back_to_the_raw_sample():
    """An estimator's own r̂ is tracked when finite; a non-finite r̂ is replaced by the
    measured position (the command then equals the one of an estimator without r̂, to
    1e-15 rad/s), and a finite r̂ does move the command."""
    from dmfftc.estimator.zeroing import ZeroingEstimator

    class WithPosition(ZeroingEstimator):
        r_hat: np.ndarray | None = None

        @property
        def position(self) -> np.ndarray | None:
            return self.r_hat

    J0 = np.arange(18.0).reshape(3, 6) / 18 + np.eye(3, 6)
    no_lock, no_limit = np.zeros(6, dtype=bool), np.full(6, math.inf)

    def command(r_hat: np.ndarray | None) -> np.ndarray:
        est = WithPosition(1e-3)
        est.r_hat = r_hat
        ctrl = _controller(estimator=est)
        ctrl.reset(Measurement(np.zeros(6), np.zeros(3)), J0)
        m = Measurement(np.full(6, 1e-4), np.array([1e-4, 0.0, 0.0]))
        return ctrl.step(m, np.array([2e-4, 0.0, 0.0]), np.zeros(3), no_lock, no_limit)

    raw = command(None)
    np.testing.assert_allclose(command(np.array([math.nan, 0.0, 0.0])), raw, rtol=0, atol=1e-15)
    assert np.max(np.abs(command(np.array([0.0, 0.0, 0.0])) - raw)) > 1e-3  # r̂ is used


def test_non_finite_measurement_is_rejected_with_a_zero_command():
    ctrl = _controller()
    J0 = np.arange(18.0).reshape(3, 6) / 18
    ctrl.reset(Measurement(np.zeros(6), np.zeros(3)), J0)
    no_lock, no_limit = np.zeros(6, dtype=bool), np.full(6, math.inf)
    cmd = ctrl.step(
        Measurement(np.array([0, 0, math.nan, 0, 0, 0.0]), np.zeros(3)),
        np.ones(3) * 1e-3,
        np.zeros(3),
        no_lock,
        no_limit,
    )
    np.testing.assert_array_equal(cmd, np.zeros(6))
    assert ctrl.rejected_measurements == 1
    cmd = ctrl.step(
        Measurement(np.zeros(6), np.array([math.inf, 0, 0])),
        np.ones(3) * 1e-3,
        np.zeros(3),
        no_lock,
        no_limit,
    )
    np.testing.assert_array_equal(cmd, np.zeros(6))
    # the next good sample gives a finite command that solves J θ̇ = d
    cmd = ctrl.step(
        Measurement(np.zeros(6), np.zeros(3)), np.ones(3) * 1e-3, np.zeros(3), no_lock, no_limit
    )
    assert np.isfinite(cmd).all()
    np.testing.assert_allclose(ctrl.J @ cmd, 100.0 * np.ones(3) * 1e-3, atol=1e-12)


def test_gains_violating_discrete_stability_are_refused():
    with pytest.raises(ConfigError, match="mu1 \\* dt"):
        _controller(mu1=2500.0)
    with pytest.raises(ConfigError, match="controller.mu1"):
        ControllerConfig(mu1=-1.0)
    with pytest.raises(ConfigError, match="controller.iterations"):
        ControllerConfig(iterations=0)
    with pytest.raises(ConfigError, match="estimator.babble_step"):
        EstimatorConfig(babble_step=0.0)


def test_result_metrics_and_saving(tmp_path):
    res = simulate(get_scenario("paper-B").with_overrides(duration=1.0))
    d = res.to_dict()
    for key in ("scenario", "rmse_mm", "max_error_mm", "steps", "loop_seconds", "locked_joints"):
        assert key in d
    assert d["steps"] == 1000
    assert math.isclose(d["rmse_mm"], float(np.sqrt(np.mean(res.error_mm**2))), rel_tol=1e-12)
    paths = res.save(tmp_path)
    data = np.load(paths["timeseries"])
    np.testing.assert_array_equal(data["theta"], res.theta)
    # the stored true Jacobian is the plant robot's, sample by sample
    np.testing.assert_allclose(
        data["J_true"][500], res.config.robot.jacobian(res.theta[500]), atol=1e-15
    )
    assert "paper-B" in res.summary()


def test_paper67_trajectory_starts_at_the_measured_pose():
    res = simulate(
        replace(get_scenario("paper-A"), trajectory=Paper67(r=0.03, T_d=20.0)).with_overrides(
            duration=0.01
        )
    )
    np.testing.assert_allclose(res.r_d[0], res.r_e[0], atol=1e-15)

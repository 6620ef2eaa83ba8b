"""The fast engine on noisy sensors and a slow, late camera equals the readable loop (1e-9)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from compare_runs import assert_same_runs
from dmfftc import get_scenario
from dmfftc.batch import simulate_many
from dmfftc.engine import simulate_fast, unsupported_reason
from dmfftc.engine_estimator import estimator_arguments
from dmfftc.engine_glue import secant_start
from dmfftc.estimator import KalmanEstimator, RLSEstimator
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.simulation import simulate

TOL = 1e-9


def _noisy(estimator: str = "ds1", duration: float = 2.0, faults: bool = True, **sensors):
    base = get_scenario("paper-B").with_overrides(duration=duration)
    if not faults:
        base = replace(base, faults=())
    cfg = replace(base, sensors=replace(base.sensors, **sensors), seed=7)
    return cfg.with_overrides(estimator=estimator)


def test_drawing_the_noise_at_once_equals_drawing_it_per_step():
    ss = np.random.SeedSequence(11).spawn(2)[0]
    per_step = np.random.default_rng(ss)
    steps = np.array([per_step.standard_normal(7) for _ in range(500)])
    at_once = np.random.default_rng(ss).standard_normal((500, 7))
    assert np.array_equal(steps, at_once)  # bit for bit


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize(
    ("sensors", "faults"),
    [
        (dict(position_noise=1e-4), True),
        (dict(position_noise=1e-4, camera_rate=10.0, camera_latency=0.03), False),
        (dict(position_noise=1e-4, camera_rate=30.0, camera_latency_samples=2), False),
    ],
)
def test_noisy_paper_b_fast_equals_readable(sensors, faults):
    cfg = _noisy("fused", faults=faults, **sensors)
    assert unsupported_reason(cfg) is None
    fast, readable = simulate_fast(cfg), simulate(cfg)
    assert_same_runs(fast, readable)
    # the sensors really act: what the controller saw is not the truth
    seen = max(np.max(np.abs(fast.r_measured - fast.r_e)), np.max(fast.theta_measured - fast.theta))
    assert float(seen) > 1e-6


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_noisy_campaign_chunk_in_one_parallel_call_equals_the_readable_runs():
    base = _noisy("auto", duration=1.0, position_noise=1e-4)
    rng = np.random.default_rng(0)
    configs: list[ScenarioConfig] = []
    for i in range(4):
        theta0 = tuple(np.array(base.theta0) + rng.uniform(-0.05, 0.05, len(base.theta0)))
        configs.append(replace(base, theta0=theta0, seed=100 + i))
    for cfg, out in zip(configs, simulate_many(configs, 2), strict=True):
        assert not isinstance(out, Exception)
        assert_same_runs(out, simulate(cfg))


def test_what_the_compiled_loop_leaves_to_the_readable_one():
    """Encoder noise runs compiled under the fused filter (tests/test_engine_fused_noise.py)
    and with detect = true (tests/test_engine_detect.py); a prefilter in front of fused
    does not."""
    assert unsupported_reason(_noisy("fused", joint_noise=1e-4)) is None
    assert unsupported_reason(replace(_noisy("fused", joint_noise=1e-4), detect=True)) is None
    cfg = _noisy("fused", position_noise=1e-4)
    reason = unsupported_reason(replace(cfg, estimator=replace(cfg.estimator, filter_tau=0.004)))
    assert reason is not None and "prefilter" in reason and "simulate" in reason


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize(
    ("estimator", "sensors"),
    [
        ("ds1", dict(position_noise=1e-5)),
        ("ds2", dict(joint_noise=1e-5)),
        ("ds1", dict(position_noise=1e-5, camera_rate=100.0, camera_latency=0.02)),  # stamps
    ],
)
def test_differencing_estimators_on_noise_run_compiled_with_the_motion_check(estimator, sensors):
    """DS-I/DS-II on noisy sensors: the runtime's motion check (Eq. (H1)) flags them; the
    fast engine runs it over the logged run, with the same flag, reason and warnings."""
    cfg = _noisy(estimator, **sensors)
    assert unsupported_reason(cfg) is None
    fast, readable = simulate_fast(cfg), simulate(cfg)
    flagged = [w for w in readable.health.warnings if "no longer predicts the measured" in w]
    assert flagged  # the readable runtime flagged it (the path is exercised)
    assert_same_runs(fast, readable)  # Result.health equal: the motion check's line included


def test_auto_on_noisy_sensors_is_the_fused_filter_and_runs_compiled():
    assert unsupported_reason(_noisy("auto", position_noise=1e-4)) is None


def test_the_fused_filter_on_ideal_sensors_takes_unstamped_frames_in_both_loops():
    """Ideal sensors give samples without stamps: each a new frame at the filter's clock
    plus φ (``fused_observe``'s unstamped branch); the path is kept (paper-B, 4 s)."""
    ideal = get_scenario("paper-B").with_overrides(estimator="fused", duration=4.0)
    assert ideal.sensors.ideal and unsupported_reason(ideal) is None
    fast = simulate_fast(ideal)
    assert_same_runs(fast, simulate(ideal))
    assert fast.status == "ok" and fast.rmse_mm < 0.1  # [mm]


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_fused_run_tracks_through_a_lock_in_the_compiled_loop():
    cfg = _noisy("fused", duration=20.0, position_noise=1e-4)
    fast = simulate_fast(cfg)
    assert_same_runs(fast, simulate(cfg))
    assert fast.rmse_mm < 1.0  # [mm] the filtered run tracks (ds1 on this noise does not)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_the_gate_rejects_the_same_outliers_in_both_loops():
    cfg = _noisy("fused", position_noise=1e-4)
    # a gate far tighter than the noise: many outliers, runs of them re-acquired
    safety = replace(cfg.safety, outlier_sigmas=1.0, max_ee_speed=0.05, motion_slack=0.01)
    cfg = replace(cfg, safety=safety)
    fast, readable = simulate_fast(cfg), simulate(cfg)
    assert fast.outlier_measurements > 100  # the path is exercised
    assert any("arrived late" in w for w in fast.health.warnings)  # gaps > stale_after
    assert any("re-acquired" in w for w in fast.health.warnings)
    assert_same_runs(fast, readable)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_noisy_campaign_gives_the_readable_rows_on_threads(tmp_path):
    """Encoder noise, ds1 and auto (fused, its joint-angle filter): every episode runs
    compiled and gives the readable run's row on threads."""
    from dmfftc.campaign import SweepSpec, episodes, run_campaign

    spec = SweepSpec(name="noisy", base="paper-B", duration=0.5, min_faults=1, max_faults=1,
                     fault_joints=(3, 4), poses=2, min_sigma=0.02, noise=(1e-4,),
                     estimators=("ds1", "auto"))  # fmt: skip
    rows = run_campaign(spec, tmp_path / "t", workers=2, progress=False, threads=True)
    by_key = {r["key"]: r for r in rows}
    base = spec.base_config()
    planned = episodes(spec)
    assert len(rows) == len(planned) == 8
    for ep in planned:
        cfg = ep.config(base, spec)
        assert cfg.sensors.joint_noise == 1e-4
        assert unsupported_reason(cfg) is None, cfg.estimator.kind
        ref = simulate(cfg)
        row = by_key[ep.key]
        assert abs(float(row["rmse_mm"]) - ref.rmse_mm) <= 1e-9 * max(1.0, ref.rmse_mm)
        assert row["status"] == ref.status


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_run_lost_by_the_motion_check_alone_is_lost_in_both_loops():
    """With a loss threshold no error reaches, the motion check's flag is the run's status."""
    cfg = _noisy("ds1", position_noise=1e-5)
    cfg = replace(cfg, health=replace(cfg.health, loss_floor_mm=1e9))
    fast, readable = simulate_fast(cfg), simulate(cfg)
    assert readable.status == "tracking_lost"
    assert readable.health.reason.startswith("the Jacobian estimate no longer predicts")
    assert_same_runs(fast, readable)
    assert fast.health.first_loss_s == readable.health.first_loss_s


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize(
    ("estimator", "tau", "sensors"),
    [
        ("ds1", 0.005, {}),  # ideal sensors: the general loop, not the leaf one
        ("ds1", 0.02, dict(position_noise=1e-5)),
        ("ds2", 0.01, dict(joint_noise=1e-5)),
        ("broyden", 0.01, dict(joint_noise=1e-5)),
        ("broyden", 0.0, dict(position_noise=1e-5)),  # Broyden on camera noise, no prefilter
        ("rls", 0.01, dict(position_noise=1e-5)),
        ("rls", 0.0, dict(joint_noise=1e-5)),
        ("kalman", 0.01, dict(position_noise=1e-5)),
        ("kalman", 0.0, dict(joint_noise=1e-5)),
    ],
)
def test_a_prefilter_and_the_secant_estimators_run_compiled_and_equal_the_readable_loop(
    estimator, tau, sensors
):
    """``estimator.filter_tau > 0``: ``FilteredEstimator``'s two stages in the loop (and
    Broyden's, RLS's and Kalman's updates, behind it or alone)."""
    cfg = _noisy(estimator, duration=4.0, **sensors)
    cfg = replace(cfg, estimator=replace(cfg.estimator, filter_tau=tau))
    assert unsupported_reason(cfg) is None
    fast, readable = simulate_fast(cfg), simulate(cfg)
    assert_same_runs(fast, readable)
    if tau > 0:
        plain = simulate_fast(replace(cfg, estimator=replace(cfg.estimator, filter_tau=0.0)))
        assert float(np.max(np.abs(plain.J_est - fast.J_est))) > 1e-6  # the prefilter acted


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_kalmans_noise_at_rest_acts_in_the_compiled_loop_as_in_the_readable_one():
    """A dead band wide enough that many steps fall in it (0.05 rad/s): there the time update
    runs only with ``noise_at_rest``, so the two settings give two estimates."""
    runs = []
    for at_rest in (False, True):
        cfg = _noisy("kalman", duration=2.0, position_noise=1e-5)
        params = {"min_speed": 0.05, "q": 1e-2, "noise_at_rest": at_rest}
        cfg = replace(cfg, estimator=replace(cfg.estimator, params=params))
        assert unsupported_reason(cfg) is None
        fast = simulate_fast(cfg)
        assert_same_runs(fast, simulate(cfg))
        runs.append(fast)
    assert float(np.max(np.abs(runs[0].J_est - runs[1].J_est))) > 1e-9  # the setting acted


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize(
    ("tau", "sensors"),
    [(0.0, {}), (0.01, dict(position_noise=1e-5)), (0.0, dict(joint_noise=1e-5))],
)
def test_the_kalman_hessian_state_runs_compiled_and_equals_the_readable_loop(tau, sensors):
    """``estimator.hessian > 0`` (Eqs. (K1h), (K2h)): ``kalman_hessian_update`` in the loop."""
    cfg = _noisy("kalman", duration=3.0, **sensors)
    params = {"hessian": 0.03, "p_hessian": 0.1}
    cfg = replace(cfg, estimator=replace(cfg.estimator, filter_tau=tau, params=params))
    assert unsupported_reason(cfg) is None
    fast = simulate_fast(cfg)
    assert_same_runs(fast, simulate(cfg))
    plain = simulate_fast(replace(cfg, estimator=replace(cfg.estimator, params={})))
    assert float(np.max(np.abs(plain.J_est - fast.J_est))) > 1e-6  # the Hessian state acted


@pytest.mark.parametrize("hessian", [0.0, 0.03])
def test_the_loops_secant_reset_is_the_estimators_own(hessian):
    """The fall-back to the last finite estimate resets RLS's and Kalman's state as
    ``SecantEstimator.reset`` does (``engine_glue.secant_start``; no test run reaches it)."""
    rng = np.random.default_rng(3)
    J0, theta0, r0 = rng.standard_normal((3, 6)), rng.standard_normal(6), rng.standard_normal(3)
    kalman = KalmanEstimator(0.001, p0=2e-6, hessian=hessian, p_hessian=0.2)
    rls = RLSEstimator(0.001, p0=5.0)
    for est in (kalman, rls):
        est.reset(J0, theta0, r0)
        args = estimator_arguments(est, 6, 3)
        P, Hp = args.state[0], args.state[3]
        P[:] = rng.standard_normal(P.shape)  # as a run leaves them
        Hp[:] = rng.standard_normal(Hp.shape)
        secant_start(P, Hp, args.p0, args.p_hessian)
        own = est.hessian_state()[:2] if est is kalman and hessian > 0 else (est.P, Hp * 0.0)
        assert np.array_equal(P, own[0]) and np.array_equal(Hp, own[1])
    assert estimator_arguments(kalman, 6, 3).secant == (4 if hessian > 0 else 3)


def test_a_prefilter_before_the_fused_estimator_stays_in_the_readable_loop():
    cfg = _noisy("fused", position_noise=1e-4)
    cfg = replace(cfg, estimator=replace(cfg.estimator, filter_tau=0.01))
    reason = unsupported_reason(cfg)
    assert reason is not None and "prefilter" in reason

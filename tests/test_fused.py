"""The fused estimator: kernels against a NumPy Kalman filter, latency replay, defaults."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from dmfftc.errors import ConfigError
from dmfftc.estimator import (
    EstimatorWarning,
    FusedEstimator,
    make_estimator,
    resolve_estimator,
)
from dmfftc.estimator.fused_kernels import fused_correct, fused_predict
from dmfftc.plant.base import Measurement
from dmfftc.scenario import get_scenario
from dmfftc.sensors import SensorConfig
from dmfftc.simulation import build_controller, simulate

J_TRUE = np.array([[1.0, 0.5, 0.2], [0.1, -0.7, 0.4]])


def _reference_predict(x, P, d, m, n, dt, rate):  # type: ignore[no-untyped-def]
    N = x.size
    F = np.eye(N)
    mn = m * n
    for i in range(m):
        F[i, m + i * n : m + i * n + n] = d
    if rate:
        F[m : m + mn, m + mn : m + 2 * mn] = dt * np.eye(mn)
    return F @ x, F @ P @ F.T


@pytest.mark.parametrize("rate", [False, True])
def test_kernels_match_a_numpy_kalman_filter(rate: bool) -> None:
    rng = np.random.default_rng(3)
    m, n, dt = 2, 3, 0.01
    N = m + (2 if rate else 1) * m * n
    B = rng.standard_normal((N, N))
    P = B @ B.T
    x = rng.standard_normal(N)
    d = rng.standard_normal(n)
    xr, Pr = _reference_predict(x, P, d, m, n, dt, rate)
    fused_predict(x, P, d, m, 0.0, 0.0, 1.0, dt, 0.0, rate, 0.0, np.zeros(n))
    assert np.allclose(x, xr, atol=1e-12) and np.allclose(P, Pr, atol=1e-10)
    y = rng.standard_normal(m)
    r_var, t_var = 0.3, 0.05
    H = np.zeros((m, N))
    H[:, :m] = np.eye(m)
    J = xr[m : m + m * n].reshape(m, n)
    S = H @ Pr @ H.T + r_var * np.eye(m) + t_var * J @ J.T
    K = Pr @ H.T @ np.linalg.inv(S)
    nu = y - xr[:m]
    rhat = np.zeros(m)
    nis = fused_correct(
        x, P, y, n, r_var, t_var, np.zeros((m, m)), np.zeros((N, m)), np.zeros((N, m)),
        np.zeros(m), rhat,
    )  # fmt: skip
    assert np.allclose(x, xr + K @ nu, atol=1e-12)
    assert np.allclose(P, Pr - K @ S @ K.T, atol=1e-10)
    assert nis == pytest.approx(float(nu @ np.linalg.solve(S, nu)), rel=1e-10)
    assert np.allclose(rhat, y - r_var * np.linalg.solve(S, nu), atol=1e-12)


def _run_linear(latency_steps: int, seed: int = 0, steps: int = 3000) -> tuple[float, float]:
    """Fused filter on r = J θ with camera noise, optionally ``latency_steps`` late."""
    rng = np.random.default_rng(seed)
    dt, sr = 1e-3, 1e-4
    est = FusedEstimator(dt, position_noise=sr, history=(latency_steps + 1) * dt)
    th = np.zeros(3)
    est.reset(J_TRUE + 0.02, th, J_TRUE @ th)
    frames = [(0.0, J_TRUE @ th)]
    errs, nis = [], []
    for k in range(1, steps):
        th = th + 1e-3 * np.array([np.sin(k * 1e-2), np.cos(k * 1.3e-2), np.sin(k * 7e-3)])
        frames.append((k * dt, J_TRUE @ th + sr * rng.standard_normal(2)))
        pt, y = frames[max(k - latency_steps, 0)]
        est.observe(Measurement(th, y, t=k * dt, position_t=pt))
        if k > steps // 3:
            errs.append(np.asarray(est.position) - J_TRUE @ th)
            nis.append(est.nis)
    return float(np.sqrt(np.mean(np.square(errs)))), float(np.mean(nis))


def test_linear_plant_estimate_beats_the_raw_camera_and_is_consistent() -> None:
    rms, nis = _run_linear(0)
    assert rms < 0.5e-4  # half the camera noise σr = 1e-4 m
    assert 1.5 < nis < 2.5  # χ²₂ has mean 2: the covariance is consistent (10% band ×2.5)


def _innovations(assumed_sr: float, sr: float = 1e-4, drift: float = 0.3) -> np.ndarray:
    """Innovations of the filter on a plant that *is* its model: r = J θ with J a random
    walk of variance drift²·‖Δθ‖ per step per entry, and camera noise σr."""
    rng = np.random.default_rng(5)
    dt, step = 1e-3, 1e-3  # ‖Δθ‖ = 1 mrad every step, so the filter's ℓ is exact
    est = FusedEstimator(
        dt, position_noise=assumed_sr, drift=drift, drift_rate=0.0, position_drift=0.0, p0=1e-4
    )
    J = J_TRUE.copy()
    th = np.zeros(3)
    r = J @ th
    est.reset(J + 0.01 * rng.standard_normal((2, 3)), th, r + sr * rng.standard_normal(2))
    nus = []
    for k in range(1, 4000):
        a, b = 1e-2 * k, 1.3e-2 * k
        d = step * np.array([np.cos(a), np.sin(a) * np.cos(b), np.sin(a) * np.sin(b)])
        r = r + J @ d
        th = th + d
        J = J + drift * np.sqrt(step) * rng.standard_normal(J.shape)
        y = r + sr * rng.standard_normal(2)
        est.observe(Measurement(th, y, t=k * dt, position_t=k * dt))
        if k > 1000:
            nus.append(est._nu.copy())
    return np.array(nus)


def _max_autocorrelation(nu: np.ndarray) -> float:
    worst = 0.0
    for a in range(nu.shape[1]):
        x = nu[:, a] - nu[:, a].mean()
        for lag in range(1, 6):
            worst = max(worst, abs(float(x[:-lag] @ x[lag:] / (x @ x))))
    return worst


def test_innovations_are_white_on_a_linear_gaussian_plant() -> None:
    """Where the Kalman filter is optimal its innovations are white: lag 1–5
    autocorrelations within 4.5 standard errors (1/√N) of zero; with the camera noise
    assumed 100× too small the same check fails (it can tell)."""
    nu = _innovations(1e-4)
    bound = 4.5 / np.sqrt(len(nu))
    assert _max_autocorrelation(nu) < bound
    assert _max_autocorrelation(_innovations(1e-6)) > bound


def test_latency_replay_matches_the_undelayed_camera() -> None:
    undelayed, _ = _run_linear(0)
    delayed, _ = _run_linear(20)  # 20 ms late: the frame is replayed 20 increments forward
    # the last 20 ms rest on the encoders and the learnt J only (measured 1.6×); without
    # the replay the estimate would lag by J·Δθ over 20 ms, about 2e-2 m here
    assert delayed < 2.0 * undelayed
    assert delayed < 1e-4
    est = FusedEstimator(1e-3, position_noise=1e-4, history=0.0)  # a window of 3 steps
    est.reset(J_TRUE, np.zeros(3), np.zeros(2))
    for k in range(1, 10):
        est.observe(Measurement(np.full(3, 1e-3 * k), np.ones(2), t=k * 1e-3, position_t=k * 1e-3))
    assert est.stale_frames == 0
    est.observe(Measurement(np.full(3, 0.02), np.ones(2), t=0.02, position_t=1e-3))
    assert est.stale_frames == 1  # 19 steps old: beyond the window, counted, not applied


def test_registry_defaults_and_warnings() -> None:
    assert isinstance(make_estimator("fused", 1e-3), FusedEstimator)
    assert resolve_estimator("auto", SensorConfig()) == "ds1"
    assert resolve_estimator("auto", SensorConfig(position_noise=1e-5)) == "fused"
    assert resolve_estimator("auto", SensorConfig(camera_rate=10.0)) == "fused"
    assert resolve_estimator("ds2", SensorConfig(position_noise=1e-5)) == "ds2"
    base = get_scenario("paper-B")
    assert base.estimator.kind == "auto"
    noisy = base.with_overrides(position_noise=1e-5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert isinstance(build_controller(noisy, noisy.robot.n, 3).estimator, FusedEstimator)
    with pytest.warns(EstimatorWarning, match="differences noisy samples"):
        build_controller(noisy.with_overrides(estimator="ds1"), noisy.robot.n, 3)
    with_params = dataclasses.replace(
        base, estimator=dataclasses.replace(base.estimator, params={"drift": 0.1})
    )
    with pytest.raises(ConfigError, match=r"auto\" chose 'ds1' \(ideal sensors\).*'drift'"):
        build_controller(with_params, base.robot.n, 3)  # fused options on ideal sensors
    slow = dataclasses.replace(base, estimator=dataclasses.replace(base.estimator, filter_tau=0.1))
    with pytest.warns(EstimatorWarning, match="filter_tau"):
        build_controller(slow, slow.robot.n, 3)


def test_a_prefilter_in_front_of_fused_warns_what_it_drops() -> None:
    """``filter_tau > 0`` before ``fused`` (explicit, or chosen by ``auto`` on noisy sensors)
    warns that r̂, the stamps and the commands are dropped; before ``ds1`` (``auto`` on ideal
    sensors) a short prefilter does not, and ``filter_tau = 0`` before ``fused`` does not."""
    noisy = get_scenario("paper-B").with_overrides(position_noise=1e-4)
    short = dataclasses.replace(noisy.estimator, filter_tau=0.004)  # below 5φ
    with pytest.warns(EstimatorWarning, match='in front of "fused".*raw sample'):
        build_controller(dataclasses.replace(noisy, estimator=short), noisy.robot.n, 3)
    explicit = dataclasses.replace(noisy, estimator=dataclasses.replace(short, kind="fused"))
    with pytest.warns(EstimatorWarning, match='in front of "fused"'):
        build_controller(explicit, noisy.robot.n, 3)
    with pytest.warns(EstimatorWarning):
        res = simulate(explicit.with_overrides(duration=0.05))
    assert any('in front of "fused"' in w for w in res.to_dict()["warnings"])  # kept in JSON
    ideal = get_scenario("paper-B")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build_controller(
            dataclasses.replace(ideal, estimator=short), ideal.robot.n, 3
        )  # auto: ds1 on ideal sensors
        build_controller(noisy.with_overrides(estimator="fused"), noisy.robot.n, 3)


def test_noisy_paper_b_tracks_within_the_noise_floor() -> None:
    cfg = get_scenario("paper-B").with_overrides(position_noise=1e-4, duration=5.0)
    res = simulate(cfg)
    floor_mm = 0.397 * 1e-4 * 1e3  # σ·√(μ1φ/(2−μ1φ))·√3 at μ1φ = 0.1
    assert res.rmse_mm < 1.0 * floor_mm
    assert res.to_dict()["estimator"] == "fused"


def test_cli_prints_the_warning_once_and_still_runs(capsys: pytest.CaptureFixture[str]) -> None:
    from dmfftc.cli import main

    argv = ["run", "paper-B", "--duration", "0.05", "--position-noise", "1e-5"]
    assert main([*argv, "--estimator", "ds1"]) == 0
    err = capsys.readouterr().err.splitlines()
    lines = [ln for ln in err if ln.startswith("warning: estimator 'ds1' differences")]
    assert len(lines) == 1
    assert main([*argv, "--json"]) == 0  # the default (auto -> fused): no warning
    out = capsys.readouterr()
    assert "warning:" not in out.err and '"estimator": "fused"' in out.out


def _encoder_noise_run(commands: bool, slip_joint: int | None = None) -> tuple[float, float]:
    """Linear arm r = J_TRUE θ, σθ = 1e-4 rad, 2e-4 rad per step, perfect camera.

    Returns the relative error of Ĵ's columns of the joints that move, and the mean gain
    of Ĵ along the actual motion (1: unbiased) after the first second.
    """
    rng = np.random.default_rng(5)
    dt, st = 1e-3, 1e-4
    est = FusedEstimator(dt, position_noise=0.0, joint_noise=st)
    theta = np.zeros(3)
    est.reset(J_TRUE.copy(), theta + st * rng.normal(size=3), J_TRUE @ theta)
    gain = []
    cols = [j for j in range(3) if j != slip_joint]
    for k in range(3000):
        u = 0.2 * np.array([np.sin(1e-3 * k), np.cos(2e-3 * k), 0.7])  # [rad/s]
        if commands:
            est.commanded(u, dt)
        moved = u * dt
        if slip_joint is not None:
            moved[slip_joint] = 0.0  # a joint that does not follow its command
        theta = theta + moved
        est.observe(Measurement(theta + st * rng.normal(size=3), J_TRUE @ theta))
        v = J_TRUE @ moved
        gain.append(float(v @ (est.J @ moved)) / float(v @ v))
    err = float(np.linalg.norm((est.J - J_TRUE)[:, cols]) / np.linalg.norm(J_TRUE[:, cols]))
    return err, float(np.mean(gain[1000:]))


def test_joint_filter_brings_the_estimate_closer_under_encoder_noise() -> None:
    raw_err, raw_gain = _encoder_noise_run(commands=False)
    err, gain = _encoder_noise_run(commands=True)
    # measured: 0.53 without the commands, 0.22 with (F0); both unbiased along the motion
    assert err < 0.6 * raw_err
    assert abs(gain - 1.0) < 0.01 and abs(raw_gain - 1.0) < 0.01


def test_joint_filter_reanchors_a_joint_that_does_not_follow() -> None:
    err, gain = _encoder_noise_run(commands=True, slip_joint=2)
    # joint 3 is commanded but never moves: θ̂ re-anchors on the encoder (measured 0.0017)
    assert err < 0.02 and abs(gain - 1.0) < 0.01

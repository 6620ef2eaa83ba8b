"""The fused filter's Hessian state (Eqs. (F1h), (F2h)), frame weight (F7) and accuracy."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest

from dmfftc.engine import unsupported_reason
from dmfftc.errors import ConfigError
from dmfftc.estimator import FusedEstimator, make_estimator
from dmfftc.estimator.fused_kernels import fused_predict_hessian, hessian_noise
from dmfftc.plant.base import Measurement
from dmfftc.scenario import get_scenario, load_scenario
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.simulation import simulate

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: The settings of ``benchmarks/noise.py --variant hessian``.
HESSIAN = {
    "hessian": 0.03,
    "p_hessian": 0.1,
    "drift": 0.001,
    "drift_rate": 0.0,
    "track": "frame",
    "frame_weight": 0.15,
}


def _dense_f(x: np.ndarray, d: np.ndarray, m: int, n: int) -> np.ndarray:
    """The Jacobian of the mean update of Eq. (F1h), written out densely."""
    N = x.size
    o_h = m + m * n
    F = np.eye(N)
    for i in range(m):
        for j in range(n):
            F[i, m + i * n + j] = d[j]
            for lx in range(n):
                F[i, o_h + (i * n + j) * n + lx] = 0.5 * d[j] * d[lx]
                F[m + i * n + j, o_h + (i * n + j) * n + lx] = d[lx]
    return F


def test_hessian_predict_matches_a_dense_reference_and_finite_differences() -> None:
    rng = np.random.default_rng(4)
    m, n = 2, 3
    N = m + m * n + m * n * n
    B = rng.standard_normal((N, N))
    P = B @ B.T
    x = rng.standard_normal(N)
    d = 0.1 * rng.standard_normal(n)

    def mean(z: np.ndarray) -> np.ndarray:
        z = z.copy()
        fused_predict_hessian(z, np.eye(N), d, m, 0.0, 0.0, 0.0, 1.0)
        return z

    J = x[m : m + m * n].reshape(m, n)
    H = x[m + m * n :].reshape(m, n, n)
    x_ref = x.copy()
    x_ref[:m] += J @ d + 0.5 * (H @ d) @ d
    x_ref[m : m + m * n] += (H @ d).ravel()
    F = _dense_f(x, d, m, n)
    # the mean update is linear in x: its finite-difference Jacobian is F (to rounding)
    eps = 1e-6
    fd = np.column_stack([(mean(x + eps * e) - mean(x - eps * e)) / (2 * eps) for e in np.eye(N)])
    assert np.allclose(fd, F, atol=1e-8)
    fused_predict_hessian(x, P, d, m, 1e-3, 2e-3, 3e-3, 1.0)
    Q = np.zeros((N, N))
    Q[np.arange(m), np.arange(m)] = 1e-3
    Q[np.arange(m, m + m * n), np.arange(m, m + m * n)] = 2e-3
    hessian_noise(Q, m, n, 3e-3)
    assert np.allclose(x, x_ref, atol=1e-12)
    assert np.allclose(P, F @ (B @ B.T) @ F.T + Q, atol=1e-9)


def test_hessian_noise_is_symmetric_in_the_two_joint_indices() -> None:
    m, n = 2, 3
    N = m + m * n + m * n * n
    P = np.zeros((N, N))
    hessian_noise(P, m, n, 2.0)
    o_h = m + m * n
    for i in range(m):
        for j in range(n):
            for lx in range(n):
                a, b = o_h + (i * n + j) * n + lx, o_h + (i * n + lx) * n + j
                assert P[a, a] == 2.0 and P[a, b] == 2.0
                # H_ijl − H_ilj has variance 0: the pair moves together
                assert P[a, a] + P[b, b] - 2 * P[a, b] == 0.0
    assert np.allclose(P, P.T) and np.linalg.eigvalsh(P).min() > -1e-12


def test_hessian_state_learns_a_quadratic_map_the_default_only_follows() -> None:
    """r = J θ + ½ θᵀHθ per row, noisy camera: (F1h) models it exactly, the walk does not."""
    rng = np.random.default_rng(1)
    m, n, dt, sr = 2, 3, 1e-3, 1e-4
    J0 = np.array([[1.0, 0.5, 0.2], [0.1, -0.7, 0.4]])
    A = rng.standard_normal((m, n, n))
    Hq = 0.5 * (A + A.transpose(0, 2, 1))  # symmetric, |H| ~ 1 m/rad²

    def f(th: np.ndarray) -> np.ndarray:
        return J0 @ th + 0.5 * np.einsum("ijl,j,l->i", Hq, th, th)

    def run(est: FusedEstimator) -> float:
        gen = np.random.default_rng(2)
        th = np.zeros(n)
        est.reset(J0.copy(), th, f(th))
        errs = []
        for k in range(1, 6000):
            th = th + 2e-4 * np.array([np.sin(k * 1e-3), np.cos(k * 1.3e-3), np.sin(k * 7e-4)])
            est.observe(Measurement(th, f(th) + sr * gen.standard_normal(m)))
            if k > 3000:
                errs.append(np.asarray(est.position) - f(th))
        return float(np.sqrt(np.mean(np.square(errs))))

    default = run(FusedEstimator(dt, position_noise=sr))
    hess = run(FusedEstimator(dt, position_noise=sr, hessian=0.03, drift=0.001, drift_rate=0.0))
    # measured: 4.0e-5 m (default) against 1.24e-5 m (Hessian state), σr = 1e-4 m
    assert hess < 0.5 * default and hess < 0.2 * sr


def test_options_are_checked() -> None:
    with pytest.raises(ConfigError, match="drift_rate = 0"):
        FusedEstimator(1e-3, hessian=0.1)
    with pytest.raises(ConfigError, match="frame_weight must be in"):
        FusedEstimator(1e-3, track="frame", frame_weight=1.5)
    with pytest.raises(ConfigError, match="p_hessian"):
        FusedEstimator(1e-3, hessian=0.1, drift_rate=0.0, p_hessian=0.0)
    est = make_estimator("fused", 1e-3, **HESSIAN)
    assert isinstance(est, FusedEstimator) and est.hessian == 0.03


def _with(cfg: ScenarioConfig, params: dict[str, float | str]) -> ScenarioConfig:
    params = {**cfg.estimator.params, **params}
    est = dataclasses.replace(cfg.estimator, kind="fused", params=params)
    return dataclasses.replace(cfg, estimator=est)


def test_the_fast_engine_runs_every_fused_option() -> None:
    cfg = get_scenario("paper-B").with_overrides(position_noise=1e-4)
    assert unsupported_reason(cfg) is None
    assert unsupported_reason(_with(cfg, {"hessian": 0.03, "drift_rate": 0.0})) is None
    assert unsupported_reason(_with(cfg, {"joint_noise": 1e-3})) is None  # Eq. (F0) compiled
    assert unsupported_reason(_with(cfg, {"track": "frame"})) is None  # Eq. (F7) compiled


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("sensors", [{}, {"position_noise": 1e-4}])
def test_the_hessian_state_runs_compiled_and_equals_the_readable_loop(sensors) -> None:
    """The fused filter with its Hessian state (Eqs. (F1h), (F2h); the dense covariance)
    on ideal sensors (examples/paper-B-fused-hessian.toml) and on camera noise, 3 s: the
    fast engine's arrays are the readable loop's, and H changes the estimate."""
    from dmfftc.engine import simulate_fast

    cfg = load_scenario(EXAMPLES / "paper-B-fused-hessian.toml").with_overrides(duration=3.0)
    cfg = dataclasses.replace(cfg, sensors=dataclasses.replace(cfg.sensors, **sensors))
    assert unsupported_reason(cfg) is None
    fast, ref = simulate_fast(cfg), simulate(cfg)
    for name in ("theta", "command", "r_e", "J_est", "residual"):
        diff = float(np.max(np.abs(getattr(fast, name) - getattr(ref, name))))
        assert diff <= 1e-9, name
    assert fast.status == ref.status and fast.health == ref.health
    plain = simulate_fast(_with(cfg, {"hessian": 0.0}))
    assert float(np.max(np.abs(plain.J_est - fast.J_est))) > 1e-6


def test_noisy_paper_b_accuracy_does_not_regress() -> None:
    """A short noisy run (paper-B, 5 s, σr = 1e-4 m, seed 0): stated RMSE ceilings.

    Measured on this branch: 0.0277 mm with the defaults, 0.0251 mm with the Hessian
    state and frame weight (the floor of a loop on the raw camera is 0.0397 mm). The
    ceilings are 10 % above: a change to the filter's equations or defaults that costs
    accuracy fails here (the run is seeded, so the figure is deterministic).
    """
    cfg = get_scenario("paper-B").with_overrides(position_noise=1e-4, duration=5.0, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        default = simulate(cfg)
        hess = simulate(_with(cfg, HESSIAN))
    assert default.status == "ok" and hess.status == "ok"
    assert default.rmse_mm < 0.0305
    assert hess.rmse_mm < 0.0277

"""The fused filter's per-axis covariance (fused_axis) against the dense kernels."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dmfftc.engine import simulate_fast
from dmfftc.estimator import FusedEstimator
from dmfftc.estimator.fused_axis import axis_correct, axis_dense, axis_predict, axis_reset
from dmfftc.estimator.fused_kernels import fused_correct, fused_predict
from dmfftc.scenario import get_scenario
from dmfftc.simulation import simulate

REL = 1e-12


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal within REL of the largest entry of ``b``."""
    return bool(np.max(np.abs(a - b)) <= REL * max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize("rate", [False, True])
def test_axis_steps_equal_the_dense_steps_over_random_steps_and_frames(rate: bool) -> None:
    rng = np.random.default_rng(7)
    m, n, dt = 3, 7, 1e-3
    K = 1 + (2 if rate else 1) * n
    N = m * K
    x = np.zeros(N)
    x[:m] = rng.standard_normal(m)
    x[m:] = rng.standard_normal(N - m)
    Pa = np.zeros((K, K))
    axis_reset(Pa, n, 1e-8, 1e-4, 1e-2)
    P = np.zeros((N, N))
    axis_dense(Pa, m, n, P)
    assert np.allclose(np.diag(P)[:m], 1e-8) and np.count_nonzero(P - np.diag(np.diag(P))) == 0
    xa = x.copy()
    h = np.zeros(n)
    S, nu, rh = np.zeros((m, m)), np.zeros(m), np.zeros(m)
    Kd, Ad = np.zeros((N, m)), np.zeros((N, m))
    Ka, Aa, nua, rha = np.zeros((N, m)), np.zeros((N, m)), np.zeros(m), np.zeros(m)
    dense = np.zeros((N, N))
    frames = 0
    for step in range(400):
        d = 1e-3 * rng.standard_normal(n)
        q_jac = 1e-7 * rng.random()
        shrink = 1.0 - 0.5 * rng.random() * (step % 3 == 0)
        fused_predict(x, P, d, m, 1e-12, q_jac, shrink, dt, 1e-10, rate, 0.0, h)
        axis_predict(xa, Pa, d, m, 1e-12, q_jac, shrink, dt, 1e-10, rate, h)
        if rng.random() < 0.3:
            y = x[:m] + 1e-4 * rng.standard_normal(m)
            nis = fused_correct(x, P, y, n, 1e-8, 0.0, S, Kd, Ad, nu, rh)
            nis_a = axis_correct(xa, Pa, y, n, 1e-8, Ka, Aa, nua, rha)
            assert nis_a == pytest.approx(nis, rel=REL)
            assert _close(rha, rh)
            frames += 1
        axis_dense(Pa, m, n, dense)
        assert _close(xa, x) and _close(dense, P), step
    assert frames > 80


def test_axis_correct_rejects_what_the_dense_one_rejects() -> None:
    m, n = 3, 2
    K, N = 1 + n, 3 * (1 + n)
    Pa = np.zeros((K, K))
    axis_reset(Pa, n, 1e-8, 1e-4, 0.0)
    P = np.zeros((N, N))
    axis_dense(Pa, m, n, P)
    for bad in ("y", "J"):
        x = np.ones(N)
        y = np.ones(m)
        if bad == "y":
            y[1] = np.nan
        else:
            x[m + 2] = np.inf
        args = (np.zeros((N, m)), np.zeros((N, m)), np.zeros(m), np.zeros(m))
        dense = fused_correct(x.copy(), P.copy(), y, n, 1e-8, 0.0, np.zeros((m, m)), *args)
        xa, Pa2 = x.copy(), Pa.copy()
        assert dense == -1.0 and axis_correct(xa, Pa2, y, n, 1e-8, *args) == -1.0
        assert np.array_equal(xa, x, equal_nan=True) and np.array_equal(Pa2, Pa)


def _dense_reset(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make every FusedEstimator keep the dense covariance (the path before fused_axis)."""
    reset = FusedEstimator.reset

    def dense(self, J0, theta0, r0):  # type: ignore[no-untyped-def]
        reset(self, J0, theta0, r0)
        if self._axis:
            self._P = self.P
            self._PB = np.zeros((self._len, *self._P.shape))
            self._PB[self._head] = self._P
            self._axis = False

    monkeypatch.setattr(FusedEstimator, "reset", dense)


def test_a_noisy_paper_b_run_is_the_dense_run(monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = get_scenario("paper-B").with_overrides(position_noise=1e-4, duration=1.5)
    late = replace(cfg, sensors=replace(cfg.sensors, camera_rate=100.0, camera_latency=0.02))
    axis = [simulate(cfg), simulate(late)]
    fast = [simulate_fast(cfg), simulate_fast(late)]
    with monkeypatch.context() as mp:
        _dense_reset(mp)
        dense = [simulate(cfg), simulate(late)]
    for a, f, d in zip(axis, fast, dense, strict=True):
        assert a.to_dict()["estimator"] == "fused"
        for name in ("theta", "command", "J_est", "r_e"):
            ref = getattr(d, name)
            assert _close(getattr(a, name), ref), name
            assert np.max(np.abs(getattr(f, name) - ref)) <= 1e-9 * max(np.max(np.abs(ref)), 1.0)

"""Broyden, Kalman and RLS Jacobian estimators: convergence, rest, restarts, registry, loop."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

import dmfftc
from dmfftc.errors import ConfigError, MeasurementError, UnknownNameError
from dmfftc.estimator import (
    BroydenEstimator,
    KalmanEstimator,
    RLSEstimator,
    ZeroingEstimator,
    available_estimators,
    estimator_options,
    make_estimator,
)
from dmfftc.scenario.config import EstimatorConfig

DT = 1e-3
ALT = ["broyden", "kalman", "rls"]
FREQS = 1.1 * np.array([1, 1.7, 2.3, 3.1, 4.3, 5.9])  # [Hz]


def excite(duration: float, n: int = 6) -> np.ndarray:
    """Persistently exciting joint motion ``0.2 sin(2π f_j t + j)`` [rad], φ = 1 ms."""
    t = np.arange(0.0, duration, DT)
    return 0.2 * np.sin(2 * np.pi * np.outer(t, FREQS[:n]) + np.arange(n))


def fixed_map(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(3, 6))


def feed(est: Any, q: np.ndarray, r: np.ndarray, J0: np.ndarray) -> np.ndarray:
    est.reset(J0, q[0], r[0])
    for k in range(1, len(q)):
        est.update(q[k], r[k])
    return est.J


@pytest.mark.parametrize(
    ("name", "options"),
    [("broyden", {}), ("broyden", {"mu2": 100.0}), ("kalman", {}), ("rls", {})],
)
def test_recovers_a_fixed_map_from_noise_free_data(name, options):
    """30 s of persistent excitation from J0 = 0: max |Ĵ − M| < 1e-6 max |M|."""
    M = fixed_map()
    q = excite(30.0)
    J = feed(make_estimator(name, DT, **options), q, q @ M.T, np.zeros((3, 6)))
    assert np.abs(J - M).max() < 1e-6 * np.abs(M).max()


@pytest.mark.parametrize(
    ("name", "options", "tol"),
    [
        # a fixed map: no drift, r = 2σ², and a prior as wide as the map (J0 = 0, |M| ~ 1)
        ("kalman", {"q": 0.0, "r": 2e-10, "p0": 1.0}, 1e-5),  # measured 4e-7
        ("rls", {"forgetting": 0.999}, 1e-4),  # 1 s memory; measured 7e-6
        ("rls", {}, 5e-3),  # default 50 ms memory; measured 7e-4
    ],
)
def test_recovers_a_fixed_map_from_noisy_positions(name, options, tol):
    """σ_r = 1e-5 m position noise, 20 s: max |Ĵ − M| < tol · max |M|."""
    M = fixed_map()
    q = excite(20.0)
    r = q @ M.T + 1e-5 * np.random.default_rng(1).normal(size=(len(q), 3))
    J = feed(make_estimator(name, DT, **options), q, r, np.zeros((3, 6)))
    assert np.abs(J - M).max() < tol * np.abs(M).max()


def test_broyden_with_mu2_is_ds1_without_the_acceleration_term():
    """γ = μ2 φ: the φ's cancel, the two updates agree to rounding (1e-12 relative)."""
    M = fixed_map(4)
    q = excite(2.0)
    J0 = M + 0.1
    a = feed(BroydenEstimator(DT, mu2=100.0), q, q @ M.T, J0)
    b = feed(ZeroingEstimator(DT, mu2=100.0, order=1, feedforward=False), q, q @ M.T, J0)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(M).max())


def test_kalman_without_drift_is_rls_without_forgetting():
    """KF(q = 0, r, p0) and RLS(λ = 1, p0/r) minimise the same cost (1e-10 relative)."""
    M = fixed_map(5)
    q = excite(3.0)
    r = q @ M.T + 1e-6 * np.random.default_rng(2).normal(size=(len(q), 3))
    J0 = np.zeros((3, 6))
    a = feed(KalmanEstimator(DT, q=0.0, r=2e-12, p0=1e-2), q, r, J0)
    b = feed(RLSEstimator(DT, forgetting=1.0, p0=1e-2 / 2e-12, p_max=1e12), q, r, J0)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * np.abs(M).max())


def _stats(est: Any) -> np.ndarray | None:
    return est.P.copy() if hasattr(est, "P") else None


@pytest.mark.parametrize("name", ALT)
def test_holds_exactly_at_rest_and_under_jitter_below_the_dead_band(name):
    J0 = np.arange(18.0).reshape(3, 6)
    est = make_estimator(name, DT)
    q = np.full(6, 0.3)
    r = np.array([0.1, 0.2, 0.3])
    est.reset(J0, q, r)
    P0 = _stats(est)
    for _ in range(1000):
        J = est.update(q, r)
    np.testing.assert_array_equal(J, J0)  # exactly
    # jitter of 1e-12 rad (speed ~3e-9 rad/s, far below 1e-5 rad/s) and 1e-12 m
    rng = np.random.default_rng(1)
    for _ in range(1000):
        J = est.update(q + 1e-12 * rng.normal(size=6), r + 1e-12 * rng.normal(size=3))
    assert np.isfinite(J).all()
    np.testing.assert_array_equal(J, J0)  # exactly: every pair fell in the dead band
    if P0 is not None:
        np.testing.assert_array_equal(est.P, P0)  # no drift and no forgetting at rest


def test_kalman_noise_at_rest_grows_the_covariance_but_keeps_it_bounded():
    """Random walk in time at rest: J exact, each eigenvalue of P <= p_max (1e-12 relative)."""
    est = KalmanEstimator(DT, q=1.0, p0=1e-6, p_max=1e-2, noise_at_rest=True)
    J0 = fixed_map()
    q, r = np.zeros(6), np.zeros(3)
    est.reset(J0, q, r)
    for _ in range(20000):
        est.update(q, r)
    np.testing.assert_array_equal(est.J, J0)
    eig = np.linalg.eigvalsh(est.P)
    assert eig.max() <= 1e-2 * (1 + 1e-12)
    assert eig.min() > 0.99 * 1e-2  # it did grow, towards p_max (Ornstein–Uhlenbeck)


@pytest.mark.parametrize("name", ["kalman", "rls"])
def test_covariance_stays_bounded_in_directions_never_excited(name):
    """Only joint 1 moves, 20 s: P stays within p_max in every direction (1e-9 relative)
    and the moved column keeps learning (max error < 1e-6 of the column)."""
    M = fixed_map()
    est = make_estimator(name, DT)
    p_max = est.p_max
    q = np.zeros((20000, 6))
    q[:, 0] = excite(20.0, 1)[:, 0]
    J = feed(est, q, q @ M.T, np.zeros((3, 6)))
    eig = np.linalg.eigvalsh(est.P)
    assert np.isfinite(eig).all()
    assert eig.max() <= p_max * (1 + 1e-9)
    assert eig.min() > 0
    assert np.abs(J[:, 0] - M[:, 0]).max() < 1e-6 * np.abs(M[:, 0]).max()


@pytest.mark.parametrize("name", ALT)
def test_a_joint_that_never_moves_keeps_its_column_exactly(name):
    M = fixed_map(2)
    q = excite(2.0)
    q[:, 2] = q[0, 2]  # joint 3 never moves
    J0 = M + 0.1
    J = feed(make_estimator(name, DT), q, q @ M.T, J0)
    np.testing.assert_array_equal(J[:, 2], J0[:, 2])
    assert np.abs(J - J0).max() > 1e-3  # the other columns did learn


@pytest.mark.parametrize("name", ALT)
def test_restart_differences_drops_the_jump_and_keeps_the_estimate(name):
    """Restarting at a far pose with an inconsistent position equals a reset there
    (bit for bit), and the restart itself changes nothing."""
    M = fixed_map(3)
    q = excite(1.0) + 0.5
    r = q @ M.T
    J0 = M + 0.05
    a = make_estimator(name, DT)
    a.reset(J0, np.zeros(6), np.array([5.0, -5.0, 5.0]))  # a pose far from q[0]
    a.restart_differences(q[0], r[0])
    np.testing.assert_array_equal(a.J, J0)
    b = make_estimator(name, DT)
    b.reset(J0, q[0], r[0])
    for k in range(1, len(q)):
        a.update(q[k], r[k])
        b.update(q[k], r[k])
    np.testing.assert_array_equal(a.J, b.J)


@pytest.mark.parametrize("name", ALT)
def test_a_non_finite_sample_is_skipped_and_the_next_pair_spans_two_gaps(name):
    M = fixed_map(6)
    q = excite(1.0)
    r = q @ M.T
    keep = np.ones(len(q), dtype=bool)
    keep[500] = False
    a = make_estimator(name, DT)
    a.reset(M + 0.1, q[0], r[0])
    for k in range(1, len(q)):
        a.update(q[k], r[k] if keep[k] else np.full(3, np.nan))
    b = make_estimator(name, DT)
    feed(b, q[keep], r[keep], M + 0.1)
    np.testing.assert_array_equal(a.J, b.J)
    with pytest.raises(MeasurementError, match="6 joint angles"):
        a.update(np.zeros(5), np.zeros(3))


def test_registry_lists_and_rejects():
    assert {"ds1", "ds2", *ALT} <= set(available_estimators())
    with pytest.raises(UnknownNameError, match="broyden, ds1, ds2, fused, kalman"):
        make_estimator("kalman9", DT)
    with pytest.raises(UnknownNameError, match="unknown"):
        estimator_options("kalman9")
    assert "mu2" in estimator_options("broyden")
    for name in ("kalman", "rls"):
        assert "mu2" not in estimator_options(name)
        with pytest.raises(ConfigError, match=f"estimator '{name}': unknown option 'mu2'"):
            make_estimator(name, DT, mu2=100.0)
    for name in ALT:
        assert type(make_estimator(name, DT)).name == name


@pytest.mark.parametrize(
    ("name", "options", "match"),
    [
        ("broyden", {"gain": 0.0}, r"estimator.gain must be in \(0, 1\], got 0.0"),
        ("broyden", {"gain": 1.5}, r"estimator.gain must be in \(0, 1\], got 1.5"),
        ("broyden", {"mu2": 1500.0}, r"estimator.mu2 must be in \(0, 1/dt\]"),
        ("broyden", {"mu2": 0.0}, r"estimator.mu2 must be in"),
        ("broyden", {"gain": 0.5, "mu2": 100.0}, "either gain or mu2"),
        ("broyden", {"min_speed": -1.0}, "estimator.min_speed must be >= 0"),
        ("kalman", {"q": -1.0}, "estimator.q must be a finite number >= 0"),
        ("kalman", {"r": 0.0}, "estimator.r must be a finite number > 0"),
        ("kalman", {"p0": float("nan")}, "estimator.p0 must be a finite number > 0"),
        ("kalman", {"p0": 2.0, "p_max": 1.0}, r"estimator.p0 \(2\) must be <= estimator.p_max"),
        ("kalman", {"q": 1e4, "p_max": 1.0}, r"estimator.q \* dt \(10\) must be <="),
        ("kalman", {"noise_at_rest": 1}, "estimator.noise_at_rest must be true or false"),
        ("rls", {"forgetting": 1.5}, r"estimator.forgetting must be in \[0.5, 1\].*got 1.5"),
        ("rls", {"forgetting": 0.3}, r"estimator.forgetting must be in \[0.5, 1\]"),
        ("rls", {"p_max": -1.0}, "estimator.p_max must be a finite number > 0"),
        ("rls", {"p0": 1e9, "p_max": 1e8}, "estimator.p0 .* must be <= estimator.p_max"),
        ("rls", {"forgetting": "high"}, "estimator.forgetting must be a number, got 'high'"),
        ("kalman", {"q": None}, "estimator.q must be a number, got None"),
        ("broyden", {"gain": True}, "estimator.gain must be a number, got True"),
    ],
)
def test_options_are_validated_with_a_one_line_message(name, options, match):
    with pytest.raises(ConfigError, match=match) as info:
        make_estimator(name, DT, **options)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("name", ALT)
def test_bad_dt_and_j0_are_rejected(name):
    with pytest.raises(ConfigError, match="dt must be > 0"):
        make_estimator(name, 0.0)
    est = make_estimator(name, DT)
    with pytest.raises(ConfigError, match="J0 must be a finite"):
        est.reset(np.full((3, 6), np.inf), np.zeros(6), np.zeros(3))
    with pytest.raises(MeasurementError, match="6 joint angles and 3 position"):
        est.reset(np.zeros((3, 6)), np.zeros(4), np.zeros(3))


@dataclasses.dataclass(frozen=True)
class _KindOptions(EstimatorConfig):
    """``EstimatorConfig`` whose ``options()`` passes only what the kind accepts.

    Stands in for the change proposed in docs/estimators.md: today's ``options()``
    always passes ``mu2``, which ``kalman`` and ``rls`` reject.
    """

    def options(self) -> dict[str, Any]:
        allowed = estimator_options(self.kind)
        return {k: v for k, v in super().options().items() if k in allowed}


@pytest.mark.parametrize("name", ALT)
def test_paper_b_end_to_end_for_5_s(name):
    """The full loop (babbling, QP, θ3 locked): RMSE < 0.01 mm (measured 0.0006–0.002 mm),
    θ3's column of Ĵ never changes, everything finite."""
    cfg = dmfftc.get_scenario("paper-B").with_overrides(duration=5.0)
    if name == "broyden":  # the scenario's own EstimatorConfig works as is (γ = μ2 φ)
        est: EstimatorConfig = dataclasses.replace(cfg.estimator, kind=name)
    else:
        fields = {
            f.name: getattr(cfg.estimator, f.name) for f in dataclasses.fields(EstimatorConfig)
        }
        est = _KindOptions(**{**fields, "kind": name})
    res = dmfftc.simulate(dataclasses.replace(cfg, estimator=est))
    assert np.isfinite(res.J_est).all() and np.isfinite(res.r_e).all()
    assert res.rmse_mm < 0.01
    np.testing.assert_array_equal(res.J_est[-1][:, 2], res.J0[:, 2])
    assert res.rejected_measurements == 0


@pytest.mark.parametrize("kind", ["kalman", "rls", "broyden"])
def test_a_measurement_of_another_type_is_refused_before_the_kernel(kind):
    """A list or an integer/complex array never reaches the compiled update: one error that
    names the field and the fix, and the estimate is untouched."""
    est = {"kalman": KalmanEstimator, "rls": RLSEstimator, "broyden": BroydenEstimator}[kind](1e-3)
    est.reset(np.ones((3, 6)), np.zeros(6), np.zeros(3))
    before = est.J.copy()
    for bad in ([0.0] * 6, np.zeros(6, dtype=np.int64), np.zeros(6, dtype=complex)):
        with pytest.raises(MeasurementError, match="float64 numpy array"):
            est.update(bad, np.zeros(3))
    np.testing.assert_array_equal(est.J, before)
    est.update(np.full(6, 1e-3), np.zeros(3))  # a float64 sample is taken

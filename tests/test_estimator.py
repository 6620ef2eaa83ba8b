"""DS-I / DS-II: convergence to a fixed linear map, holding at rest, motor babbling."""

import numpy as np
import pytest

from dmfftc.errors import ConfigError, UnknownNameError
from dmfftc.estimator import ZeroingEstimator, make_estimator, motor_babbling
from dmfftc.plant import KinematicPlant
from dmfftc.robot import jaco2

DT = 1e-3


def excite(t: np.ndarray, n: int) -> np.ndarray:
    """Persistently exciting joint motion: one frequency per joint [rad]."""
    freqs = 0.3 + 0.37 * np.arange(n)
    return 0.2 * np.sin(2 * np.pi * np.outer(t, freqs) + np.arange(n))


@pytest.mark.parametrize("order", [1, 2])
def test_paper_estimator_converges_to_a_fixed_map_along_the_motion(order):
    """Eq. (35): ε = ṙ_e − Ĵθ̇ → 0; for motion along a fixed direction Ĵu → Mu."""
    rng = np.random.default_rng(0)
    M = rng.normal(size=(3, 6))
    u = rng.normal(size=6)
    t = np.arange(0, 5.0, DT)
    q = np.outer(0.3 * np.sin(1.3 * t) + 0.1 * t, u)
    est = ZeroingEstimator(dt=DT, mu2=100.0, order=order)
    J0 = M + 0.1 * rng.normal(size=M.shape)
    est.reset(J0, q[0], M @ q[0])
    for k in range(1, len(t)):
        est.update(q[k], M @ q[k])
    assert np.linalg.norm((est.J - M) @ u) < 1e-10 * np.linalg.norm(M @ u)


@pytest.mark.parametrize("order", [1, 2])
def test_paper_estimator_error_decays_at_the_designed_rate(order):
    """Constant joint velocity: ε_{k+1} = (1 − κ) ε_k with κ = μ2 φ (Eq. (35) discretised)."""
    rng = np.random.default_rng(3)
    M = rng.normal(size=(3, 6))
    v = rng.normal(size=6)
    est = ZeroingEstimator(dt=DT, mu2=100.0, order=order)
    est.reset(M + 0.2 * rng.normal(size=M.shape), np.zeros(6), np.zeros(3))
    eps = []
    for k in range(1, 400):
        q = k * DT * v
        J = est.update(q, M @ q).copy()
        eps.append(np.linalg.norm(M @ v - J @ v))
    kappa = 100.0 * DT
    if order == 1:  # exactly geometric
        ratios = np.array(eps[5:15]) / np.array(eps[4:14])
        np.testing.assert_allclose(ratios, 1 - kappa, atol=1e-9)
    else:  # the Taylor–Zhang step rings at first (|z| = 1/√2), then decays at about 1 − κ
        rate = (eps[300] / eps[100]) ** (1 / 200)
        assert abs(rate - (1 - kappa)) < 0.02


@pytest.mark.parametrize("order", [1, 2])
def test_paper_estimator_keeps_the_error_outside_the_motion(order):
    """With the acceleration term, ‖Ĵ − M‖_F is (nearly) conserved under rich motion:
    the estimate tracks the map along the motion, not in all directions (docs/paper.md)."""
    rng = np.random.default_rng(0)
    M = rng.normal(size=(3, 6))
    t = np.arange(0, 20.0, DT)
    q = excite(t, 6)
    est = ZeroingEstimator(dt=DT, mu2=100.0, order=order)
    J0 = M + 0.1 * rng.normal(size=M.shape)
    est.reset(J0, q[0], M @ q[0])
    worst = 0.0
    for k in range(1, len(t)):
        est.update(q[k], M @ q[k])
        v = q[k] - q[k - 1]
        if k > 1000:
            worst = max(worst, np.linalg.norm((est.J - M) @ v) / np.linalg.norm(M @ v))
    assert worst < 0.25  # small one-step prediction error along the motion
    e0, e1 = np.linalg.norm(J0 - M), np.linalg.norm(est.J - M)
    assert 0.5 * e0 < e1 < 2.0 * e0  # but no convergence of the whole matrix


@pytest.mark.parametrize("order", [1, 2])
def test_gradient_variant_recovers_the_whole_map_under_persistent_excitation(order):
    rng = np.random.default_rng(0)
    M = rng.normal(size=(3, 6))
    t = np.arange(0, 30.0, DT)
    freqs = 1.1 * np.array([1, 1.7, 2.3, 3.1, 4.3, 5.9])
    q = 0.2 * np.sin(2 * np.pi * np.outer(t, freqs) + np.arange(6))
    est = ZeroingEstimator(dt=DT, mu2=100.0, order=order, feedforward=False)
    est.reset(np.zeros((3, 6)), q[0], M @ q[0])
    for k in range(1, len(t)):
        est.update(q[k], M @ q[k])
    assert np.abs(est.J - M).max() < 1e-6 * np.abs(M).max()


@pytest.mark.parametrize("name", ["ds1", "ds2"])
def test_holds_at_rest_and_stays_finite(name):
    J0 = np.arange(18.0).reshape(3, 6)
    est = make_estimator(name, DT)
    q = np.full(6, 0.3)
    r = np.array([0.1, 0.2, 0.3])
    est.reset(J0, q, r)
    for _ in range(1000):
        J = est.update(q, r)
    np.testing.assert_array_equal(J, J0)
    # tiny jitter, below the dead band, does not blow the estimate up either
    rng = np.random.default_rng(1)
    for _ in range(1000):
        J = est.update(q + 1e-12 * rng.normal(size=6), r + 1e-12 * rng.normal(size=3))
    assert np.isfinite(J).all()
    np.testing.assert_allclose(J, J0, atol=1e-12)


def test_locked_column_is_left_unchanged():
    rng = np.random.default_rng(2)
    M = rng.normal(size=(3, 6))
    est = ZeroingEstimator(dt=DT, order=1)
    J0 = M + 0.1
    t = np.arange(0, 2.0, DT)
    q = excite(t, 6)
    q[:, 2] = q[0, 2]  # joint 3 never moves
    est.reset(J0, q[0], M @ q[0])
    for k in range(1, len(t)):
        est.update(q[k], M @ q[k])
    np.testing.assert_array_equal(est.J[:, 2], J0[:, 2])


def test_motor_babbling_recovers_the_jacobian_and_returns_home():
    robot = jaco2()
    plant = KinematicPlant(robot)
    q0 = np.array([1.596, 2.341, 3.045, -2.498, -1.131, 0.77])
    m0 = plant.reset(q0)
    for scheme, tol in (("forward", 2e-3), ("central", 1e-6)):
        J0, back = motor_babbling(plant, m0, DT, 1e-3, np.array(robot.velocity_limit), scheme)
        np.testing.assert_allclose(J0, robot.jacobian(q0), atol=tol)
        np.testing.assert_allclose(back.theta, q0, atol=1e-15)


def test_estimator_registry_errors():
    with pytest.raises(UnknownNameError, match="ds1, ds2"):
        make_estimator("kalman9", DT)
    with pytest.raises(ConfigError, match="unknown option 'gain'"):
        make_estimator("ds2", DT, gain=3)
    with pytest.raises(ConfigError, match="mu2 \\* dt"):
        make_estimator("ds2", DT, mu2=5000.0)

"""The fused filter's revolute-chain prediction (``structure = "revolute"``, Eqs. (F8)–(F10)).

References: the true kinematics of DH arms (finite differences over the increment), central
differences of the transition's mean map (for ``F``), and the true joint axes (for the axes the
filter learns from the frames).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmfftc.errors import ConfigError
from dmfftc.estimator import make_estimator
from dmfftc.estimator.fused import FusedEstimator
from dmfftc.estimator.revolute import revolute_transition
from dmfftc.plant.base import Measurement
from dmfftc.robot import DHRobot, iiwa14, jaco2
from dmfftc.scenario import get_scenario

ARMS = {"paper": lambda: get_scenario("paper-B").robot, "iiwa14": iiwa14, "jaco2": jaco2}


def _axes(robot: DHRobot, theta: np.ndarray) -> np.ndarray:
    """The true signed joint axes in the world frame (n×3), for reference only."""
    return robot.frames(theta)[:-1, :3, 2] * np.asarray(robot.sign)[:, None]


def _state(robot: DHRobot, theta: np.ndarray) -> np.ndarray:
    return np.concatenate(
        [robot.position(theta), robot.jacobian(theta).ravel(), _axes(robot, theta).ravel()]
    )


def _step(x: np.ndarray, dtheta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = dtheta.shape[0]
    y = x.copy()
    F = np.zeros((x.size, x.size))
    revolute_transition(y, dtheta, 3, F, np.zeros((n, 3)), np.zeros((n, 3)))
    return y, F


@pytest.mark.parametrize("arm", sorted(ARMS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_prediction_matches_true_kinematics(arm: str, seed: int) -> None:
    """With the true J and axes, one step of Eq. (F10) carries p, J and the axes to the true
    ones at θ + Δθ to second order: over ‖Δθ‖ ≈ 1e-3 rad the error of J is below 2e-3 of the
    unstructured (constant-J) prediction's, and the error of p below 1e-3 of a first-order
    step's (‖Δθ‖³ terms only)."""
    robot = ARMS[arm]()
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-1.0, 1.0, robot.n)
    dtheta = rng.normal(size=robot.n) * 1e-3 / math.sqrt(robot.n)
    x = _state(robot, theta)
    y, _ = _step(x, dtheta)
    t1 = theta + dtheta
    m, mn = 3, 3 * robot.n
    J_true = robot.jacobian(t1).ravel()
    err_J = np.abs(y[m : m + mn] - J_true).max()
    assert err_J <= 2e-3 * np.abs(x[m : m + mn] - J_true).max()
    p_true = robot.position(t1)
    first = x[:m] + robot.jacobian(theta) @ dtheta
    assert np.abs(y[:m] - p_true).max() <= 1e-3 * np.abs(first - p_true).max()
    z_true = _axes(robot, t1).ravel()
    assert np.abs(y[m + mn :] - z_true).max() <= 2e-3 * np.abs(x[m + mn :] - z_true).max()


@pytest.mark.parametrize("seed", [0, 1])
def test_transition_matrix_is_the_jacobian_of_the_mean_map(seed: int) -> None:
    """``F`` equals central differences of the mean map ``x ↦ f(x, Δθ)`` (step 1e-6) to
    1e-8, at a state that is not a true one (random J and axes)."""
    rng = np.random.default_rng(seed)
    n = 7
    dtheta = rng.normal(size=n) * 1e-2
    x = rng.normal(size=3 + 3 * n + 3 * n)
    _, F = _step(x, dtheta)
    h = 1e-6
    Fn = np.empty_like(F)
    for c in range(x.size):
        e = np.zeros(x.size)
        e[c] = h
        Fn[:, c] = (_step(x + e, dtheta)[0] - _step(x - e, dtheta)[0]) / (2 * h)
    assert np.abs(Fn - F).max() <= 1e-8


def test_axes_learnt_from_frames_match_the_true_axes() -> None:
    """Driven by a motion of every joint (θ_j = θ0_j + 0.3 sin(ω_j t), 10 s at φ = 1 ms) and
    frames with σr = 1e-5 m noise, the axes the filter learns (prior mean 0) are within 3° of
    the true ones, with a norm within 5 % of 1, and J within 3e-3 m/rad and closer than the
    unstructured default's on the same data. Only the axes of
    joints that move the point count: on this arm the point lies on the last joint's axis
    (‖J_6‖ ≈ 2e-17 m/rad), so ``z_6`` enters no prediction and is not observable."""
    robot = get_scenario("paper-B").robot
    n, dt = robot.n, 1e-3
    rng = np.random.default_rng(3)
    theta0 = np.array(get_scenario("paper-B").theta0)
    omega = np.linspace(0.6, 1.4, n)

    def theta(t: float) -> np.ndarray:
        return theta0 + 0.3 * np.sin(omega * t)

    est = FusedEstimator(dt, position_noise=1e-5, structure="revolute")
    plain = FusedEstimator(dt, position_noise=1e-5)
    for e in (est, plain):
        e.reset(robot.jacobian(theta0), theta0, robot.position(theta0))
    steps = 10000
    for k in range(1, steps + 1):
        th = theta(k * dt)
        y = robot.position(th) + rng.normal(scale=1e-5, size=3)
        est.update(th, y)
        plain.update(th, y)
    axes = est.axes
    assert axes is not None
    th = theta(steps * dt)
    moving = np.linalg.norm(robot.jacobian(th), axis=0) > 1e-2
    assert moving.sum() == n - 1
    true = _axes(robot, th)[moving]
    axes = axes[moving]
    norms = np.linalg.norm(axes, axis=1)
    cosines = np.sum(axes * true, axis=1) / norms
    assert np.degrees(np.arccos(np.clip(cosines, -1.0, 1.0))).max() <= 3.0
    assert np.abs(norms - 1.0).max() <= 0.05
    err = np.abs(est.J - robot.jacobian(th)).max()
    assert err <= 3e-3
    assert err < np.abs(plain.J - robot.jacobian(th)).max()


def test_structure_is_validated() -> None:
    """A clear ConfigError naming the field, for a bad value or a clash of states."""
    with pytest.raises(ConfigError, match="estimator.structure"):
        FusedEstimator(1e-3, structure="prismatic")
    with pytest.raises(ConfigError, match="drift_rate"):
        FusedEstimator(1e-3, structure="revolute", drift_rate=0.01)
    with pytest.raises(ConfigError, match="hessian"):
        FusedEstimator(1e-3, structure="revolute", hessian=0.03)
    with pytest.raises(ConfigError, match="axis_noise"):
        FusedEstimator(1e-3, structure="revolute", axis_noise=-1.0)
    est = make_estimator("fused", 1e-3, structure="revolute", p_axis=0.5)
    with pytest.raises(ConfigError, match="m = 2"):
        est.reset(np.ones((2, 3)), np.zeros(3), np.zeros(2))


def test_structure_off_leaves_the_filter_unchanged() -> None:
    """``structure = "none"`` (the default) is the filter as before, bit for bit."""
    rng = np.random.default_rng(0)
    robot = get_scenario("paper-B").robot
    theta = np.array(get_scenario("paper-B").theta0)
    a = FusedEstimator(1e-3, position_noise=1e-4, joint_noise=1e-4)
    b = FusedEstimator(1e-3, position_noise=1e-4, joint_noise=1e-4, structure="none")
    for est in (a, b):
        est.reset(robot.jacobian(theta), theta, robot.position(theta))
    for _ in range(200):
        theta = theta + rng.normal(size=robot.n) * 1e-4
        meas = Measurement(theta, robot.position(theta) + rng.normal(scale=1e-4, size=3))
        np.testing.assert_array_equal(a.observe(meas), b.observe(meas))
    assert a.axes is None


def test_the_revolute_prediction_kernel_equals_its_numpy_reading() -> None:
    """revolute_predict (compiled) against numpy's ``F P Fᵀ``, scaling and symmetrising on
    the same transition (1e-12 relative: the two BLAS products may round apart)."""
    from dmfftc.estimator.revolute import revolute_predict

    rng = np.random.default_rng(8)
    n, m = 6, 3
    N = m + m * n + 3 * n
    x = rng.normal(size=N)
    A = rng.normal(size=(N, N))
    P = A @ A.T / N
    dtheta = 1e-3 * rng.normal(size=n)
    q_pos, q_jac, q_axis, shrink = 1e-10, 2e-9, 3e-8, 0.9
    F = np.zeros((N, N))
    x_ref = x.copy()
    revolute_transition(x_ref, dtheta, m, F, np.zeros((n, 3)), np.zeros((n, 3)))
    Pn = F @ P @ F.T
    g = np.sqrt(shrink)
    Pn[m : m + m * n, :] *= g
    Pn[:, m : m + m * n] *= g
    ref = 0.5 * (Pn + Pn.T) + np.diag(np.r_[[q_pos] * m, [q_jac] * (m * n), [q_axis] * (3 * n)])
    got = P.copy()
    revolute_predict(x, got, dtheta, m, q_pos, q_jac, q_axis, shrink, np.zeros((N, N)),
                     np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((N, N)))  # fmt: skip
    np.testing.assert_array_equal(x, x_ref)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(got, got.T)


def test_late_frames_are_replayed_through_the_structured_prediction() -> None:
    """Frames one step late (``position_t = t − φ``, Eq. (F6)) replay the stored increments
    through (F10) with the axis states: after 10 s of the same motion as above the axes of
    the joints that move the point are within 3° of the true ones and J within 3e-3 m/rad."""
    robot = get_scenario("paper-B").robot
    n, dt = robot.n, 1e-3
    rng = np.random.default_rng(4)
    theta0 = np.array(get_scenario("paper-B").theta0)
    omega = np.linspace(0.6, 1.4, n)
    est = FusedEstimator(dt, position_noise=1e-5, structure="revolute", history=2 * dt)
    est.reset(robot.jacobian(theta0), theta0, robot.position(theta0))
    y_prev = robot.position(theta0)
    steps = 10000
    for k in range(1, steps + 1):
        th = theta0 + 0.3 * np.sin(omega * k * dt)
        est.observe(Measurement(th, y_prev, k * dt, (k - 1) * dt))
        y_prev = robot.position(th) + rng.normal(scale=1e-5, size=3)
    assert est.stale_frames == 0
    axes = est.axes
    assert axes is not None
    moving = np.linalg.norm(robot.jacobian(th), axis=0) > 1e-2
    true = _axes(robot, th)[moving]
    cosines = np.sum(axes[moving] * true, axis=1) / np.linalg.norm(axes[moving], axis=1)
    assert np.degrees(np.arccos(np.clip(cosines, -1.0, 1.0))).max() <= 3.0
    assert np.abs(est.J - robot.jacobian(th)).max() <= 3e-3


@pytest.mark.parametrize(
    ("position_noise", "joint_noise", "params", "expected"),
    [
        (1e-4, 1e-4, {}, "revolute"),  # both sensors noisy: the structured prediction
        (1e-4, 0.0, {}, "none"),  # noise-free encoders: the filter the compiled engine runs
        (0.0, 1e-4, {}, "none"),  # noise-free camera: measured worse with the structure
        (1e-4, 1e-4, {"hessian": 0.03, "drift_rate": 0.0}, "none"),  # the user chose a model
        (1e-4, 1e-4, {"drift_rate": 0.02}, "none"),
        (1e-4, 1e-4, {"structure": "none"}, "none"),
        (1e-4, 1e-4, {"drift": 0.001}, "revolute"),  # the drift alone is no choice of model
    ],
)
def test_the_fused_default_structure_follows_the_declared_sensors(
    position_noise: float, joint_noise: float, params: dict, expected: str
) -> None:
    """build_estimator (simulation, runtime and bridge alike) applies default_structure
    unless the scenario's params choose the Jacobian's model; a user's choice conflicting
    with the structure (drift_rate > 0, hessian > 0) is kept, not refused."""
    import dataclasses

    from dmfftc.estimator import build_estimator
    from dmfftc.estimator.fused_defaults import default_structure
    from dmfftc.sensors import SensorConfig

    sensors = SensorConfig(position_noise=position_noise, joint_noise=joint_noise)
    assert default_structure(sensors, params, 3) == expected
    base = get_scenario("paper-B").estimator
    config = dataclasses.replace(base, kind="fused", params=params)
    est = build_estimator(config, sensors, 1e-3, 3)
    inner = getattr(est, "inner", est)
    assert isinstance(inner, FusedEstimator)
    assert inner.structure == (params.get("structure") or expected)

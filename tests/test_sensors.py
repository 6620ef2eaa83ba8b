"""Sensors: encoder and camera noise, camera rate, latency, seeding."""

import math

import numpy as np
import pytest

from dmfftc.errors import ConfigError
from dmfftc.plant.kinematic import KinematicPlant
from dmfftc.robot import jaco2
from dmfftc.sensors import SensedPlant, SensorConfig

THETA0 = np.array([1.596, 2.341, 3.045, -2.498, -1.131, 0.77])
U = np.array([0.1, -0.1, 0.05, 0.2, -0.2, 0.1])
DT = 1e-3


def _record(plant, steps, u=U, dt=DT):
    """(sensed, true) positions and joint angles over ``steps`` gaps, start included."""
    m = plant.reset(THETA0)
    sensed_p, true_p, sensed_q, true_q = (
        [m.position],
        [plant.true_measurement.position],
        [m.theta],
        [plant.true_measurement.theta],
    )
    for _ in range(steps):
        m = plant.step(u, dt)
        sensed_p.append(m.position)
        sensed_q.append(m.theta)
        true_p.append(plant.true_measurement.position)
        true_q.append(plant.true_measurement.theta)
    return tuple(np.array(x) for x in (sensed_p, true_p, sensed_q, true_q))


def test_ideal_sensors_pass_values_through():
    plant = SensedPlant(KinematicPlant(jaco2()))
    assert plant.config.ideal
    sp, tp, sq, tq = _record(plant, 50)
    np.testing.assert_array_equal(sp, tp)
    np.testing.assert_array_equal(sq, tq)


def test_noise_standard_deviations():
    cfg = SensorConfig(joint_noise=2e-3, position_noise=5e-4)
    sp, tp, sq, tq = _record(SensedPlant(KinematicPlant(jaco2()), cfg, seed=3), 20_000)
    joint_err = sq - tq
    pos_err = sp - tp
    np.testing.assert_allclose(joint_err.std(axis=0), 2e-3, rtol=0.05)
    np.testing.assert_allclose(pos_err.std(axis=0), 5e-4, rtol=0.05)
    assert np.all(np.abs(joint_err.mean(axis=0)) < 5 * 2e-3 / math.sqrt(20_000))


def test_camera_rate_holds_samples_between_frames():
    cfg = SensorConfig(position_noise=1e-4, camera_rate=100.0)
    sp, _, _, _ = _record(SensedPlant(KinematicPlant(jaco2()), cfg), 1000)  # 1 s at 1 kHz
    changes = np.flatnonzero(np.any(np.diff(sp, axis=0) != 0, axis=1)) + 1
    assert len(changes) == 100  # frames at 10, 20, ..., 1000 ms (the start one at 0)
    np.testing.assert_array_equal(changes, np.arange(10, 1001, 10))
    assert len(np.unique(sp, axis=0)) == 101


def test_latency_in_seconds_delays_the_true_position():
    cfg = SensorConfig(camera_latency=0.005)
    sp, tp, _, _ = _record(SensedPlant(KinematicPlant(jaco2()), cfg), 200)
    np.testing.assert_array_equal(sp[5:], tp[:-5])
    np.testing.assert_array_equal(sp[:5], np.repeat(tp[:1], 5, axis=0))  # start pose held


def test_latency_with_a_slow_camera():
    cfg = SensorConfig(camera_rate=50.0, camera_latency=0.04)  # frames 20 ms apart, 2 late
    sp, tp, _, _ = _record(SensedPlant(KinematicPlant(jaco2()), cfg), 300)
    for k in range(300):
        frame = math.floor(k / 20) * 20 - 40  # newest frame taken at or before k - 40 ms
        np.testing.assert_array_equal(sp[k], tp[max(frame, 0)])


def test_latency_in_camera_samples():
    cfg = SensorConfig(camera_rate=100.0, camera_latency_samples=3)
    sp, tp, _, _ = _record(SensedPlant(KinematicPlant(jaco2()), cfg), 200)
    for k in range(200):
        frame = (k // 10 - 3) * 10
        np.testing.assert_array_equal(sp[k], tp[max(frame, 0)])


def test_seeding_is_deterministic():
    cfg = SensorConfig(joint_noise=1e-3, position_noise=1e-3, camera_rate=200.0)
    a = _record(SensedPlant(KinematicPlant(jaco2()), cfg, seed=7), 100)
    b = _record(SensedPlant(KinematicPlant(jaco2()), cfg, seed=7), 100)
    c = _record(SensedPlant(KinematicPlant(jaco2()), cfg, seed=8), 100)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0]) and not np.array_equal(a[2], c[2])
    same = SensedPlant(KinematicPlant(jaco2()), cfg, seed=7)
    first, second = _record(same, 100), _record(same, 100)  # reset re-seeds
    np.testing.assert_array_equal(first[2], second[2])


def test_encoder_noise_does_not_depend_on_the_camera():
    cams = (
        SensorConfig(joint_noise=1e-3, position_noise=1e-3),
        SensorConfig(joint_noise=1e-3, position_noise=1e-3, camera_rate=30.0),
    )
    runs = [_record(SensedPlant(KinematicPlant(jaco2()), c, seed=1), 100) for c in cams]
    np.testing.assert_array_equal(runs[0][2], runs[1][2])


def test_faults_reach_the_wrapped_plant():
    plant = SensedPlant(KinematicPlant(jaco2()), SensorConfig(joint_noise=1e-3))
    plant.reset(THETA0)
    locked = np.zeros(6, dtype=bool)
    locked[2] = True
    plant.set_faults(locked, np.full(6, math.inf))
    for _ in range(10):
        plant.step(U, DT)
    assert plant.true_measurement.theta[2] == THETA0[2]
    assert plant.n_joints == 6 and plant.task_dim == 3


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"joint_noise": -1.0}, "joint_noise"),
        ({"position_noise": math.nan}, "position_noise"),
        ({"camera_rate": 0.0}, "camera_rate"),
        ({"camera_rate": -5.0}, "camera_rate"),
        ({"camera_latency": math.inf}, "camera_latency"),
        ({"camera_latency_samples": 1.5}, "camera_latency_samples"),
        ({"camera_latency": 0.01, "camera_latency_samples": 1}, "not both"),
    ],
)
def test_config_is_validated(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        SensorConfig(**kwargs)


def test_config_is_frozen():
    cfg = SensorConfig()
    with pytest.raises(AttributeError):
        cfg.joint_noise = 1.0  # type: ignore[misc]


def test_measurements_carry_their_sample_times():
    """``t`` is the control time; ``position_t`` the time the delivered frame was taken."""
    cfg = SensorConfig(camera_rate=50.0, camera_latency=0.04)  # frames 20 ms apart, 2 late
    plant = SensedPlant(KinematicPlant(jaco2()), cfg)
    m = plant.reset(THETA0)
    assert m.t == 0.0 and m.position_t == 0.0
    for k in range(1, 301):
        m = plant.step(U, DT)
        assert m.t == pytest.approx(k * DT, abs=1e-12)
        frame_ms = max(math.floor(k / 20) * 20 - 40, 0)
        assert m.position_t == pytest.approx(frame_ms * 1e-3, abs=1e-9)
    ideal = KinematicPlant(jaco2()).reset(THETA0)
    assert ideal.t is None and ideal.position_t is None  # no clock: the reader's own


@pytest.mark.parametrize(
    "cfg",
    [
        SensorConfig(camera_rate=30.0, camera_latency_samples=2),
        SensorConfig(camera_rate=50.0, camera_latency=0.01),
        SensorConfig(camera_rate=100.0),
    ],
)
def test_babbling_waits_for_a_frame_taken_after_each_probe(cfg):
    """A slow or late camera answers a probe with a frame older than the probe's end: the
    babbling holds until a newer frame arrives, so J0 is the Jacobian (it was all zeros)."""
    from dmfftc.estimator.babbling import motor_babbling

    robot = jaco2()
    plant = SensedPlant(KinematicPlant(robot), cfg)
    start = plant.reset(THETA0)
    J0, back = motor_babbling(plant, start, DT, 1e-3, np.array(robot.velocity_limit))
    J = robot.jacobian(THETA0)
    # forward differences of 1 mrad: the second-order term, ~1e-3 of the column
    np.testing.assert_allclose(J0[:, :5], J[:, :5], atol=2e-3)
    np.testing.assert_allclose(back.theta, THETA0, atol=1e-12)

"""The full-pose task (m = 6): rotation charts, pose paths, a 7-joint arm with a locked joint."""

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from dmfftc import ConfigError, simulate
from dmfftc.plant import KinematicPlant
from dmfftc.robot import iiwa14
from dmfftc.scenario import get_scenario, load_scenario
from dmfftc.task import (
    PoseTrajectory,
    matrix_from_rotvec,
    rotation_angle,
    rotvec_from_matrix,
)
from dmfftc.trajectory import Circle


@pytest.mark.parametrize("seed", range(5))
def test_rotation_vector_round_trip(seed):
    v = np.random.default_rng(seed).normal(size=3)
    v *= 2.5 / np.linalg.norm(v) * (seed + 1) / 5  # angles up to 2.5 rad
    R = matrix_from_rotvec(v)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(rotvec_from_matrix(R), v, atol=1e-12)
    assert abs(rotation_angle(v, np.zeros(3)) - np.linalg.norm(v)) < 1e-9


def test_rotation_vector_refuses_what_its_kernel_cannot_read():
    """The kernel has no bounds checks: a wrong shape or a NaN is refused before it."""
    for bad in (np.eye(2), np.eye(4), np.full((3, 3), np.nan), np.zeros(9)):
        with pytest.raises(ValueError, match="finite 3×3"):
            rotvec_from_matrix(bad)
    with pytest.raises(ConfigError, match="singular"):
        rotvec_from_matrix(np.diag([1.0, -1.0, -1.0]))  # π about x


def test_pose_path_derivatives_match_finite_differences():
    traj = PoseTrajectory(
        path=Circle(radius=0.03, period=10.0), amplitude=(0.1, -0.05, 0.02), period=7.0
    ).anchored((0.5, 0.1, 0.4))
    h = 1e-6
    for t in np.linspace(0.1, 9.9, 15):
        _, v = traj.evaluate(t)
        fd = (traj.evaluate(t + h)[0] - traj.evaluate(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(v, fd, atol=1e-7)
    p0, _ = traj.evaluate(0.0)
    np.testing.assert_allclose(p0, [0.5, 0.1, 0.4, 0, 0, 0], atol=1e-15)


def test_pose_plant_measures_orientation_relative_to_the_start():
    robot = iiwa14()
    plant = KinematicPlant(robot, task="pose")
    q0 = np.array([0.3, 0.7, -0.2, -1.3, 0.4, 0.9, 0.2])
    m0 = plant.reset(q0)
    assert m0.position.shape == (6,) and np.all(m0.position[3:] == 0.0)
    # turning the last joint (axis z6 through the flange) rotates about that axis only
    m1 = plant.step(np.array([0, 0, 0, 0, 0, 0, 0.5]), 0.1)
    R0 = robot.frames(q0)[-1, :3, :3]
    axis = R0[:, 2]
    np.testing.assert_allclose(m1.position[3:], 0.05 * axis, atol=1e-12)
    np.testing.assert_allclose(m1.position[:3], m0.position[:3], atol=1e-15)


def test_seven_joint_arm_tracks_a_full_pose_with_a_locked_joint():
    res = simulate(get_scenario("iiwa-pose"))
    d = res.to_dict()
    assert d["task"] == "pose"
    assert d["rmse_mm"] <= 0.01
    assert d["orientation_rmse_deg"] is not None and d["orientation_rmse_deg"] <= 0.01
    assert res.J_est.shape[1:] == (6, 7)
    (lock,) = res.locked_motion()
    assert lock["joint"] == 3 and lock["max_motion_rad"] <= 1e-12


def test_task_and_path_must_agree_and_mujoco_is_position_only():
    cfg = get_scenario("iiwa-pose")
    with pytest.raises(ConfigError, match="needs a trajectory of kind"):
        replace(cfg, trajectory=Circle())
    with pytest.raises(ConfigError, match="position task only"):
        simulate(cfg.with_overrides(plant="mujoco", duration=0.01))


def test_pose_scenario_file(tmp_path):
    p = tmp_path / "pose.toml"
    p.write_text("""
task = "pose"
duration = 2.0
theta0 = [0.3, 0.7, -0.2, -1.3, 0.4, 0.9, 0.2]
[robot]
preset = "iiwa14"
[trajectory]
kind = "pose"
amplitude = [0.05, 0.0, 0.0]
period = 4.0
path = { kind = "circle", radius = 0.02, period = 4.0 }
""")
    res = simulate(load_scenario(p))
    assert res.rmse_mm < 0.01 and math.isfinite(res.to_dict()["orientation_rmse_deg"])


def test_per_step_rotation_maps_agree_with_scipy():
    from scipy.spatial.transform import Rotation

    from dmfftc.task import matrix_from_rotvec, rotation_angle, rotvec_from_matrix

    rng = np.random.default_rng(12)
    axes = rng.standard_normal((200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi - 1e-3, 190), [0, 1e-9, 1e-7, 5e-7, 1e-5]])
    angles = np.concatenate([angles, np.pi - np.array([2e-3, 1e-2, 0.1, 0.5, 1.0])])
    vecs = axes * angles[:, None]
    ref = Rotation.from_rotvec(vecs)
    for v, R_ref, v_ref in zip(vecs, ref.as_matrix(), ref.as_rotvec(), strict=True):
        np.testing.assert_allclose(matrix_from_rotvec(v), R_ref, atol=1e-12)
        np.testing.assert_allclose(rotvec_from_matrix(R_ref), v_ref, atol=1e-9)
    for a, b in itertools.pairwise(vecs):
        expected = (Rotation.from_rotvec(a) * Rotation.from_rotvec(b).inv()).magnitude()
        assert rotation_angle(a, b) == pytest.approx(expected, abs=1e-7)


def test_batch_orientation_error_matches_the_per_step_angle():
    from dmfftc.task import rotation_angle

    res = simulate(get_scenario("iiwa-pose").with_overrides(duration=0.3))
    per_step = np.degrees(
        [rotation_angle(a, b) for a, b in zip(res.r_d[:, 3:], res.r_e[:, 3:], strict=True)]
    )
    np.testing.assert_allclose(res.orientation_error_deg, per_step, rtol=1e-7, atol=1e-12)
    assert res.orientation_error_deg.max() > 0  # not a vacuous comparison of zeros

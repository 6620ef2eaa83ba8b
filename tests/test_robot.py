"""Forward kinematics and Jacobians of DH robots: finite differences, the paper's numbers."""

import math

import numpy as np
import pytest

from dmfftc.errors import ConfigError, UnknownNameError
from dmfftc.robot import DHRobot, jaco2, make_robot, random_dh_robot

THETA0 = np.array([1.596, 2.341, 3.045, -2.498, -1.131, 0.77])


def fd_jacobian(robot: DHRobot, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = [
        (robot.position(q + h * e) - robot.position(q - h * e)) / (2 * h) for e in np.eye(robot.n)
    ]
    return np.array(cols).T


def test_jaco2_start_position_matches_the_paper_init_pos():
    # NOTES.md: at θ(0) the end-effector sits at about [0.2477, -0.4612, 0.3553] m
    np.testing.assert_allclose(jaco2().position(THETA0), [0.2477, -0.4612, 0.3553], atol=1e-4)


def test_jaco2_table_has_the_papers_alpha4_and_d6():
    r = jaco2()
    assert abs(r.alpha[3] - 1.047) < 1e-3
    assert abs(r.d[5] - (-0.1729)) < 1e-4


@pytest.mark.parametrize("seed", range(5))
def test_jacobian_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    for robot in (jaco2(), random_dh_robot(seed, n=7)):
        q = rng.uniform(-math.pi, math.pi, robot.n)
        np.testing.assert_allclose(robot.jacobian(q), fd_jacobian(robot, q), atol=1e-8)


def test_joint_signs_and_offsets_enter_the_jacobian():
    base = random_dh_robot(3, n=5)
    flipped = base.with_changes(sign=(-1.0, 1.0, -1.0, 1.0, 1.0))
    q = np.linspace(-1, 1, 5)
    # θ = s q + o: flipping a sign is the same as negating that coordinate
    q2 = q * np.array(flipped.sign)
    np.testing.assert_allclose(flipped.position(q2), base.position(q), atol=1e-14)
    np.testing.assert_allclose(flipped.jacobian(q), fd_jacobian(flipped, q), atol=1e-8)


def test_jaco2_joint6_does_not_move_the_end_effector():
    # NOTES.md: joint 6 rotates about an axis through the end-effector point
    J = jaco2().jacobian(THETA0)
    assert np.abs(J[:, 5]).max() < 1e-15


def test_frames_end_at_the_end_effector():
    r = jaco2()
    np.testing.assert_allclose(r.frames(THETA0)[-1, :3, 3], r.position(THETA0), atol=1e-15)
    assert r.joint_positions(THETA0).shape == (7, 3)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"a": (0.1, 0.2), "alpha": (0.0,), "d": (0.0, 0.0)}, "robot.alpha"),
        ({"a": (0.1,), "alpha": (0.0,), "d": (math.nan,)}, "robot.d"),
        ({"a": (0.1,), "alpha": (0.0,), "d": (0.0,), "sign": (2.0,)}, "robot.sign"),
        (
            {"a": (0.1,), "alpha": (0.0,), "d": (0.0,), "lower": (1.0,), "upper": (0.0,)},
            "robot.lower/upper",
        ),
        (
            {"a": (0.1,), "alpha": (0.0,), "d": (0.0,), "velocity_limit": (0.0,)},
            "robot.velocity_limit",
        ),
    ],
)
def test_bad_tables_name_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field.replace("/", ".")):
        DHRobot(name="bad", **kwargs)


def test_unknown_preset_lists_valid_names():
    with pytest.raises(UnknownNameError, match="jaco2"):
        make_robot("puma")

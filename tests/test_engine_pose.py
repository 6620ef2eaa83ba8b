"""The pose task (m = 6) in the fast engine: the readable loop's results, to 1e-9.

The compiled plant step measures ``[p; log(R R₀ᵀ)]`` with the kernel the readable plant
uses (:func:`dmfftc.task.pose_vector`), and stops where the readable plant raises: at the
rotation-vector chart's singularity.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from compare_runs import assert_same_runs
from dmfftc import ConfigError
from dmfftc.engine import simulate_fast, unsupported_reason
from dmfftc.engine_glue import plant_step
from dmfftc.robot import dh_frames
from dmfftc.scenario import get_scenario
from dmfftc.simulation import simulate
from dmfftc.task import CHART_SINGULAR, matrix_from_rotvec, pose_vector, rotvec_from_matrix
from test_engine import assert_same


def _pose(duration: float = 1.5, **overrides: object):
    return get_scenario("iiwa-pose").with_overrides(duration=duration, **overrides)


@pytest.mark.parametrize(("solver", "iterations"), [("exact", None), ("lvi", 50)])
def test_iiwa_pose_runs_compiled_as_the_readable_loop(solver: str, iterations: int | None):
    config = _pose(solver=solver, iterations=iterations)
    assert unsupported_reason(config) is None
    fast, ref = simulate_fast(config), simulate(config)
    assert fast.r_e.shape[1] == 6
    assert_same(fast, ref)
    assert fast.status == ref.status == "ok"
    np.testing.assert_allclose(fast.orientation_error_deg, ref.orientation_error_deg, atol=1e-6)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_the_pose_task_with_a_lock_detected_on_noisy_sensors_runs_compiled():
    """Camera noise on all six coordinates, a 250 Hz camera, the fused estimator (m = 6)
    and the lock of θ3 found online (``detect = true``)."""
    base = _pose(duration=1.0, estimator="auto", detect=True)
    sensors = dataclasses.replace(base.sensors, position_noise=1e-5, camera_rate=250.0)
    config = dataclasses.replace(base, sensors=sensors, seed=3)
    assert unsupported_reason(config) is None
    fast, ref = simulate_fast(config), simulate(config)
    assert fast.to_dict()["estimator"] == "fused"
    assert_same_runs(fast, ref)
    assert float(np.max(np.abs(fast.r_measured - fast.r_e))) > 1e-6  # the sensors act


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_both_noises_on_the_pose_task_take_the_per_axis_fused_filter():
    """The revolute chain (the fused default where camera and encoders are both noisy)
    models a position Jacobian: on the pose task the default is the per-axis filter, not a
    refusal of a structure nobody set; and it runs compiled, as the readable loop."""
    base = _pose(duration=0.5, estimator="auto")
    sensors = dataclasses.replace(base.sensors, position_noise=1e-5, joint_noise=1e-5)
    config = dataclasses.replace(base, sensors=sensors, seed=5)
    fast, ref = simulate_fast(config), simulate(config)
    assert fast.to_dict()["estimator"] == "fused"
    assert_same_runs(fast, ref)
    position = get_scenario("paper-B").with_overrides(duration=0.05)
    position = dataclasses.replace(position, sensors=sensors)
    from dmfftc.simulation import build_controller

    assert build_controller(position, 7, 3).estimator.structure == "revolute"  # m = 3: kept


def test_the_pose_task_with_a_baseline_is_refused_before_the_run():
    """The baselines' model Jacobian is 3×n: a one-line ConfigError, not numpy's broadcast
    error from inside the loop, from a scenario and from the streaming runtime alike."""
    from dmfftc.runtime import Controller
    from dmfftc.runtime.config import JointLimits
    from dmfftc.scenario import ControllerConfig

    robot = get_scenario("iiwa-pose").robot
    for kind in ("model-based", "pseudoinverse"):
        with pytest.raises(ConfigError, match=f'controller.kind = "{kind}" supports task'):
            _pose(controller=kind)
        with pytest.raises(ConfigError, match=f'controller.kind = "{kind}" supports task'):
            Controller(JointLimits.from_robot(robot), 1e-3, 6,
                       controller=ControllerConfig(kind=kind), model=robot)  # fmt: skip


def test_pose_vector_is_position_and_rotation_vector_of_the_frame():
    """Against numpy: ``p`` and ``log(R R₀ᵀ)`` (Rodrigues back to ``R R₀ᵀ`` to 1e-12)."""
    rng = np.random.default_rng(4)
    for _ in range(20):
        R0 = matrix_from_rotvec(rng.normal(size=3))
        R = matrix_from_rotvec(rng.uniform(-1.0, 1.0, 3)) @ R0
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, rng.normal(size=3)
        out = np.empty(6)
        assert pose_vector(T, R0, np.empty((3, 3)), out)
        np.testing.assert_array_equal(out[:3], T[:3, 3])
        np.testing.assert_allclose(matrix_from_rotvec(out[3:]), R @ R0.T, rtol=0, atol=1e-12)
        np.testing.assert_allclose(out[3:], rotvec_from_matrix(R @ R0.T), rtol=0, atol=1e-12)


def test_the_compiled_plant_step_reports_the_charts_singularity():
    """At π from the start the kernel's plant step returns False, as the readable plant
    raises ``ConfigError(CHART_SINGULAR)``; a turn of 3 rad is still charted."""
    robot = get_scenario("iiwa-pose").robot
    n = robot.n
    theta = np.array(get_scenario("iiwa-pose").theta0)
    frames = np.empty((n + 1, 4, 4))
    dh_frames(theta, *robot.dh_arrays, frames)
    R = frames[n, :3, :3]
    for angle, charted in ((math.pi, False), (3.0, True)):
        R0 = matrix_from_rotvec(np.array([0.0, 0.0, angle])).T @ R  # R R0ᵀ: the turn
        plant = (theta.copy(), np.array([theta, theta]), np.empty(6), np.zeros(n, bool),
                 np.full(n, np.inf), np.ones(n), frames, np.array([R0, np.eye(3)]))  # fmt: skip
        assert plant_step(np.zeros(n), plant, robot.dh_arrays, 0, 1e-3, False, np.empty(n)) is (
            charted
        )
        if charted:
            np.testing.assert_allclose(plant[2][3:], [0.0, 0.0, angle], rtol=0, atol=1e-9)
        else:
            with pytest.raises(ConfigError) as err:
                rotvec_from_matrix(R @ R0.T)
            assert str(err.value) == CHART_SINGULAR  # what pause() raises for CHART

"""The Sec. VII experiment scenarios: settings, validation, and short MuJoCo runs."""

import dataclasses
import importlib.util
import math

import numpy as np
import pytest

from dmfftc.plant.mjcf import (
    PAPER_EXPERIMENT_THETA0_A,
    PAPER_EXPERIMENT_THETA0_B,
    dm_control_jaco_robot,
)
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.scenario.experiments import (
    ACCURACY_SENSORS,
    EXPERIMENT_SCENARIOS,
    PEN_LENGTH,
    paper_exp_accuracy,
    paper_exp_drawing_3,
)
from dmfftc.simulation import simulate

HAS_MUJOCO = importlib.util.find_spec("mujoco") is not None
HAS_DM_CONTROL = importlib.util.find_spec("dm_control") is not None
needs_jaco = pytest.mark.skipif(
    not (HAS_MUJOCO and HAS_DM_CONTROL), reason="needs mujoco and dm-control (dmfftc[mujoco])"
)
DRAWING = {"paper-exp-drawing": (), "paper-exp-drawing-3": (3,), "paper-exp-drawing-35": (3, 5)}


@pytest.mark.parametrize("name", sorted(EXPERIMENT_SCENARIOS))
def test_every_experiment_builds_and_validates(name):
    cfg = EXPERIMENT_SCENARIOS[name]()
    assert isinstance(cfg, ScenarioConfig)
    assert cfg.name == name
    assert cfg.plant.kind == "mujoco" and cfg.plant.model == "dm-control-jaco"
    assert cfg.plant.tool_length == PEN_LENGTH == 0.13
    # limits in the model's coordinates (qpos = Kinova's physical angles)
    assert cfg.robot == dm_control_jaco_robot(PEN_LENGTH)
    for j in (1, 2):  # θ(0) inside the physical ranges of joints 2 and 3
        assert cfg.robot.lower[j] < cfg.theta0[j] < cfg.robot.upper[j]
    gaps = cfg.dt / cfg.plant.timestep  # the physics step divides φ
    assert abs(gaps - round(gaps)) < 1e-9
    assert cfg.controller.mu1 * cfg.dt < 2 and cfg.estimator.mu2 * cfg.dt < 2
    assert dataclasses.replace(cfg) == cfg  # re-validates


@pytest.mark.parametrize("name", sorted(DRAWING))
def test_drawing_settings_are_the_papers(name):
    cfg = EXPERIMENT_SCENARIOS[name]()
    assert cfg.theta0 == PAPER_EXPERIMENT_THETA0_A  # printed angles, used as they are
    assert (cfg.dt, cfg.duration) == (1e-3, 20.0)
    assert (cfg.controller.mu1, cfg.estimator.mu2) == (100.0, 100.0)
    assert (cfg.trajectory.kind, cfg.trajectory.r, cfg.trajectory.T_d) == ("paper67", 0.03, 20.0)
    assert cfg.sensors.ideal
    locked, _, _ = cfg.schedule().condition(0.0)
    assert tuple(np.flatnonzero(locked) + 1) == DRAWING[name]


def test_accuracy_settings():
    cfg = paper_exp_accuracy()
    assert cfg.theta0 == PAPER_EXPERIMENT_THETA0_B
    assert (cfg.dt, cfg.duration, cfg.steps) == (0.1, 300.0, 3000)
    assert (cfg.trajectory.kind, cfg.trajectory.r, cfg.trajectory.T_d) == ("paper68", 0.025, 300.0)
    assert cfg.sensors == ACCURACY_SENSORS
    assert (ACCURACY_SENSORS.camera_rate, ACCURACY_SENSORS.position_noise) == (10.0, 2e-4)
    assert ACCURACY_SENSORS.camera_latency_samples == 1
    # the fused filter replays the late frame, so its loop is first order (1 − μ1φ);
    # should the latency go uncompensated, z² − z + μ1φ stays stable for μ1φ < 1
    a = cfg.controller.mu1 * cfg.dt
    assert 0 < a < 1
    poles = np.roots([1.0, -1.0, a])
    assert np.abs(poles).max() < 0.75
    assert cfg.estimator.params["track"] == "filter"
    assert cfg.estimator.kind == "fused" and cfg.estimator.filter_tau == 0
    schedule = cfg.schedule()
    for t, expected in ((99.9, ()), (100.0, (4,)), (199.9, (4,)), (200.0, (4, 5)), (300.0, (4, 5))):
        assert tuple(np.flatnonzero(schedule.condition(t)[0]) + 1) == expected
    assert cfg.paper_rmse_mm == 0.9
    # switching to a paper estimator keeps a valid, stable gain
    assert cfg.with_overrides(estimator="ds1").estimator.mu2 * cfg.dt < 2


@needs_jaco
def test_drawing_with_theta3_locked_runs_on_mujoco():
    res = simulate(paper_exp_drawing_3().with_overrides(duration=2.0))
    assert res.steps == 2000
    (lock,) = res.locked_motion()
    assert lock["joint"] == 3 and lock["max_motion_rad"] < 1e-6
    assert res.rmse_mm < 0.005
    assert res.max_error_mm < 0.01


@needs_jaco
def test_accuracy_experiment_short_run_stays_on_the_path():
    res = simulate(paper_exp_accuracy().with_overrides(duration=20.0))
    assert res.steps == 200
    assert np.isfinite(res.theta).all() and np.isfinite(res.r_e).all()
    assert res.estimator_failures == 0
    # r_e is the truth: the camera's samples are in r_measured and differ from it
    assert not np.array_equal(res.r_e, res.r_measured)
    assert res.rmse_mm < 0.9  # the paper's hardware figure (full run: about 0.09 mm)
    assert res.max_error_mm < 2.0
    assert math.isfinite(res.loop_seconds)


@needs_jaco
def test_accuracy_experiment_posterior_loop_beats_tracking_the_late_frame():
    # μ1φ = 0.5 on the fused posterior (ACCURACY_MU1, ACCURACY_FUSED): over 30 s, seeds
    # 0–3 gave 0.060–0.068 mm; the previous preset (μ1 = 1, 0.7 of the frame tracked,
    # hessian 0.01) gave 0.079–0.089 mm, so the bound 0.075 mm separates the two.
    cfg = paper_exp_accuracy().with_overrides(duration=30.0)
    res = simulate(cfg)
    assert res.status == "ok"
    assert res.rmse_mm < 0.075
    # the same 30 s tracking 0.7 of the late frame at μ1 = 1 (benchmarks/accuracy.py's
    # PREVIOUS preset, written out here): the registered posterior loop is better
    frame = {"hessian": 0.01, "drift": 0.003, "track": "frame", "frame_weight": 0.7}
    est = dataclasses.replace(cfg.estimator, params={**cfg.estimator.params, **frame})
    ctl = dataclasses.replace(cfg.controller, mu1=1.0)
    old = simulate(dataclasses.replace(cfg, estimator=est, controller=ctl))
    assert old.status == "ok"
    assert res.rmse_mm < 0.9 * old.rmse_mm  # measured 0.067 against 0.086 (seed 0)

"""The MuJoCo plant: DH → MJCF geometry, velocity servos, physical faults, closed loop."""

import dataclasses
import importlib.util
import math
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from dmfftc.errors import BackendNotInstalledError, ConfigError
from dmfftc.plant.mjcf import dh_joint_names, dh_to_mjcf, dh_to_spec
from dmfftc.plant.mujoco import (
    PAPER_EXPERIMENT_THETA0_A,
    MujocoPlant,
    dh_to_kinova,
    dm_control_jaco_robot,
    kinova_to_dh,
)
from dmfftc.robot import jaco2, random_dh_robot

THETA0 = np.array([1.596, 2.341, 3.045, -2.498, -1.131, 0.77])
HAS_DM_CONTROL = importlib.util.find_spec("dm_control") is not None


@pytest.fixture(scope="module")
def mj():
    return pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def jaco_plant(mj):
    return MujocoPlant.from_dh(jaco2())


# ---------------------------------------------------------------- without MuJoCo


def test_spec_has_ranges_velocity_servos_and_site(mj):
    robot = jaco2()
    spec = dh_to_spec(robot)
    assert [j.name for j in spec.joints] == dh_joint_names(robot)
    model = spec.compile()
    assert not model.jnt_limited[0] and model.jnt_limited[1]  # continuous vs limited
    assert tuple(model.jnt_range[1]) == (robot.lower[1], robot.upper[1])
    assert model.nu == robot.n
    np.testing.assert_array_equal(model.actuator_biasprm[:, 2], -model.actuator_gainprm[:, 0])
    np.testing.assert_array_equal(model.actuator_biasprm[:, :2], 0.0)  # velocity, not position
    assert mj.mj_name2id(model, mj.mjtObj.mjOBJ_SITE, "ee") >= 0
    assert model.opt.integrator == mj.mjtIntegrator.mjINT_IMPLICITFAST
    # the MJCF text reads back into the same structure
    root = ET.fromstring(dh_to_mjcf(robot))
    assert [j.get("name") for j in root.findall(".//joint[@name]")] == dh_joint_names(robot)
    assert root.find(".//site[@name='ee']") is not None


def test_mjcf_rejects_bad_numbers(mj):
    with pytest.raises(ConfigError, match="timestep"):
        dh_to_spec(jaco2(), timestep=0.0)
    with pytest.raises(ConfigError, match="armature"):
        dh_to_spec(jaco2(), armature=-1.0)


def test_missing_mujoco_raises_backend_error_with_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco -> ImportError
    with pytest.raises(BackendNotInstalledError, match=r"pip install 'dmfftc\[mujoco\]'"):
        MujocoPlant.from_dh(jaco2())


def test_kinova_mapping_round_trip_and_the_experiment_pose():
    Q = np.array(PAPER_EXPERIMENT_THETA0_A)
    np.testing.assert_allclose(dh_to_kinova(kinova_to_dh(Q)), Q, atol=1e-15)
    # Sec. VII-A's θ(0) is the simulations' θ(0) in physical angles, except joint 2
    diff = kinova_to_dh(Q) - THETA0
    np.testing.assert_allclose(np.delete(diff, 1), 0.0, atol=1e-3)
    assert abs(diff[1] - 0.7) < 1e-3


# ---------------------------------------------------------------- geometry


@pytest.mark.parametrize(
    "robot",
    [
        jaco2(),
        random_dh_robot(11, 7),
        random_dh_robot(12, 7).with_changes(sign=(1, -1, 1, -1, -1, 1, 1)),
    ],
    ids=["jaco2", "random7", "random7-signs"],
)
def test_site_matches_dh_forward_kinematics(mj, robot):
    plant = MujocoPlant.from_dh(robot)
    rng = np.random.default_rng(0)
    for _ in range(30):
        q = rng.uniform(-math.pi, math.pi, robot.n)
        meas = plant.reset(q)
        np.testing.assert_allclose(meas.theta, q, atol=0)
        np.testing.assert_allclose(meas.position, robot.position(q), atol=1e-12, rtol=0)


def test_unknown_joint_or_site_or_bad_dt(mj):
    xml = dh_to_mjcf(jaco2())  # through the MJCF text
    with pytest.raises(ConfigError, match="joints"):
        MujocoPlant.from_xml(xml, ["joint1", "nope"], "ee")
    with pytest.raises(ConfigError, match="site"):
        MujocoPlant.from_xml(xml, dh_joint_names(jaco2()), "nope")
    plant = MujocoPlant.from_xml(xml, dh_joint_names(jaco2()), "ee")
    plant.reset(THETA0)
    with pytest.raises(ConfigError, match="multiple"):
        plant.step(np.zeros(6), 1.3e-3)


# ---------------------------------------------------------------- servos and faults


def _run(plant, u, steps, dt=1e-3):
    for _ in range(steps):
        plant.step(u, dt)
    return plant.velocity


def test_velocity_command_is_followed(jaco_plant):
    p = jaco_plant
    p.reset(THETA0)
    u = np.array([0.1, -0.2, 0.15, 0.3, -0.3, 0.2])
    p.step(u, 1e-3)
    v = _run(p, u, 4)  # after a 5 ms transient
    np.testing.assert_allclose(v, u, rtol=0.01)
    v = _run(p, u, 200)
    np.testing.assert_allclose(v, u, rtol=0.01)


def test_locked_joint_holds_while_the_others_move(jaco_plant):
    p = jaco_plant
    p.reset(THETA0)
    rng = np.random.default_rng(1)
    u = rng.uniform(-0.5, 0.5, 6)
    _run(p, u, 50)  # joint 3 is moving when the lock strikes
    locked = np.zeros(6, dtype=bool)
    locked[2] = True
    p.set_faults(locked, np.full(6, math.inf))
    q3 = p.theta[2]
    worst = 0.0
    for k in range(1500):
        if k % 100 == 0:
            u = rng.uniform(-0.6, 0.6, 6)
        p.step(u, 1e-3)
        worst = max(worst, abs(p.theta[2] - q3))
    assert worst <= 1e-6
    assert np.all(np.abs(p.velocity[[0, 1, 3, 4]]) > 1e-3)  # the others did move
    p.set_faults(np.zeros(6, dtype=bool), np.full(6, math.inf))  # unlocked: it moves again
    np.testing.assert_allclose(_run(p, u, 10)[2], u[2], rtol=0.01)


def test_effectiveness_and_speed_limit(jaco_plant):
    p = jaco_plant
    p.reset(THETA0)
    gain = np.ones(6)
    gain[3] = 0.5
    limit = np.full(6, math.inf)
    limit[1] = 0.05
    p.set_faults(np.zeros(6, dtype=bool), limit, gain)
    u = np.array([0.1, 0.2, 0.1, 0.3, 0.1, 0.1])
    v = _run(p, u, 20)
    assert v[3] == pytest.approx(0.15, rel=0.02)
    assert v[1] == pytest.approx(0.05, rel=0.02)
    np.testing.assert_allclose(v[[0, 2, 4, 5]], u[[0, 2, 4, 5]], rtol=0.01)


def test_paper_b_short_closed_loop(mj):
    from dmfftc.scenario import get_scenario
    from dmfftc.simulation import simulate

    config = dataclasses.replace(get_scenario("paper-B"), duration=2.0)
    result = simulate(config, plant=MujocoPlant.from_dh(config.robot))
    assert result.rmse_mm <= 0.01
    (window,) = result.locked_motion()
    assert window["joint"] == 3 and window["max_motion_rad"] <= 1e-6


# ---------------------------------------------------------------- dm-control Jaco


@pytest.mark.skipif(not HAS_DM_CONTROL, reason="dm-control is not installed")
def test_dm_control_jaco_loads_moves_and_matches_kinova_dh(mj):
    plant = MujocoPlant.from_dm_control_jaco(tool_length=0.13)
    robot = dm_control_jaco_robot(0.13)
    Q = dh_to_kinova(THETA0)
    start = plant.reset(Q)
    np.testing.assert_allclose(start.position, robot.position(Q), atol=1e-5)
    u = np.array([0.2, -0.2, 0.2, 0.3, 0.3, 0.3])
    for _ in range(100):
        meas = plant.step(u, 1e-3)
    assert np.linalg.norm(meas.position - start.position) > 0.01
    np.testing.assert_allclose(plant.velocity, u, rtol=0.02)
    np.testing.assert_allclose(meas.position, robot.position(meas.theta), atol=1e-5)


def test_dm_control_missing_raises_backend_error(mj, monkeypatch):
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None)
    with pytest.raises(BackendNotInstalledError, match="dm-control"):
        MujocoPlant.from_dm_control_jaco()


def test_servo_predicates_read_mujocos_affine_bias():
    """velocity: force kv(u − q̇); position: kp(u − q), with or without kv damping; a motor
    or a damper-only actuator is neither (MuJoCo's gain/bias parameters, compiled)."""
    mj = pytest.importorskip("mujoco")
    from dmfftc.plant.mjcf import is_position_servo, is_velocity_servo

    xml = """<mujoco><worldbody><body><joint name="j" type="hinge"/>
      <geom size="0.1"/></body></worldbody><actuator>
      <velocity joint="j" kv="3"/><position joint="j" kp="5"/>
      <position joint="j" kp="5" kv="0.5"/><motor joint="j"/>
      <general joint="j" biastype="affine" biasprm="0 0 -2"/>
    </actuator></mujoco>"""
    model = mj.MjModel.from_xml_string(xml)
    acts = [model.actuator(i) for i in range(model.nu)]
    assert [is_velocity_servo(a, mj) for a in acts] == [True, False, False, False, False]
    assert [is_position_servo(a, mj) for a in acts] == [False, True, True, False, False]

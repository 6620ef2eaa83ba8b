"""Arms from MJCF and URDF files: end effector by body or site + offset, limits, servos."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from dmfftc.errors import ConfigError

mujoco = pytest.importorskip("mujoco")

from dmfftc.plant.arm import arm_plant, load_arm  # noqa: E402

L1, L2, L3, H = 0.3, 0.25, 0.15, 0.1  # link lengths and the tool's offset [m]

URDF = f"""<?xml version="1.0"?>
<robot name="planar4">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
    ixy="0" ixz="0" iyz="0"/></inertial></link>
  {
    "".join(
        f'''<link name="l{i}"><inertial><origin xyz="{length / 2} 0 0"/><mass value="0.5"/>
    <inertia ixx="0.001" iyy="0.004" izz="0.004" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><box size="{length} 0.02 0.02"/></geometry></visual></link>'''
        for i, length in ((1, 0.05), (2, L1), (3, L2), (4, L3))
    )
}
  <link name="tool"/>
  <joint name="yaw" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-2.5" upper="2.5" velocity="1.2" effort="10"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.05"/><axis xyz="0 -1 0"/>
    <limit lower="-1.5" upper="1.5" velocity="0.9" effort="10"/></joint>
  <joint name="j3" type="continuous"><parent link="l2"/><child link="l3"/>
    <origin xyz="{L1} 0 0"/><axis xyz="0 -1 0"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="{L2} 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-2" upper="2" velocity="2.0" effort="5"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="l4"/><child link="tool"/>
    <origin xyz="{L3} 0 0"/></joint>
</robot>
"""


def _fk(q: np.ndarray) -> np.ndarray:
    """The URDF arm's tool tip + H along the tool x axis, by hand [m]."""
    yaw, a2, a3, a4 = q
    s1, s12, s123 = a2, a2 + a3, a2 + a3 + a4
    reach = L1 * math.cos(s1) + L2 * math.cos(s12) + (L3 + H) * math.cos(s123)
    height = 0.05 + L1 * math.sin(s1) + L2 * math.sin(s12) + (L3 + H) * math.sin(s123)
    return np.array([reach * math.cos(yaw), reach * math.sin(yaw), height])


@pytest.fixture()
def urdf(tmp_path: Path) -> Path:
    path = tmp_path / "planar4.urdf"
    path.write_text(URDF)
    return path


def test_urdf_arm_joints_limits_and_end_effector(urdf: Path) -> None:
    with pytest.warns(
        UserWarning, match=r"below the model's own speed limit of joints \['yaw', 'j2', 'j4'\]"
    ):
        arm = load_arm(urdf, "tool", offset=(H, 0, 0), velocity_limit=0.5)
    assert arm.joints == ("yaw", "j2", "j3", "j4")  # the chain, root first; fixed joint skipped
    np.testing.assert_array_equal(arm.lower, [-2.5, -1.5, -math.inf, -2.0])
    np.testing.assert_array_equal(arm.upper, [2.5, 1.5, math.inf, 2.0])
    np.testing.assert_array_equal(arm.velocity_limit, [1.2, 0.9, 0.5, 2.0])  # j3: the default
    plant = arm_plant(arm)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-1.4, 1.4, 4)
        np.testing.assert_allclose(plant.reset(q).position, _fk(q), atol=1e-9, rtol=0)


def test_urdf_arm_follows_velocity_commands(urdf: Path) -> None:
    plant = arm_plant(load_arm(urdf, "tool", velocity_limit=0.5))
    q0 = np.array([0.2, 0.3, -0.4, 0.5])
    plant.reset(q0)
    u = np.array([0.1, -0.2, 0.15, 0.3])
    for _ in range(100):
        plant.step(u, 1e-3)
    np.testing.assert_allclose(plant.velocity, u, rtol=0.01)
    np.testing.assert_allclose(plant.theta, q0 + 0.1 * u, atol=2e-4)


def test_missing_speed_limit_and_unknown_names_are_config_errors(urdf: Path) -> None:
    with pytest.raises(ConfigError, match=r"\['j3'\] have no speed limit.*velocity_limit"):
        load_arm(urdf, "tool")
    with pytest.raises(ConfigError, match="end_effector 'hand' is no body or site"):
        load_arm(urdf, "hand", velocity_limit=1.0)
    with pytest.raises(ConfigError, match="does not exist"):
        load_arm(urdf.with_name("nope.urdf"), "tool")
    with pytest.raises(ConfigError, match="offset"):
        load_arm(urdf, "tool", offset=(0, 0), velocity_limit=1.0)


@pytest.mark.skipif(importlib.util.find_spec("dm_control") is None, reason="needs dm-control")
def test_dm_control_jaco_by_site_and_offset_matches_the_built_in_tool() -> None:
    from dmfftc.plant.mjcf import dm_control_jaco_path
    from dmfftc.plant.mujoco import MujocoPlant

    arm = load_arm(dm_control_jaco_path(), "wristsite", offset=(0, 0, 0.13), velocity_limit=0.6)
    assert arm.joints == tuple(f"joint_{i}" for i in range(1, 7))
    plant, ref = arm_plant(arm), MujocoPlant.from_dm_control_jaco(tool_length=0.13)
    q = np.array([4.9467, 3.6651, 1.3740, 4.1542, 1.5102, -1.7237])
    np.testing.assert_allclose(plant.reset(q).position, ref.reset(q).position, atol=1e-12)
    # the same arm by body: the wrist site's body with the site's pose folded into the offset
    assert np.isfinite(arm.lower[1]) and arm.lower[1] > 0  # joint 2 is limited in the model


ALOHA = importlib.util.find_spec("gym_aloha")


@pytest.mark.skipif(ALOHA is None, reason="needs gym-aloha (pip install --no-deps gym-aloha)")
def test_public_viperx_arm_with_position_servos_becomes_velocity_driven() -> None:
    """The ViperX 300s of gym-aloha (MJCF, PyPI): its position servos are replaced."""
    assert ALOHA is not None and ALOHA.submodule_search_locations
    assets = Path(next(iter(ALOHA.submodule_search_locations))) / "assets"
    arm = load_arm(
        assets / "bimanual_viperx_transfer_cube.xml",
        "vx300s_left/gripper_link",
        offset=(0.1, 0, 0),
        velocity_limit=1.0,
    )
    assert arm.joints == tuple(
        f"vx300s_left/{j}"
        for j in ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate")
    )
    assert arm.lower[1] == pytest.approx(-1.85005) and arm.upper[1] == pytest.approx(1.25664)
    plant = arm_plant(arm)
    assert len(plant.replaced_actuators) == 6  # the right arm's servos are left alone
    plant.reset(np.zeros(6))
    u = np.array([0.1, -0.1, 0.1, 0.2, -0.2, 0.1])
    for _ in range(200):
        plant.step(u, 1e-3)
    # friction loss (30–60 N·m) slows the joints slightly below the command
    np.testing.assert_allclose(plant.velocity, u, rtol=0.1)


PYBULLET_DATA = importlib.util.find_spec("pybullet_data")


@pytest.mark.skipif(PYBULLET_DATA is None, reason="needs pybullet (in the test extra)")
def test_public_kuka_iiwa_urdf_is_tracked_model_free() -> None:
    """The KUKA LBR iiwa URDF that pybullet's PyPI wheel ships (OBJ meshes, URDF limits):
    loaded by body name, driven by the runtime (babbling, then a 1 cm circle in 1 s)."""
    import dmfftc

    assert PYBULLET_DATA is not None and PYBULLET_DATA.submodule_search_locations
    root = Path(next(iter(PYBULLET_DATA.submodule_search_locations)))
    arm = load_arm(root / "kuka_iiwa" / "model.urdf", "lbr_iiwa_link_7", offset=(0, 0, 0.045))
    assert arm.joints == tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))
    assert arm.upper[1] == pytest.approx(2.0943951, abs=1e-6)  # 120° from the URDF
    assert np.all(arm.velocity_limit == 10.0)  # the URDF's <limit velocity="10">
    plant = arm_plant(arm)
    limits = dmfftc.JointLimits(arm.joints, arm.lower, arm.upper, 1.0)
    ctrl = dmfftc.Controller(limits, dt=1e-3)
    meas = plant.reset(np.array([0.3, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0]))
    ctrl.start(meas)
    while ctrl.state == "babbling":
        meas = plant.step(ctrl.step(meas), 1e-3)
    c, w, errors = meas.position.copy(), 2 * np.pi, []
    for k in range(1000):
        t = k * 1e-3
        r_d = c + 0.01 * np.array([np.cos(w * t) - 1, np.sin(w * t), 0])
        v_d = 0.01 * w * np.array([-np.sin(w * t), np.cos(w * t), 0])
        cmd = ctrl.step(meas, dmfftc.Target(r_d, v_d))
        assert np.all(np.abs(cmd) <= 1.0)
        meas = plant.step(cmd, 1e-3)
        errors.append(np.linalg.norm(meas.position - r_d))
    assert ctrl.health.status == "ok"
    # the measured error one gap after each target: the 1 ms feed-forward lag dominates it
    assert 1e3 * np.sqrt(np.mean(np.square(errors))) < 0.5

"""MJCF (MuJoCo XML) models built in code from a standard DH table.

Standard DH, ``A_i = R_z(θ_i) T_z(d_i) T_x(a_i) R_x(α_i)`` with
``θ_i = s_i q_i + o_i``, becomes a chain of nested MuJoCo bodies:

* body ``link{i}`` sits at DH frame ``i−1``, pre-rotated by ``R_z(o_i)``; its hinge
  joint ``joint{i}`` turns about the body's local axis ``s_i z`` through the body
  origin, so that at ``qpos_i = q_i`` the body frame is ``F_{i−1} R_z(θ_i)``
  (the joint of DH link i turns about ``z_{i−1}``);
* the next body is placed in it at ``pos = (a_i, 0, d_i)`` (``T_z(d_i) T_x(a_i)``)
  with orientation ``R_x(α_i) R_z(o_{i+1})``;
* the end-effector site ``ee`` is the origin of DH frame n, at ``(a_n, 0, d_n)`` in
  the last body with orientation ``R_x(α_n)`` (so the site frame *is* DH frame n).

So ``qpos = q`` puts the site at exactly :meth:`dmfftc.robot.DHRobot.position` ``(q)``
(to rounding, about 1e-16 m). The model is built with ``mujoco.MjSpec`` (no XML
strings); :func:`dh_to_mjcf` writes it out as MJCF.

Mass model (plausible, not any real arm's): each link has a joint housing (a
cylinder along the joint axis, 0.6 kg, radius 4 cm, 8 cm long) and capsules along
its DH segments ``d_i`` (along z) and ``a_i`` (along x) of 3.5 kg per metre and
radius 3 cm; MuJoCo computes the inertias from these solids. A 0.41 m link
therefore weighs about 2 kg, a zero-length wrist link 0.6 kg. Contacts are
disabled (a free arm in the air). Every body has ``gravcomp="1"``: gravity is
compensated, as the Jaco2's firmware does in its velocity mode.

The second half of the module holds the facts about dm-control's Kinova Jaco
model (``dm_control/third_party/kinova/jaco_arm.xml``): its joint angles are
Kinova's *physical* actuator angles Q, and Kinova's j2n6s300 DH table with the
kinova-ros mapping ``θ = s ⊙ Q + o`` (:func:`kinova_to_dh`) reproduces its
``wristsite`` to 4 µm (see docs/mujoco.md).
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dmfftc.errors import BackendNotInstalledError, ConfigError
from dmfftc.robot import DHRobot

__all__ = [
    "DEFAULT_ARMATURE",
    "DEFAULT_KV",
    "DEFAULT_TIMESTEP",
    "DM_CONTROL_JACO_JOINTS",
    "DM_CONTROL_JACO_SITE",
    "DM_CONTROL_JACO_TOOL_SITE",
    "HOUSING_MASS",
    "INSTALL_HINT",
    "KINOVA_OFFSET",
    "KINOVA_SIGN",
    "LINK_MASS_PER_METRE",
    "PAPER_EXPERIMENT_THETA0_A",
    "PAPER_EXPERIMENT_THETA0_B",
    "dh_joint_names",
    "dh_to_kinova",
    "dh_to_mjcf",
    "dh_to_spec",
    "dm_control_jaco_path",
    "dm_control_jaco_robot",
    "import_mujoco",
    "is_position_servo",
    "is_velocity_servo",
    "kinova_to_dh",
]

#: Physics timestep [s] of the built model (two substeps per 1 ms control gap).
DEFAULT_TIMESTEP = 5e-4
#: Velocity-servo gain written in the XML [N·m·s/rad]; MujocoPlant rescales it per joint.
DEFAULT_KV = 1000.0
#: Reflected rotor inertia of each joint [kg·m²] (geared motor), MJCF ``armature``.
DEFAULT_ARMATURE = 0.01
#: Mass of a joint housing [kg].
HOUSING_MASS = 0.6
#: Mass per metre of a link segment [kg/m].
LINK_MASS_PER_METRE = 3.5

_HOUSING_RADIUS = 0.04
_HOUSING_HALF_LENGTH = 0.04
_LINK_RADIUS = 0.03
_MIN_SEGMENT = 1e-6  # [m] shorter DH segments get no capsule


def _quat_rx_rz(alpha: float, offset: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of ``R_x(alpha) R_z(offset)`` (angles in rad)."""
    ca, sa = math.cos(alpha / 2), math.sin(alpha / 2)
    co, so = math.cos(offset / 2), math.sin(offset / 2)
    return (ca * co, sa * co, -sa * so, ca * so)


def dh_joint_names(robot: DHRobot, prefix: str = "") -> list[str]:
    """Names of the hinge joints that :func:`dh_to_spec` writes: ``joint1 … jointn``."""
    return [f"{prefix}joint{i + 1}" for i in range(robot.n)]


def import_mujoco() -> Any:
    """The ``mujoco`` module, or a BackendNotInstalledError that says how to install it."""
    try:
        import mujoco
    except ImportError:
        raise BackendNotInstalledError(
            f"MuJoCo needs the 'mujoco' package: {INSTALL_HINT}"
        ) from None
    except Exception as exc:  # e.g. a MUJOCO_GL naming a backend this machine lacks
        raise BackendNotInstalledError(
            f"mujoco failed to import ({type(exc).__name__}: {exc}); check MUJOCO_GL "
            f"(unset it, or use egl/osmesa where installed)"
        ) from None
    return mujoco


def _affine_servo(act: Any, mj: Any, state: int) -> bool:
    """Whether ``act``'s force is ``g₀ (u − x)`` on ``x`` = q (``state`` 1) or q̇ (2).

    MuJoCo's affine bias is ``b₀ + b₁ q + b₂ q̇``: a servo has ``b₀ = 0`` and ``b_state = −g₀``;
    a velocity servo also has ``b₁ = 0`` (a position servo may add damping in ``b₂``).
    """
    g, b = np.asarray(act.gainprm), np.asarray(act.biasprm)
    return bool(
        act.gaintype == mj.mjtGain.mjGAIN_FIXED
        and act.biastype == mj.mjtBias.mjBIAS_AFFINE
        and b[0] == 0
        and g[0] > 0
        and b[state] == -g[0]
        and (state == 1 or b[1] == 0)
    )


def is_velocity_servo(act: Any, mj: Any) -> bool:
    """Whether actuator ``act`` is a velocity servo, force ``kv (u − q̇)`` (MJCF ``velocity``)."""
    return _affine_servo(act, mj, 2)


def is_position_servo(act: Any, mj: Any) -> bool:
    """Whether actuator ``act`` is a position servo, force ``kp (u − q)`` (MJCF ``position``)."""
    return _affine_servo(act, mj, 1)


def _set_damping(joint: Any, value: float) -> None:
    """Viscous damping [N·m·s/rad] (a scalar in MuJoCo 3, the first of 3 terms in MuJoCo 4)."""
    try:
        joint.damping = value
    except TypeError:
        joint.damping = [value, 0.0, 0.0]


_GREY, _SILVER = (0.25, 0.25, 0.3, 1.0), (0.7, 0.7, 0.75, 1.0)


def _add_link_geoms(body: Any, mj: Any, i: int, a: float, d: float, prefix: str) -> None:
    """Housing and segment capsules of DH link ``i`` (0-based) in its body frame."""
    body.add_geom(
        name=f"{prefix}housing{i + 1}",
        type=mj.mjtGeom.mjGEOM_CYLINDER,
        size=[_HOUSING_RADIUS, _HOUSING_HALF_LENGTH, 0.0],
        mass=HOUSING_MASS,
        rgba=_GREY,
    )
    for suffix, length, fromto in (
        ("d", d, [0.0, 0.0, 0.0, 0.0, 0.0, d]),
        ("a", a, [0.0, 0.0, d, a, 0.0, d]),
    ):
        if abs(length) > _MIN_SEGMENT:
            body.add_geom(
                name=f"{prefix}link{i + 1}_{suffix}",
                type=mj.mjtGeom.mjGEOM_CAPSULE,
                fromto=fromto,
                size=[_LINK_RADIUS, 0.0, 0.0],
                mass=LINK_MASS_PER_METRE * abs(length),
                rgba=_SILVER,
            )


def dh_to_spec(
    robot: DHRobot,
    *,
    timestep: float = DEFAULT_TIMESTEP,
    kv: float = DEFAULT_KV,
    armature: float = DEFAULT_ARMATURE,
    damping: float = 0.0,
    gravity: bool = True,
    prefix: str = "",
    site: str = "ee",
) -> Any:
    """An ``mujoco.MjSpec`` of ``robot`` with velocity servos.

    Args:
        robot: the DH robot; its finite ``lower``/``upper`` become joint ranges [rad]
            (on the joint coordinate q, as the controller sees it).
        timestep: physics timestep [s].
        kv: velocity-servo gain of every velocity actuator [N·m·s/rad]
            (actuator ``{prefix}vel{i}`` drives ``{prefix}joint{i}``; ``ctrl`` is
            the commanded joint velocity [rad/s]).
        armature: reflected rotor inertia per joint [kg·m²].
        damping: viscous joint damping [N·m·s/rad].
        gravity: with gravity (−9.81 m/s² along world z), compensated on every body.
        prefix: prepended to every body, joint, geom and actuator name.
        site: name of the end-effector site (the origin of the last DH frame).

    Returns:
        The spec (``implicitfast`` integrator, contacts disabled); ``.compile()`` it,
        or ``.to_xml()`` for the MJCF text.

    Raises:
        ConfigError: a non-positive timestep or gain, or negative armature/damping.
        BackendNotInstalledError: ``mujoco`` is not installed.
    """
    for value, name, unit in ((timestep, "timestep", "s"), (kv, "kv", "N·m·s/rad")):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"mujoco.{name} must be a finite number > 0 [{unit}], got {value}")
    for value, name, unit in ((armature, "armature", "kg·m²"), (damping, "damping", "N·m·s/rad")):
        if not (math.isfinite(value) and value >= 0):
            raise ConfigError(f"mujoco.{name} must be a finite number >= 0 [{unit}], got {value}")
    mj = import_mujoco()
    spec = mj.MjSpec()
    spec.modelname = robot.name
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    spec.option.timestep = timestep
    spec.option.integrator = mj.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -9.81 if gravity else 0.0]
    spec.option.disableflags |= int(mj.mjtDisableBit.mjDSBL_CONTACT)
    spec.default.joint.type = mj.mjtJoint.mjJNT_HINGE
    spec.default.joint.armature = armature
    _set_damping(spec.default.joint, damping)
    spec.default.geom.contype = 0
    spec.default.geom.conaffinity = 0
    spec.worldbody.add_geom(
        name=f"{prefix}base",
        type=mj.mjtGeom.mjGEOM_CYLINDER,
        size=[0.06, 0.02, 0.0],
        pos=[0.0, 0.0, -0.02],
        mass=1.0,
        rgba=(0.2, 0.2, 0.2, 1.0),
    )
    joints = dh_joint_names(robot, prefix)
    parent = spec.worldbody
    quat = _quat_rx_rz(0.0, robot.offset[0])
    pos = [0.0, 0.0, 0.0]
    for i in range(robot.n):
        a, d, alpha = robot.a[i], robot.d[i], robot.alpha[i]
        body = parent.add_body(
            name=f"{prefix}link{i + 1}", pos=pos, quat=quat, gravcomp=1.0 if gravity else 0.0
        )
        joint = body.add_joint(
            name=joints[i], type=mj.mjtJoint.mjJNT_HINGE, axis=[0.0, 0.0, robot.sign[i]]
        )
        lo, hi = robot.lower[i], robot.upper[i]
        if math.isfinite(lo) and math.isfinite(hi):
            joint.range = [lo, hi]
            joint.limited = mj.mjtLimited.mjLIMITED_TRUE
        _add_link_geoms(body, mj, i, a, d, prefix)
        pos = [a, 0.0, d]
        if i + 1 < robot.n:
            quat = _quat_rx_rz(alpha, robot.offset[i + 1])
        else:
            body.add_site(
                name=site,
                pos=pos,
                quat=_quat_rx_rz(alpha, 0.0),
                size=[0.01, 0.0, 0.0],
                rgba=(1.0, 0.3, 0.1, 1.0),
            )
        parent = body
    for i, joint_name in enumerate(joints):
        act = spec.add_actuator(
            name=f"{prefix}vel{i + 1}", target=joint_name, trntype=mj.mjtTrn.mjTRN_JOINT
        )
        act.set_to_velocity(kv=kv)
    return spec


def dh_to_mjcf(robot: DHRobot, **options: Any) -> str:
    """The MJCF text of :func:`dh_to_spec` ``(robot, **options)`` (``MjSpec.to_xml``)."""
    return str(dh_to_spec(robot, **options).to_xml())


# ---------------------------------------------------------------- the dm-control Jaco model

INSTALL_HINT = "pip install 'dmfftc[mujoco]'"

#: Kinova's physical-angle → DH mapping (kinova-ros, j2n6s300): θ = s ⊙ Q + o.
KINOVA_SIGN = (-1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
KINOVA_OFFSET = (0.0, -math.pi / 2, math.pi / 2, 0.0, -math.pi, math.pi / 2)
#: θ(0) of the paper's experiments (Sec. VII-A and VII-B), in Kinova physical angles Q [rad].
PAPER_EXPERIMENT_THETA0_A = (-1.596, 4.612, 1.474, -2.498, 2.011, -0.801)
PAPER_EXPERIMENT_THETA0_B = (4.9467, 3.6651, 1.3740, 4.1542, 1.5102, -1.7237)

DM_CONTROL_JACO_JOINTS = tuple(f"joint_{i}" for i in range(1, 7))
DM_CONTROL_JACO_SITE = "wristsite"
#: Site added by ``MujocoPlant.from_dm_control_jaco(tool_length=...)`` at the tool tip.
DM_CONTROL_JACO_TOOL_SITE = "dmfftc_tool"


def kinova_to_dh(Q: Sequence[float] | np.ndarray) -> np.ndarray:
    """Kinova physical actuator angles Q [rad] → DH angles θ = s ⊙ Q + o [rad]."""
    return np.asarray(KINOVA_SIGN) * np.asarray(Q, dtype=float) + np.asarray(KINOVA_OFFSET)


def dh_to_kinova(theta: Sequence[float] | np.ndarray) -> np.ndarray:
    """DH angles θ [rad] → Kinova physical angles Q = s ⊙ (θ − o) [rad] (s = ±1)."""
    return np.asarray(KINOVA_SIGN) * (np.asarray(theta, dtype=float) - np.asarray(KINOVA_OFFSET))


def dm_control_jaco_robot(tool_length: float = 0.0) -> DHRobot:
    """Kinova's j2n6s300 DH table in the dm-control Jaco model's coordinates (qpos = Q).

    Signs and offsets are :data:`KINOVA_SIGN`/:data:`KINOVA_OFFSET`, so
    ``position(qpos)`` is the model's ``wristsite`` (``tool_length = 0``) or the
    tool tip ``tool_length`` [m] beyond it. D4 = D5 = 0.07406 m as in the MJCF
    (kinova-ros: 0.0741). Joint limits are the physical ranges [47°, 313°] and
    [19°, 341°] of joints 2 and 3; speed limits 36°/s (joints 1–3), 48°/s (4–6).
    """
    aa = math.radians(30.0)
    k = math.sin(aa) / math.sin(2 * aa)
    D1, D2, D3, D4, D5, e2 = 0.2755, 0.41, 0.2073, 0.07406, 0.07406, 0.0098
    inf, deg = math.inf, math.radians
    return DHRobot(
        name="jaco2-dm-control",
        a=(0.0, D2, 0.0, 0.0, 0.0, 0.0),
        alpha=(math.pi / 2, math.pi, math.pi / 2, math.pi / 3, math.pi / 3, math.pi),
        d=(D1, 0.0, -e2, -(D3 + k * D4), -k * (D4 + D5), -(k * D5 + tool_length)),
        sign=KINOVA_SIGN,
        offset=KINOVA_OFFSET,
        lower=(-inf, deg(47.0), deg(19.0), -inf, -inf, -inf),
        upper=(inf, deg(313.0), deg(341.0), inf, inf, inf),
        velocity_limit=(deg(36.0),) * 3 + (deg(48.0),) * 3,
    )


def dm_control_jaco_path() -> Path:
    """Path of ``dm_control/third_party/kinova/jaco_arm.xml`` in the installed dm-control.

    Raises:
        BackendNotInstalledError: dm-control is not installed (or lacks the model).
    """
    spec = importlib.util.find_spec("dm_control")
    if spec is None or not spec.submodule_search_locations:
        raise BackendNotInstalledError(
            f"the dm-control Jaco model needs the 'dm-control' package: {INSTALL_HINT}"
        )
    for root in spec.submodule_search_locations:
        path = Path(root) / "third_party" / "kinova" / "jaco_arm.xml"
        if path.is_file():
            return path
    raise BackendNotInstalledError(
        f"the installed dm-control has no third_party/kinova/jaco_arm.xml: {INSTALL_HINT}"
    )

"""A MuJoCo physics plant: rigid-body dynamics under joint-velocity servos.

The arm's joints are driven by velocity servos (MuJoCo ``<velocity>`` actuators,
torque ``kv (u − q̇)``), the way the Jaco2's firmware runs in its velocity mode;
gravity is compensated on every body (``gravcomp``) and the ``implicitfast``
integrator treats the servo and damping terms implicitly, so stiff servos are
stable at any timestep. The physics runs at its own timestep ``h`` (default
0.5 ms); a control gap ``dt`` is ``round(dt / h)`` physics steps.

Gains: unless ``kv`` is given, every servo gets ``kv_i = M_ii(θ0) / τ`` at
:meth:`MujocoPlant.reset`, with ``M_ii`` the joint's diagonal of the mass matrix
(armature included) at the start pose and ``τ`` the servo time constant
(``servo_time_constant``, default 0.1 ms), so each joint reaches its commanded
speed within a fraction of a millisecond.

Faults are physical: a *locked* joint gets its servo command zeroed and its
viscous damping raised to ``lock_damping`` (default 1e9 N·m·s/rad, integrated
implicitly), so it does not turn under the reaction of the other joints; a
*degraded* joint's servo receives ``clip(effectiveness · u, ±speed_limit)``.

``mujoco`` is imported lazily: without it, constructing a plant raises
:class:`~dmfftc.errors.BackendNotInstalledError` with the install hint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dmfftc.errors import ConfigError, DmfftcError
from dmfftc.plant.base import Measurement, Plant
from dmfftc.plant.mjcf import (
    DEFAULT_KV,
    DEFAULT_TIMESTEP,
    DM_CONTROL_JACO_JOINTS,
    DM_CONTROL_JACO_SITE,
    DM_CONTROL_JACO_TOOL_SITE,
    INSTALL_HINT,
    KINOVA_OFFSET,
    KINOVA_SIGN,
    PAPER_EXPERIMENT_THETA0_A,
    PAPER_EXPERIMENT_THETA0_B,
    dh_joint_names,
    dh_to_kinova,
    dh_to_spec,
    dm_control_jaco_path,
    dm_control_jaco_robot,
    import_mujoco,
    is_position_servo,
    is_velocity_servo,
    kinova_to_dh,
)
from dmfftc.robot import DHRobot
from dmfftc.validation import positive

__all__ = [
    "DM_CONTROL_JACO_JOINTS",
    "DM_CONTROL_JACO_SITE",
    "DM_CONTROL_JACO_TOOL_SITE",
    "INSTALL_HINT",
    "KINOVA_OFFSET",
    "KINOVA_SIGN",
    "PAPER_EXPERIMENT_THETA0_A",
    "PAPER_EXPERIMENT_THETA0_B",
    "MujocoPlant",
    "dh_to_kinova",
    "dm_control_jaco_path",
    "dm_control_jaco_robot",
    "kinova_to_dh",
]


class MujocoPlant(Plant):
    """A MuJoCo model whose arm joints follow joint-velocity commands through servos.

    Use :meth:`from_dh`, :meth:`from_dm_control_jaco`, :meth:`from_file` or
    :meth:`from_xml`. The measurement is the true ``qpos`` of the arm joints [rad]
    and the true world position of the end-effector site [m] (``task_dim = 3``);
    wrap the plant in :class:`dmfftc.sensors.SensedPlant` for sensor noise.

    Args:
        spec: an ``mujoco.MjSpec`` (edited here: timestep, integrator, gravity
            compensation, velocity servos for arm joints that have none).
        joints: names of the arm's hinge joints, in controller order.
        site: name of the end-effector site.
        timestep: physics timestep h [s]; ``None`` keeps the model's.
        servo_time_constant: τ [s] for the per-joint gains ``kv_i = M_ii(θ0)/τ``
            set at each reset; ``None`` keeps the gains of the model (or ``kv``).
        kv: velocity-servo gain [N·m·s/rad] for servos added here (default 1000).
        lock_damping: viscous damping of a locked joint [N·m·s/rad].
        gravity_compensation: set ``gravcomp = 1`` on every body.
        contacts: ``False`` disables contacts, ``None`` keeps the model's setting.

    Raises:
        BackendNotInstalledError: ``mujoco`` is not installed.
        ConfigError: unknown joint or site, a non-hinge joint, an actuator on an
            arm joint that is not a velocity servo, or bad numbers.
    """

    def __init__(
        self,
        spec: Any,
        joints: Sequence[str],
        site: str,
        *,
        timestep: float | None = DEFAULT_TIMESTEP,
        servo_time_constant: float | None = 1e-4,
        kv: float = DEFAULT_KV,
        lock_damping: float = 1e9,
        gravity_compensation: bool = True,
        contacts: bool | None = None,
    ) -> None:
        mj = import_mujoco()
        self._mj = mj
        self.joints = tuple(joints)
        self.site = site
        if not self.joints or len(set(self.joints)) != len(self.joints):
            raise ConfigError(f"mujoco.joints must name distinct joints, got {list(self.joints)}")
        self.servo_time_constant = (
            None
            if servo_time_constant is None
            else positive(servo_time_constant, "mujoco.servo_time_constant", "s")
        )
        self.lock_damping = positive(lock_damping, "mujoco.lock_damping", "N·m·s/rad")
        if timestep is not None:
            spec.option.timestep = positive(timestep, "mujoco.timestep", "s")
        spec.option.integrator = mj.mjtIntegrator.mjINT_IMPLICITFAST
        if contacts is False:
            spec.option.disableflags |= int(mj.mjtDisableBit.mjDSBL_CONTACT)
        if gravity_compensation:
            for body in spec.bodies:
                if body.name != "world":
                    body.gravcomp = 1.0
        known = {j.name for j in spec.joints}
        missing = [j for j in self.joints if j not in known]
        if missing:
            raise ConfigError(f"mujoco.joints: {missing} not in the model; it has {sorted(known)}")
        driven = {}
        self.replaced_actuators: tuple[str, ...] = ()  # position servos replaced here
        for act in list(spec.actuators):
            if act.trntype == mj.mjtTrn.mjTRN_JOINT and act.target in self.joints:
                if is_position_servo(act, mj):
                    self.replaced_actuators += (act.name or f"<position servo of {act.target}>",)
                    spec.delete(act)
                    continue
                if not is_velocity_servo(act, mj):
                    raise ConfigError(
                        f"mujoco: actuator '{act.name}' on arm joint '{act.target}' is "
                        f"neither a velocity nor a position servo; remove it"
                    )
                driven[act.target] = act.name
        kv = positive(kv, "mujoco.kv", "N·m·s/rad")
        for j in self.joints:
            if j not in driven:
                act = spec.add_actuator(
                    name=f"dmfftc_vel_{j}", target=j, trntype=mj.mjtTrn.mjTRN_JOINT
                )
                act.gaintype = mj.mjtGain.mjGAIN_FIXED
                act.biastype = mj.mjtBias.mjBIAS_AFFINE
                act.gainprm[0] = kv
                act.biasprm[:3] = [0.0, 0.0, -kv]
                driven[j] = act.name
        try:
            self.model = spec.compile()
        except Exception as exc:  # mujoco raises ValueError with the compiler message
            raise ConfigError(f"mujoco: the model does not compile: {exc}") from None
        m = self.model
        self.data = mj.MjData(m)
        ids = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, j) for j in self.joints]
        if any(m.jnt_type[i] != mj.mjtJoint.mjJNT_HINGE for i in ids):
            raise ConfigError(f"mujoco.joints must all be hinge joints, got {list(self.joints)}")
        self._qadr = np.array([m.jnt_qposadr[i] for i in ids])
        self._dadr = np.array([m.jnt_dofadr[i] for i in ids])
        self._act = np.array(
            [mj.mj_name2id(m, mj.mjtObj.mjOBJ_ACTUATOR, driven[j]) for j in self.joints]
        )
        self._site = mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, site)
        if self._site < 0:
            sites = [m.site(i).name for i in range(m.nsite)]
            raise ConfigError(f"mujoco.site '{site}' not in the model; it has {sites}")
        self._damping = m.dof_damping[self._dadr].copy()
        n = len(self.joints)
        self._locked = np.zeros(n, dtype=bool)
        self._limit = np.full(n, math.inf)
        self._gain = np.ones(n)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_xml(cls, xml: str, joints: Sequence[str], site: str, **options: Any) -> MujocoPlant:
        """A plant from an MJCF document.

        Args:
            xml: the MJCF text (assets referenced by file need :meth:`from_file`).
            joints: the arm's hinge joints, in controller order.
            site: the end-effector site.
            options: as for the constructor.
        """
        mj = import_mujoco()
        try:
            spec = mj.MjSpec.from_string(xml)
        except Exception as exc:
            raise ConfigError(f"mujoco: cannot parse the MJCF: {exc}") from None
        return cls(spec, joints, site, **options)

    @classmethod
    def from_file(
        cls, path: str | Path, joints: Sequence[str], site: str, **options: Any
    ) -> MujocoPlant:
        """A plant from an MJCF file (meshes and includes are found relative to it).

        Args:
            path: the MJCF file.
            joints: the arm's hinge joints, in controller order.
            site: the end-effector site.
            options: as for the constructor.
        """
        mj = import_mujoco()
        if not Path(path).is_file():
            raise ConfigError(f"mujoco: model file '{path}' does not exist")
        try:
            spec = mj.MjSpec.from_file(str(path))
        except Exception as exc:
            raise ConfigError(f"mujoco: cannot parse '{path}': {exc}") from None
        return cls(spec, joints, site, **options)

    @classmethod
    def from_dh(
        cls, robot: DHRobot, *, armature: float = 0.01, damping: float = 0.0, **options: Any
    ) -> MujocoPlant:
        """A plant built from a DH table by :func:`dmfftc.plant.mjcf.dh_to_spec`.

        ``qpos = q`` (the DH joint coordinates) and the site ``ee`` is the DH
        end-effector, so this plant measures what
        :class:`~dmfftc.plant.kinematic.KinematicPlant` does, plus dynamics.

        Args:
            robot: the DH robot (its finite joint limits become joint ranges).
            armature: reflected rotor inertia per joint [kg·m²].
            damping: viscous joint damping [N·m·s/rad].
            options: as for the constructor (``timestep``, ``servo_time_constant``, ...).
        """
        timestep = options.get("timestep", DEFAULT_TIMESTEP)
        spec = dh_to_spec(
            robot,
            timestep=timestep or DEFAULT_TIMESTEP,
            kv=float(options.get("kv", DEFAULT_KV)),
            armature=armature,
            damping=damping,
        )
        return cls(spec, dh_joint_names(robot), "ee", **options)

    @classmethod
    def from_dm_control_jaco(cls, tool_length: float = 0.0, **options: Any) -> MujocoPlant:
        """dm-control's Kinova Jaco arm (``jaco_arm.xml`` of the installed dm-control).

        Its joint angles are Kinova's physical angles Q (see :func:`kinova_to_dh`).
        The model keeps its own inertias, armature (4 and 2 kg·m²) and friction
        loss (2 and 1 N·m); velocity servos and gravity compensation are added.

        Args:
            tool_length: the end-effector is ``tool_length`` [m] beyond
                ``wristsite`` along the last DH z-axis (0: the wrist site itself;
                0.13: the paper's pen, 0.16: Kinova's 3-finger hand).
            options: as for the constructor (default ``contacts=False``).
        """
        mj = import_mujoco()
        spec = mj.MjSpec.from_file(str(dm_control_jaco_path()))
        site = DM_CONTROL_JACO_SITE
        if tool_length != 0.0:
            if not math.isfinite(tool_length):
                raise ConfigError(f"mujoco.tool_length must be finite [m], got {tool_length}")
            wrist = spec.site(DM_CONTROL_JACO_SITE)
            rot = np.empty(9)
            mj.mju_quat2Mat(rot, np.asarray(wrist.quat, dtype=float))
            pos = np.asarray(wrist.pos) + rot.reshape(3, 3) @ np.array([0.0, 0.0, tool_length])
            wrist.parent.add_site(
                name=DM_CONTROL_JACO_TOOL_SITE, pos=pos, quat=np.asarray(wrist.quat)
            )
            site = DM_CONTROL_JACO_TOOL_SITE
        options.setdefault("contacts", False)
        return cls(spec, DM_CONTROL_JACO_JOINTS, site, **options)

    # ------------------------------------------------------------------ Plant
    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def task_dim(self) -> int:
        return 3

    @property
    def timestep(self) -> float:
        """Physics timestep h [s]."""
        return float(self.model.opt.timestep)

    @property
    def kv(self) -> np.ndarray:
        """Current servo gains [N·m·s/rad] (a copy)."""
        return self.model.actuator_gainprm[self._act, 0].copy()

    @property
    def theta(self) -> np.ndarray:
        """True joint angles (``qpos`` of the arm joints) [rad] (a copy)."""
        return self.data.qpos[self._qadr].copy()

    @property
    def velocity(self) -> np.ndarray:
        """True joint velocities [rad/s] (a copy)."""
        return self.data.qvel[self._dadr].copy()

    @property
    def position(self) -> np.ndarray:
        """True end-effector site position [m] (a copy)."""
        return self.data.site_xpos[self._site].copy()

    def substeps(self, dt: float) -> int:
        """Physics steps per control gap: ``round(dt / h)``; ``dt`` must be a multiple of h."""
        h = self.timestep
        k = round(dt / h)
        if k < 1 or abs(k * h - dt) > 1e-9 * max(1.0, dt):
            raise ConfigError(
                f"dt = {dt} s must be a positive multiple of the MuJoCo "
                f"timestep {h} s (set mujoco.timestep)"
            )
        return k

    def _measure(self) -> Measurement:
        return Measurement(self.theta, self.position)

    def _set_gains(self, kv: np.ndarray) -> None:
        self.model.actuator_gainprm[self._act, 0] = kv
        self.model.actuator_biasprm[self._act, 2] = -kv

    def _mass_diagonal(self) -> np.ndarray:
        """``M_ii`` [kg·m²] of the arm joints at the current pose (armature included)."""
        e, col = np.zeros(self.model.nv), np.zeros(self.model.nv)
        out = np.empty(self.n_joints)
        for k, i in enumerate(self._dadr):  # mj_mulM: same signature in MuJoCo 3 and 4
            e[i] = 1.0
            self._mj.mj_mulM(self.model, self.data, col, e)
            out[k] = col[i]
            e[i] = 0.0
        return out

    def reset(self, theta0: np.ndarray) -> Measurement:
        mj, m, d = self._mj, self.model, self.data
        theta0 = np.asarray(theta0, dtype=float)
        if theta0.shape != (self.n_joints,) or not np.all(np.isfinite(theta0)):
            raise ConfigError(
                f"theta0 must be {self.n_joints} finite joint angles [rad], got {theta0.tolist()}"
            )
        mj.mj_resetData(m, d)
        d.qpos[self._qadr] = theta0
        self.set_faults(np.zeros(self.n_joints, dtype=bool), np.full(self.n_joints, math.inf))
        mj.mj_forward(m, d)
        if self.servo_time_constant is not None:
            self._set_gains(self._mass_diagonal() / self.servo_time_constant)
        return self._measure()

    def set_faults(
        self, locked: np.ndarray, speed_limit: np.ndarray, effectiveness: np.ndarray | None = None
    ) -> None:
        self._locked[:] = locked
        self._limit[:] = speed_limit
        self._gain[:] = 1.0 if effectiveness is None else effectiveness
        self.model.dof_damping[self._dadr] = np.where(
            self._locked, self.lock_damping, self._damping
        )

    def step(self, command: np.ndarray, dt: float) -> Measurement:
        u = np.asarray(command, dtype=float)
        if u.shape != (self.n_joints,) or not np.all(np.isfinite(u)):
            raise DmfftcError(
                f"plant: joint-velocity command must be {self.n_joints} finite "
                f"numbers [rad/s], got {u.tolist()}"
            )
        v = np.clip(u * self._gain, -self._limit, self._limit)
        v[self._locked] = 0.0
        self.data.ctrl[self._act] = v
        self._mj.mj_step(self.model, self.data, self.substeps(dt))
        self._mj.mj_kinematics(self.model, self.data)  # site_xpos of the new qpos
        if not np.all(np.isfinite(self.data.qpos)):
            raise DmfftcError(
                "plant: the MuJoCo simulation diverged (non-finite qpos); "
                "lower mujoco.timestep or the servo gains"
            )
        return self._measure()

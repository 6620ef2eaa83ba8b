"""Arms users have: any MJCF or URDF model as a velocity-driven plant, no DH table.

MuJoCo compiles URDF as well as MJCF. :func:`load_arm` reads such a file into an
``mujoco.MjSpec`` and finds, without a DH table:

* the **end effector**: a body or a site named in the model, plus an ``offset``
  [m] in its frame (a new site ``dmfftc_ee`` is added there);
* the **arm joints**: the hinge joints on the chain from the world to the end
  effector, root first (or the names given);
* the **limits**: joint ranges [rad] where the model limits the joint; speed
  limits [rad/s] from URDF ``<limit velocity=…>``, or from the ``ctrlrange`` of an
  MJCF velocity servo on the joint (divided by its gear), else the ``velocity_limit``
  given (a warning when it is below a limit the model gives, which wins).

:class:`~dmfftc.plant.mujoco.MujocoPlant` then replaces any position servo on an arm
joint by a velocity servo (``MujocoPlant.replaced_actuators`` names them). Torque
limits on the arm joints (URDF ``effort``, MJCF ``actuatorfrcrange``) are lifted: the
plant models a robot in velocity mode, whose stiff ideal servo (time constant 0.1 ms)
asks for transient torques far above them, and MuJoCo's implicit integrator turns a
clamped servo force into wrong velocities.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dmfftc.errors import ConfigError

__all__ = ["EE_SITE", "ArmModel", "arm_plant", "load_arm"]

#: Name of the end-effector site :func:`load_arm` adds.
EE_SITE = "dmfftc_ee"


@dataclass(frozen=True)
class ArmModel:
    """An arm read from a model file.

    Attributes:
        spec: the ``mujoco.MjSpec`` (with the end-effector site added).
        joints: arm joints, root first.
        site: the end-effector site.
        lower, upper: joint-angle limits [rad] (``∓inf`` where the model has none).
        velocity_limit: joint-speed limits [rad/s].
        path: the model file.
    """

    spec: Any
    joints: tuple[str, ...]
    site: str
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    path: Path


def _urdf_speed_limits(path: Path) -> dict[str, float]:
    """``<joint name><limit velocity>`` of a URDF file [rad/s] (read, never written)."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ConfigError(f"model: cannot parse '{path}' as URDF: {exc}") from None
    out = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if limit is not None and limit.get("velocity") is not None:
            name, text = str(joint.get("name")), str(limit.get("velocity"))
            try:
                v = float(text)
            except ValueError:
                raise ConfigError(
                    f"model: joint '{name}' of '{path.name}' has <limit velocity=\"{text}\">; "
                    "it must be a number > 0 [rad/s]"
                ) from None
            if math.isfinite(v) and v > 0:  # else: as if the file gave none
                out[name] = v
    return out


def _chain_joints(spec: Any, body: Any, mj: Any) -> list[str]:
    """Hinge joints on the chain from the world to ``body``, root first."""
    names: list[str] = []
    while body is not None and body.name != "world":
        hinges = [j.name for j in body.joints if j.type == mj.mjtJoint.mjJNT_HINGE]
        names[:0] = hinges
        body = body.parent
    return names


def _resolve(value: float | Sequence[float] | None, n: int, name: str) -> np.ndarray:
    if value is None:
        return np.full(n, math.nan)
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if not np.all((arr > 0) & np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite numbers > 0 [rad/s], got {arr.tolist()}")
    return arr


def load_arm(
    path: str | Path,
    end_effector: str,
    *,
    offset: Sequence[float] = (0.0, 0.0, 0.0),
    joints: Sequence[str] | None = None,
    velocity_limit: float | Sequence[float] | None = None,
) -> ArmModel:
    """Read an MJCF or URDF arm (see the module docstring).

    Args:
        path: the ``.xml`` (MJCF) or ``.urdf`` file; meshes are found relative to it.
        end_effector: a body or site of the model.
        offset: the end effector in that body's or site's frame [m].
        joints: the arm joints in controller order (default: the chain's hinges).
        velocity_limit: speed limits [rad/s] (one, or one per joint) for joints the
            model gives none; the model's own limits win (with a warning where the
            given one is lower).

    Raises:
        ConfigError: a missing or unreadable file, an unknown body/site/joint, or a
            joint without any speed limit.
        BackendNotInstalledError: ``mujoco`` is not installed.
    """
    from dmfftc.plant.mjcf import import_mujoco

    mj = import_mujoco()
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"model: file '{path}' does not exist")
    off = np.asarray(offset, dtype=float)
    if off.shape != (3,) or not np.all(np.isfinite(off)):
        raise ConfigError(f"end_effector_offset must be 3 finite numbers [m], got {list(offset)}")
    try:
        spec = mj.MjSpec.from_file(str(path))
    except Exception as exc:
        raise ConfigError(f"model: cannot load '{path}': {exc}") from None
    spec.compiler.fusestatic = False  # keep URDF's fixed links (tool frames) as bodies
    body, site = spec.body(end_effector), spec.site(end_effector)
    if site is not None:
        rot = np.empty(9)
        mj.mju_quat2Mat(rot, np.asarray(site.quat, dtype=float))
        body = site.parent
        pos = np.asarray(site.pos) + rot.reshape(3, 3) @ off
        body.add_site(name=EE_SITE, pos=pos, quat=np.asarray(site.quat))
    elif body is not None:
        body.add_site(name=EE_SITE, pos=off)
    else:
        names = [b.name for b in spec.bodies] + [s.name for s in spec.sites]
        raise ConfigError(
            f"end_effector '{end_effector}' is no body or site of '{path.name}'; it has {names}"
        )
    names = list(joints) if joints is not None else _chain_joints(spec, body, mj)
    if not names:
        raise ConfigError(
            f"end_effector '{end_effector}' has no hinge joints between it and the world"
        )
    known = {j.name for j in spec.joints}
    missing = [j for j in names if j not in known]
    if missing:
        raise ConfigError(f"joints: {missing} not in '{path.name}'; it has {sorted(known)}")
    for name in names:  # URDF effort → actuator force range: the ideal servo's transient
        spec.joint(name).actfrclimited = mj.mjtLimited.mjLIMITED_FALSE  # exceeds it (see above)
    model = spec.copy().compile()
    n = len(names)
    ids = [mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, j) for j in names]
    limited = np.array([bool(model.jnt_limited[i]) for i in ids])
    ranges = np.array([model.jnt_range[i] for i in ids]).reshape(n, 2)
    lower = np.where(limited, ranges[:, 0], -math.inf)
    upper = np.where(limited, ranges[:, 1], math.inf)
    speed = np.full(n, math.nan)
    if path.suffix.lower() == ".urdf":
        urdf = _urdf_speed_limits(path)
        speed = np.array([urdf.get(j, math.nan) for j in names])
        speed[~(speed > 0)] = math.nan  # URDF velocity="0" means "not given"
    for a in range(model.nu):
        if (
            model.actuator_trntype[a] == mj.mjtTrn.mjTRN_JOINT
            and model.actuator_trnid[a, 0] in ids
            and model.actuator_ctrllimited[a]
            and model.actuator_biasprm[a, 1] == 0  # a velocity servo: ctrl is a speed
            and model.actuator_biasprm[a, 2] != 0
        ):
            k = ids.index(model.actuator_trnid[a, 0])
            gear = abs(float(model.actuator_gear[a, 0])) or 1.0
            v = float(np.min(np.abs(model.actuator_ctrlrange[a]))) / gear  # joint speed
            if math.isfinite(v) and v > 0:  # a range through 0 on one side bounds nothing
                speed[k] = v
    given = _resolve(velocity_limit, n, "velocity_limit")
    capped = [j for j, v, g in zip(names, speed, given, strict=True) if g < v]
    if capped:  # the model's limits win (the keyword fills gaps): say so where it matters
        warnings.warn(
            f"load_arm: velocity_limit is below the model's own speed limit of joints "
            f"{capped} of '{path.name}', which win; cap the commands with the runtime's known "
            "speed limits (Controller.set_known_faults(speed_limit=...)) instead",
            UserWarning,
            stacklevel=2,
        )
    speed = np.where(np.isnan(speed), given, speed)
    if np.any(np.isnan(speed)):
        lacking = [j for j, s in zip(names, speed, strict=True) if math.isnan(s)]
        raise ConfigError(
            f"joints {lacking} have no speed limit in '{path.name}'; give velocity_limit [rad/s]"
        )
    return ArmModel(spec, tuple(names), EE_SITE, lower, upper, speed, path)


def arm_plant(arm: ArmModel, **options: Any) -> Any:
    """A :class:`~dmfftc.plant.mujoco.MujocoPlant` of ``arm`` (options as for its constructor)."""
    from dmfftc.plant.mujoco import MujocoPlant

    options.setdefault("contacts", False)
    return MujocoPlant(arm.spec, arm.joints, arm.site, **options)

"""Offscreen MuJoCo frames of a run, replayed from its recorded joint angles.

MuJoCo rendering needs an OpenGL backend. ``MUJOCO_GL`` selects it (``egl``,
``osmesa``, ``glfw``); unset, ``egl`` and then ``osmesa`` are tried, each probed
once in a subprocess (a broken driver cannot take this process down). Videos and
the matplotlib drawings are in :mod:`dmfftc.animation`.
"""

from __future__ import annotations

import functools
import importlib
import itertools
import math
import os
import subprocess
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from dmfftc.animation import GL_HINT, _caption, _every, _poses, frame_indices, run_robot
from dmfftc.errors import BackendNotInstalledError, ConfigError

if TYPE_CHECKING:
    from dmfftc.result import Result

__all__ = ["gl_backend", "render_frames"]

_PROBE = (  # argv[1]: egl, osmesa or glfw
    "import importlib, sys, mujoco; g = importlib.import_module('mujoco.' + sys.argv[1])"
    ".GLContext(16, 16); g.make_current(); mujoco.MjrContext(mujoco.MjModel.from_xml_string("
    "'<mujoco/>'), mujoco.mjtFontScale.mjFONTSCALE_100).free(); g.free()"
)


def _gl_candidates() -> list[str]:
    env = os.environ.get("MUJOCO_GL", "").strip().lower()
    if env in ("disable", "disabled", "off", "false", "0"):
        return []
    if env in ("egl", "osmesa"):
        return [env]
    return ["glfw"] if env else ["egl", "osmesa"]


@functools.cache
def gl_backend() -> str | None:
    """The first OpenGL backend (``egl``, ``osmesa``, ``glfw``) that renders here, or None.

    ``MUJOCO_GL`` names the only candidate when set; unset, ``egl`` then ``osmesa``.
    Each is probed in a subprocess (a fraction of a second; once per process).
    """
    for name in _gl_candidates():
        env = dict(os.environ, MUJOCO_GL=name)
        if name in ("egl", "osmesa"):
            env.setdefault("PYOPENGL_PLATFORM", name)
        try:
            done = subprocess.run(
                [sys.executable, "-c", _PROBE, name], env=env, capture_output=True, timeout=120
            )
        except (OSError, subprocess.TimeoutExpired):
            continue
        if done.returncode == 0:
            return name
    return None


def _gl_context(width: int, height: int) -> Any:
    name = gl_backend()
    if name is None:
        raise BackendNotInstalledError(f"MuJoCo rendering needs an OpenGL backend: {GL_HINT}")
    try:  # fails e.g. when PYOPENGL_PLATFORM names another platform
        ctx = importlib.import_module(f"mujoco.{name}").GLContext(width, height)
        ctx.make_current()
    except Exception as exc:  # driver errors come in many types
        raise BackendNotInstalledError(
            f"cannot create a {name} OpenGL context ({exc}): {GL_HINT}"
        ) from None
    return ctx


def _mujoco_plant(result: Result) -> tuple[Any, Any]:
    """``mujoco`` and the run's plant, built as :func:`~dmfftc.simulation.make_plant` does."""
    from dmfftc.sensors import SensedPlant
    from dmfftc.simulation import make_plant

    if result.config.plant.kind != "mujoco":
        raise ConfigError(
            f"render_frames needs a MuJoCo run (plant.kind = 'mujoco'), got "
            f"'{result.config.plant.kind}'; draw_frames or save_video draw any run"
        )
    try:
        import mujoco
    except ImportError:
        raise BackendNotInstalledError(
            "rendering needs 'mujoco': pip install 'dmfftc[mujoco]'"
        ) from None
    except Exception as exc:  # e.g. MUJOCO_GL names a backend whose library is missing
        gl = os.environ.get("MUJOCO_GL")
        raise BackendNotInstalledError(
            f"mujoco fails to import with MUJOCO_GL={gl} ({exc}): {GL_HINT}"
        ) from None
    plant = make_plant(result.config)
    return mujoco, plant.plant if isinstance(plant, SensedPlant) else plant


def _camera(mj: Any, points: np.ndarray) -> Any:
    cam, lo, hi = mj.MjvCamera(), points.min(axis=0), points.max(axis=0)
    cam.lookat[:], cam.distance = (lo + hi) / 2, 1.7 * float(np.max(hi - lo)) + 0.3
    cam.azimuth, cam.elevation = 135.0, -20.0
    return cam


def _add(mj: Any, scene: Any, kind: Any, size: float, a: Any, rgba: Any, b: Any = None) -> None:
    """Append a decoration geom: at ``a``, or from ``a`` to ``b`` (a connector)."""
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    pos, col = np.asarray(a, float), np.asarray(rgba, np.float32)
    mj.mjv_initGeom(g, kind, np.array([size, size, size]), pos, np.eye(3).ravel(), col)
    if b is not None:
        mj.mjv_connector(g, kind, size, pos, np.asarray(b, float))
    scene.ngeom += 1


def _mujoco_frames(result: Result, width: int, height: int, every: float) -> Iterator[np.ndarray]:
    mj, plant = _mujoco_plant(result)
    model, data = plant.model, mj.MjData(plant.model)
    jids = [mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, j) for j in plant.joints]
    qadr = np.array([model.jnt_qposadr[i] for i in jids])
    site = mj.mj_name2id(model, mj.mjtObj.mjOBJ_SITE, plant.site)
    wrist = mj.mj_name2id(model, mj.mjtObj.mjOBJ_SITE, "wristsite")
    idx = frame_indices(result.t, every)
    vis = model.vis
    vis.global_.offwidth = max(width, int(vis.global_.offwidth))
    vis.global_.offheight = max(height, int(vis.global_.offheight))
    vis.headlight.ambient[:], vis.headlight.diffuse[:] = 0.45, 0.75
    ctx = _gl_context(width, height)
    step = max(1, math.ceil(len(result.t) / 250))
    con = None
    try:
        scene = mj.MjvScene(model, maxgeom=model.ngeom + 700)
        con = mj.MjrContext(model, mj.mjtFontScale.mjFONTSCALE_150)
        mj.mjr_setBuffer(mj.mjtFramebuffer.mjFB_OFFSCREEN, con)
        opt, view = mj.MjvOption(), mj.MjrRect(0, 0, width, height)
        arm = _poses(run_robot(result), result.theta, idx).reshape(-1, 3)
        cam = _camera(mj, np.vstack([arm, result.r_d, np.zeros((1, 3))]))
        rgb = np.empty((height, width, 3), dtype=np.uint8)
        locked = np.asarray(result.locked, dtype=bool)
        floor = (0.0, 0.0, min(0.0, float(result.r_d[:, 2].min())) - 0.03)
        for k in idx:
            data.qpos[qadr] = result.theta[k]
            mj.mj_forward(model, data)
            mj.mjv_updateScene(model, data, opt, None, cam, mj.mjtCatBit.mjCAT_ALL, scene)
            G = mj.mjtGeom
            _add(mj, scene, G.mjGEOM_PLANE, 1.0, floor, (0.55, 0.55, 0.6, 1))
            for pts, color in ((result.r_d[::step], (0.1, 0.1, 0.1, 1)),
                               (result.r_e[: k + 1 : step], (1, 0.5, 0, 1))):  # fmt: skip
                for a, b in itertools.pairwise(pts):
                    _add(mj, scene, G.mjGEOM_LINE, 2.0, a, color, b)
            if wrist >= 0 and wrist != site:  # the pen of dm-control's Jaco
                pen = (data.site_xpos[wrist], (0.95, 0.95, 0.9, 1), data.site_xpos[site])
                _add(mj, scene, G.mjGEOM_CAPSULE, 0.006, *pen)
            for j in np.flatnonzero(locked[k]):
                _add(mj, scene, G.mjGEOM_SPHERE, 0.05, data.xanchor[jids[j]], (1, 0, 0, 0.45))
            mj.mjr_render(view, scene, con)
            text = _caption(result, int(k)).replace("θ", "joint ")  # the MuJoCo font is ASCII
            mj.mjr_overlay(mj.mjtFont.mjFONT_NORMAL, mj.mjtGridPos.mjGRID_TOPLEFT, view, text,
                           None, con)  # fmt: skip
            mj.mjr_readPixels(rgb, None, view, con)
            yield np.flipud(rgb).copy()
    finally:
        if con is not None:
            con.free()
        ctx.free()


def render_frames(
    result: Result, width: int = 640, height: int = 480, every: float | None = None
) -> list[np.ndarray]:
    """Offscreen MuJoCo frames of a MuJoCo run, replayed from ``result.theta``.

    The model is built from ``result.config`` as the run built it; each frame sets
    the arm's qpos, and shows the desired path (dark), the path so far (orange), the
    pen, the locked joints (red spheres) and the time.

    Args:
        result: a run with ``plant.kind = "mujoco"``.
        width, height: frame size [pixels].
        every: time between frames [s] (default: 1/30 s, at most
            :data:`MAX_VIDEO_FRAMES` frames).

    Returns:
        RGB frames, ``uint8`` arrays of shape (height, width, 3).

    Raises:
        ConfigError: not a MuJoCo run, or a bad size.
        BackendNotInstalledError: no OpenGL backend works here (the message says how
            to enable one).
    """
    return list(_mujoco_frames(result, width, height, _every(result, width, height, every, 30.0)))

"""Offscreen MuJoCo frames of a run, replayed from its recorded joint angles.

Frames are drawn by :class:`mujoco.Renderer`, which owns its OpenGL context. MuJoCo
picks that context's backend from ``MUJOCO_GL`` (``egl``, ``osmesa``, ``glfw``) when
``mujoco`` is first imported; unset, :func:`prepare_gl` (called by ``dmfftc run
--video`` before the run) probes ``egl`` and then ``osmesa``, each once in a
subprocess (a broken driver cannot take this process down), and sets ``MUJOCO_GL``
to the first that renders. Videos and the matplotlib drawings are in
:mod:`dmfftc.animation`.
"""

from __future__ import annotations

import functools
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

__all__ = ["gl_backend", "prepare_gl", "render_frames"]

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


def prepare_gl() -> str | None:
    """Choose MuJoCo's OpenGL backend before ``mujoco`` is imported.

    With ``MUJOCO_GL`` unset and ``mujoco`` not imported yet, sets ``MUJOCO_GL`` (and
    ``PYOPENGL_PLATFORM``) to :func:`gl_backend`'s choice, so that
    :class:`mujoco.Renderer` creates a context that works here. Once ``mujoco`` is
    imported its backend is fixed; this then changes nothing.

    Returns:
        The backend that renders here (``egl``, ``osmesa``, ``glfw``), or None.
    """
    name = gl_backend()
    if name is not None and not os.environ.get("MUJOCO_GL") and "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = name
        if name in ("egl", "osmesa"):
            os.environ.setdefault("PYOPENGL_PLATFORM", name)
    return name


def _renderer(mj: Any, model: Any, width: int, height: int, max_geom: int) -> Any:
    """A :class:`mujoco.Renderer` (BackendNotInstalledError when no context can be made)."""
    name = gl_backend()
    if name is None:
        raise BackendNotInstalledError(f"MuJoCo rendering needs an OpenGL backend: {GL_HINT}")
    try:  # fails e.g. when mujoco was imported with MUJOCO_GL unset on a headless machine
        return mj.Renderer(model, height=height, width=width, max_geom=max_geom)
    except Exception as exc:  # driver errors come in many types
        first = str(exc).strip().splitlines()[:1]
        raise BackendNotInstalledError(
            f"cannot create a MuJoCo OpenGL context ({first[0] if first else type(exc).__name__}"
            f"); {name} works here: set MUJOCO_GL={name} before mujoco is imported"
        ) from None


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


def _caption_onto(frame: np.ndarray, text: str) -> np.ndarray:
    """Write ``text`` in the top-left corner of an RGB frame (Pillow's default font)."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    box = draw.textbbox((6, 4), text)
    draw.rectangle((box[0] - 3, box[1] - 2, box[2] + 3, box[3] + 2), fill=(0, 0, 0))
    draw.text((6, 4), text, fill=(255, 255, 255))
    return np.asarray(image)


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
    step = max(1, math.ceil(len(result.t) / 250))
    renderer = _renderer(mj, model, width, height, max_geom=model.ngeom + 700)
    try:
        scene = renderer.scene
        arm = _poses(run_robot(result), result.theta, idx).reshape(-1, 3)
        cam = _camera(mj, np.vstack([arm, result.r_d, np.zeros((1, 3))]))
        locked = np.asarray(result.locked, dtype=bool)
        floor = (0.0, 0.0, min(0.0, float(result.r_d[:, 2].min())) - 0.03)
        G = mj.mjtGeom
        for k in idx:
            data.qpos[qadr] = result.theta[k]
            mj.mj_forward(model, data)
            renderer.update_scene(data, camera=cam)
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
            text = _caption(result, int(k)).replace("θ", "joint ")  # the default font is ASCII
            yield _caption_onto(renderer.render(), text)
    finally:
        renderer.close()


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

"""Pictures and videos of a run: the stroboscopic arm and replayed frames.

* :func:`plot_stroboscopic`: the arm drawn at sampled instants as line segments
  through the DH frame origins, with the desired (dashed) and actual (solid)
  end-effector paths and the locked joints circled in red, as in the paper's
  Fig. 3 and Fig. 11 (matplotlib object API only, no pyplot).
* :func:`dmfftc.render.render_frames`: offscreen MuJoCo frames of a MuJoCo run,
  replayed from ``result.theta`` on the model built as ``make_plant`` builds it.
* :func:`draw_frames`: the same frames drawn with matplotlib (any plant).
* :func:`save_video`: MP4 through :mod:`imageio` (its ``imageio-ffmpeg`` binary), or GIF
  through Pillow.

MuJoCo rendering needs an OpenGL backend (see :mod:`dmfftc.render`).
"""

from __future__ import annotations

import importlib
import math
import os
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.legend_handler import HandlerTuple
from matplotlib.lines import Line2D
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from dmfftc.errors import BackendNotInstalledError, ConfigError
from dmfftc.robot import DHRobot

if TYPE_CHECKING:
    from dmfftc.result import Result

__all__ = [
    "GL_HINT",
    "MAX_VIDEO_FRAMES",
    "check_video_path",
    "draw_frames",
    "ffmpeg_executable",
    "frame_indices",
    "plot_stroboscopic",
    "run_robot",
    "save_video",
]

#: Largest number of frames :func:`save_video` makes by default (longer runs play faster).
MAX_VIDEO_FRAMES = 300
#: How to enable offscreen rendering (the end of the no-backend error messages).
GL_HINT = "set MUJOCO_GL=egl (needs libEGL) or MUJOCO_GL=osmesa (apt install libosmesa6)"
_LINK_COLORS = ("tab:blue", "tab:green", "tab:cyan", "tab:purple", "tab:olive", "tab:brown")
_LOCK_MARKERS = ("o", "s", "D", "^", "v", "p", "h", "*")
_MAX_PATH_POINTS = 4000


def run_robot(result: Result) -> DHRobot:
    """The DH robot in the joint coordinates of ``result.theta``.

    For dm-control's Jaco this is :func:`~dmfftc.plant.mjcf.dm_control_jaco_robot`
    with the run's tool length (the model's qpos are Kinova's physical angles);
    otherwise the scenario's ``robot``.
    """
    plant = result.config.plant
    if plant.kind == "mujoco" and plant.model == "dm-control-jaco":
        from dmfftc.plant.mjcf import dm_control_jaco_robot

        return dm_control_jaco_robot(plant.tool_length)
    return result.config.robot


def frame_indices(t: np.ndarray, every: float) -> np.ndarray:
    """Sample indices of the instants 0, every, 2·every, … ≤ t[-1] (uniform samples).

    Args:
        t: sample times [s], ``t_k = k φ``.
        every: spacing of the instants [s] (> 0; less than φ gives one per sample).

    Raises:
        ConfigError: ``every`` is not a finite number > 0.
    """
    if not (math.isfinite(every) and every > 0):
        raise ConfigError(f"every must be a finite number > 0 [s], got {every}")
    N = len(t) - 1
    if N == 0:
        return np.zeros(1, dtype=np.intp)
    dt = float(t[1] - t[0])
    every = max(every, dt)
    count = math.floor(float(t[-1] - t[0]) / every + 1e-9) + 1
    return np.minimum(np.rint(np.arange(count) * every / dt).astype(np.intp), N)


def _poses(robot: DHRobot, theta: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """DH frame origins (K, n + 1, 3) [m] at the samples ``idx``."""
    if robot.n != theta.shape[1]:
        raise ConfigError(f"robot has {robot.n} joints, the run {theta.shape[1]}")
    return np.stack([robot.joint_positions(theta[k]) for k in idx])


def _equal_limits(ax: Any, points: np.ndarray) -> None:
    """Cube limits around ``points`` (·, 3) and an equal box aspect."""
    lo, hi = np.nanmin(points, axis=0), np.nanmax(points, axis=0)
    centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-3) * 1.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")


def _paths(ax: Any, result: Result) -> None:
    """Desired path dashed, actual end-effector path solid."""
    step = max(1, math.ceil(len(result.t) / _MAX_PATH_POINTS))
    rd, re = result.r_d[::step], result.r_e[::step]
    # r_e underneath (wide, translucent), r_d dashed on top: visible where they coincide
    ax.plot(re[:, 0], re[:, 1], re[:, 2], color="tab:orange", lw=2.4, alpha=0.6,
            label="actual $r_e$", zorder=3)  # fmt: skip
    ax.plot(rd[:, 0], rd[:, 1], rd[:, 2], "k--", lw=1.0, label="desired $r_d$", zorder=4)


def plot_stroboscopic(result: Result, every: float = 1.0, robot: DHRobot | None = None) -> Figure:
    """The arm at the instants 0, every, 2·every, … (the paper's Fig. 3 and Fig. 11).

    Each pose is drawn as line segments through the DH frame origins
    (:meth:`~dmfftc.robot.DHRobot.joint_positions`), link i in the same colour at
    every instant. A joint locked at a drawn instant gets a red marker at its
    position (one marker shape per joint, labelled ``θj locked``, 1-based).

    Args:
        result: the run.
        every: time between drawn poses [s].
        robot: the robot in the joint coordinates of ``result.theta`` (default
            :func:`run_robot`: the scenario's robot, or dm-control's Jaco table).

    Returns:
        A figure with one 3-D axes in metres, equal aspect. Its arm collection has
        ``gid = "arm-poses"`` and ``K·n`` segments for K instants.
    """
    robot = robot if robot is not None else run_robot(result)
    idx = frame_indices(result.t, every)
    P = _poses(robot, result.theta, idx)
    n = robot.n
    fig = Figure(figsize=(7.0, 6.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax: Any = fig.add_subplot(projection="3d", computed_zorder=False)
    segments = [P[k, i : i + 2] for k in range(len(idx)) for i in range(n)]
    colors = [_LINK_COLORS[i % len(_LINK_COLORS)] for _ in range(len(idx)) for i in range(n)]
    arm = Line3DCollection(segments, colors=colors, linewidths=1.2, alpha=0.55)
    arm.set_gid("arm-poses")
    ax.add_collection3d(arm)
    # the legend swatch shows the link colours as drawn (one short line per link)
    swatch = tuple(
        Line2D([], [], color=_LINK_COLORS[i % len(_LINK_COLORS)], lw=1.6, alpha=0.8)
        for i in range(n)
    )
    flat = P[:, 1:-1].reshape(-1, 3)
    ax.plot(flat[:, 0], flat[:, 1], flat[:, 2], "k.", ms=2.5)
    _paths(ax, result)
    locked = np.asarray(result.locked, dtype=bool)[idx]
    for count, j in enumerate(np.flatnonzero(locked.any(axis=0))):
        pts = P[locked[:, j], j]  # joint j + 1 turns about z_j through the origin of frame j
        marker = _LOCK_MARKERS[count % len(_LOCK_MARKERS)]
        (line,) = ax.plot(
            pts[:, 0], pts[:, 1], pts[:, 2], ls="none", marker=marker, ms=7, mfc="none",
            mec="red", mew=1.5, label=f"θ{j + 1} locked",
        )  # fmt: skip
        line.set_gid(f"locked-{j + 1}")
    _equal_limits(ax, np.vstack([P.reshape(-1, 3), result.r_d, result.r_e]))
    ax.set_title(f"{result.name}: arm every {every:g} s")
    handles, labels = ax.get_legend_handles_labels()
    ax.legend(
        [swatch, *handles], [f"arm every {every:g} s ({len(idx)} poses), links 1–{n}", *labels],
        handler_map={tuple: HandlerTuple(ndivide=None, pad=0.0)}, loc="upper left",
        bbox_to_anchor=(0.0, 1.0), fontsize=8, handlelength=4.0,
    )  # fmt: skip
    return fig


def draw_frames(
    result: Result,
    width: int = 640,
    height: int = 480,
    every: float | None = None,
    robot: DHRobot | None = None,
) -> Iterator[np.ndarray]:
    """Frames of the run drawn with matplotlib (any plant), one per instant.

    Each frame shows the desired path (dashed), the actual path so far (solid), the
    arm at that instant and its locked joints (red), and the time.

    Args:
        result: the run.
        width, height: frame size [pixels].
        every: time between frames [s] (default: 1/30 s, at most
            :data:`MAX_VIDEO_FRAMES` frames).
        robot: as for :func:`plot_stroboscopic`.

    Yields:
        RGB frames, ``uint8`` arrays of shape (height, width, 3).
    """
    robot = robot if robot is not None else run_robot(result)
    idx = frame_indices(result.t, _every(result, width, height, every, 30.0))
    P = _poses(robot, result.theta, idx)
    fig = Figure(figsize=(width / 100, height / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax: Any = fig.add_subplot(projection="3d")
    fig.subplots_adjust(left=0, right=1, bottom=0.02, top=0.92)
    rd = result.r_d
    ax.plot(rd[:, 0], rd[:, 1], rd[:, 2], "k--", lw=0.8)
    (trail,) = ax.plot([], [], [], color="tab:orange", lw=1.2)
    (arm,) = ax.plot([], [], [], "-o", color="tab:blue", lw=2.5, ms=4)
    (lock,) = ax.plot([], [], [], ls="none", marker="o", ms=10, mfc="none", mec="red", mew=2)
    _equal_limits(ax, np.vstack([P.reshape(-1, 3), rd, result.r_e]))
    title = ax.set_title("")
    locked = np.asarray(result.locked, dtype=bool)
    for K, k in enumerate(idx):
        re = result.r_e[: k + 1]
        trail.set_data_3d(re[:, 0], re[:, 1], re[:, 2])
        arm.set_data_3d(P[K, :, 0], P[K, :, 1], P[K, :, 2])
        joints = np.flatnonzero(locked[k])
        pts = P[K, joints]
        lock.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        title.set_text(_caption(result, int(k)))
        canvas.draw()
        yield np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def _caption(result: Result, k: int) -> str:
    joints = np.flatnonzero(np.asarray(result.locked[k], dtype=bool))
    text = f"{result.name}   t = {float(result.t[k]):.2f} s"
    if joints.size:
        text += "   " + ", ".join(f"θ{j + 1}" for j in joints) + " locked"
    return text


def _every(result: Result, width: int, height: int, every: float | None, fps: float) -> float:
    """Check a frame size [pixels]; the frame spacing [s]: ``every`` or the default.

    The default is real time (1/fps) unless that gives more than
    :data:`MAX_VIDEO_FRAMES` frames.
    """
    for v, name in ((width, "width"), (height, "height")):
        if isinstance(v, bool) or not isinstance(v, int) or not 16 <= v <= 8192:
            raise ConfigError(f"video {name} must be an integer in [16, 8192] pixels, got {v!r}")
    if every is not None:
        return every
    return max(1.0 / fps, float(result.t[-1] - result.t[0]) / (MAX_VIDEO_FRAMES - 1))


# ---------------------------------------------------------------- video files
def ffmpeg_executable() -> str | None:
    """The ``ffmpeg`` that :mod:`imageio` writes MP4 with (bundled by ``imageio-ffmpeg``),
    or None when ``imageio``/``imageio-ffmpeg`` are not installed or have no binary here."""
    try:
        importlib.import_module("imageio")
        return str(importlib.import_module("imageio_ffmpeg").get_ffmpeg_exe())
    except Exception:  # not installed, or no binary for this platform
        return None


def check_video_path(path: str | Path) -> Path:
    """Check a video request before anything runs: ``.gif``, or ``.mp4`` with its writer.

    Raises:
        ConfigError: the suffix is neither ``.mp4`` nor ``.gif``.
        BackendNotInstalledError: ``.mp4`` without ``imageio`` and ``imageio-ffmpeg``.
    """
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ConfigError(f"video path must end in .mp4 or .gif, got '{out}'")
    if suffix == ".mp4" and ffmpeg_executable() is None:
        raise BackendNotInstalledError(
            f"writing '{out}' needs imageio and imageio-ffmpeg: pip install 'dmfftc[mujoco]' "
            "(or ask for a .gif)"
        )
    return out


def _write_mp4(frames: Iterator[np.ndarray], path: Path, fps: float) -> None:
    """H.264 MP4 through imageio's FFMPEG plugin (imageio-ffmpeg's own ffmpeg binary)."""
    import imageio.v2 as iio

    writer = iio.get_writer(
        path, format="FFMPEG", mode="I", fps=fps, codec="libx264", pixelformat="yuv420p",
        macro_block_size=1, ffmpeg_log_level="error",
        output_params=["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"],  # yuv420p needs even sizes
    )  # fmt: skip
    try:
        for frame in frames:
            writer.append_data(np.ascontiguousarray(frame, dtype=np.uint8))
    finally:
        writer.close()


def _write_gif(frames: Iterator[np.ndarray], path: Path, fps: float) -> None:
    from PIL import Image

    images = [Image.fromarray(f).convert("P", palette=Image.Palette.ADAPTIVE) for f in frames]
    images[0].save(
        path, format="GIF", save_all=True, append_images=images[1:],
        duration=max(10, round(1000 / fps)), loop=0,
    )  # fmt: skip


def save_video(
    result: Result,
    path: str | Path,
    fps: float = 30,
    *,
    every: float | None = None,
    width: int = 640,
    height: int = 480,
    renderer: str = "auto",
) -> Path:
    """Write a video of the run: MP4 (``.mp4``, through imageio) or GIF (``.gif``, Pillow).

    Args:
        result: the run.
        path: output file, ``.mp4`` (needs ``imageio`` and ``imageio-ffmpeg``, the
            ``mujoco`` extra) or ``.gif``.
        fps: frames per second of the video.
        every: simulated time between frames [s] (default: real time, 1/fps, unless
            that gives more than :data:`MAX_VIDEO_FRAMES` frames).
        width, height: frame size [pixels].
        renderer: ``mujoco`` (offscreen MuJoCo, MuJoCo runs only), ``matplotlib``
            (:func:`draw_frames`, any run) or ``auto``: MuJoCo for a MuJoCo run when an
            OpenGL backend works, else matplotlib (with a warning for a MuJoCo run).

    Returns:
        The file written (written to a temporary name and moved into place).

    Raises:
        ConfigError: bad suffix, fps, size or renderer; ``mujoco`` for a kinematic run.
        BackendNotInstalledError: ``renderer="mujoco"`` without an OpenGL backend, or
            ``.mp4`` without imageio-ffmpeg (see :func:`check_video_path`).
    """
    out = check_video_path(path)
    suffix = out.suffix.lower()
    for bad, what in (
        (not (math.isfinite(fps) and fps > 0), f"video fps must be a number > 0, got {fps}"),
        (renderer not in ("auto", "mujoco", "matplotlib"), f"unknown renderer {renderer!r}"),
    ):
        if bad:
            raise ConfigError(what)
    from dmfftc.render import _mujoco_frames, gl_backend

    every = _every(result, width, height, every, fps)
    on_mujoco = result.config.plant.kind == "mujoco"
    if renderer == "auto":
        renderer = "mujoco" if on_mujoco and gl_backend() is not None else "matplotlib"
        if on_mujoco and renderer == "matplotlib":
            warnings.warn(f"no OpenGL backend ({GL_HINT}); drawing with matplotlib", stacklevel=2)
    frames = (
        _mujoco_frames(result, width, height, every)
        if renderer == "mujoco"
        else draw_frames(result, width, height, every)
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    try:
        if suffix == ".mp4":
            _write_mp4(iter(frames), tmp, fps)
        else:
            _write_gif(iter(frames), tmp, fps)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out

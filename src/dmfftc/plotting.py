"""Matplotlib figures (PNG) of one simulation run of the DMFFTC tracking controller.

Only the object API of matplotlib is used (:class:`matplotlib.figure.Figure`), so the
module never touches pyplot's global state or the backend selection. Joints are
numbered from 1 in everything a user reads (titles, labels, legends): the joint
with array index 2 is shown as ``θ3``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from dmfftc.fault_lanes import draw_fault_lanes as _shade
from dmfftc.fault_lanes import fault_spans as fault_spans  # re-exported (public here before)
from dmfftc.fault_lanes import outside_legend as _legend

MAX_POINTS = 4000
"""Largest number of samples drawn per series (long runs are subsampled)."""

_AXES = ("x", "y", "z")
_ROUNDOFF = float(np.finfo(float).eps)
_ROUNDOFF_FACTOR = 1e3  # |ỹ| below 1000 ε·max|θ| is reported as round-off


class RunLike(Protocol):
    """What the plotting functions need from a simulation result (N+1 samples, n joints)."""

    @property
    def name(self) -> str: ...  # scenario name, used in titles
    @property
    def t(self) -> np.ndarray: ...  # (N+1,) sample times [s]
    @property
    def theta(self) -> np.ndarray: ...  # (N+1, n) measured joint angles [rad]
    @property
    def command(self) -> np.ndarray: ...  # (N+1, n) commanded joint velocities [rad/s]
    @property
    def r_d(self) -> np.ndarray: ...  # (N+1, 3) desired end-effector position [m]
    @property
    def r_e(self) -> np.ndarray: ...  # (N+1, 3) actual end-effector position [m]
    @property
    def J_est(self) -> np.ndarray: ...  # (N+1, 3, n) estimated Jacobian
    @property
    def locked(self) -> np.ndarray: ...  # (N+1, n) bool, joint locked at that sample
    @property
    def speed_limit(self) -> np.ndarray: ...  # (N+1, n) speed limit [rad/s], inf if none
    @property
    def error_mm(self) -> np.ndarray: ...  # (N+1,) ||r_d - r_e|| [mm]
    def true_jacobian(self) -> np.ndarray: ...  # (N+1, 3, n) true Jacobian


def _indices(res: RunLike) -> np.ndarray:
    """Sample indices to draw: at most ~MAX_POINTS, first/last and fault switches kept."""
    n_samples = len(res.t)
    if n_samples <= MAX_POINTS:
        return np.arange(n_samples)
    idx = np.linspace(0, n_samples - 1, MAX_POINTS).astype(np.intp)
    faults = np.concatenate([np.asarray(res.locked, bool), ~np.isfinite(res.speed_limit)], axis=1)
    switch = np.flatnonzero(np.any(faults[1:] != faults[:-1], axis=1))
    return np.unique(np.concatenate([idx, switch, switch + 1]))


def _jlabel(j: int) -> str:
    """User-facing (1-based) label of the joint with array index ``j``."""
    return f"θ{j + 1}"


def _time_axes(title: str) -> tuple[Figure, Axes]:
    """New figure with one time axes (x label ``t [s]``, grid) and the given title."""
    fig = Figure(figsize=(8.0, 4.5), layout="constrained")
    ax = fig.add_subplot()
    ax.set_xlabel("t [s]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    return fig, ax


def plot_path(res: RunLike) -> Figure:
    """3-D desired (dashed) vs actual end-effector path.

    Args:
        res: Simulation result (see :class:`RunLike`).

    Returns:
        Figure with one 3-D axes, coordinates in [mm], roughly equal aspect.
    """
    idx = _indices(res)
    rd = 1e3 * np.asarray(res.r_d)[idx, :3]
    re = 1e3 * np.asarray(res.r_e)[idx, :3]
    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    # r_e underneath (wide, translucent), r_d dashed on top: both visible where they coincide
    ax.plot(re[:, 0], re[:, 1], re[:, 2], color="tab:blue", lw=2.4, alpha=0.5,
            label="actual $r_e$", zorder=1)  # fmt: skip
    ax.plot(rd[:, 0], rd[:, 1], rd[:, 2], "k--", lw=1.0, label="desired $r_d$", zorder=2)
    both = np.vstack([rd, re])
    lo, hi = np.nanmin(both, axis=0), np.nanmax(both, axis=0)
    center, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1.0)
    for set_lim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), center, strict=True):
        set_lim(c - half, c + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set(
        xlabel="x [mm]", ylabel="y [mm]", zlabel="z [mm]", title=f"{res.name}: end-effector path"
    )
    ax.legend(loc="upper left")
    return fig


def plot_error(res: RunLike) -> Figure:
    """Tracking error norm and per-axis errors over time, with fault intervals shaded.

    Locked intervals are shaded light red, speed-limited ones light orange, each
    labelled with the (1-based) joints concerned, e.g. ``"θ3 locked"``.

    Args:
        res: Simulation result (see :class:`RunLike`).

    Returns:
        Figure with two axes: ``||r_d - r_e||`` [mm] and ``r_d - r_e`` per axis [mm] vs t [s].
    """
    idx = _indices(res)
    t = np.asarray(res.t, dtype=float)
    err = 1e3 * (np.asarray(res.r_d) - np.asarray(res.r_e))[idx, :3]
    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    ax0, ax1 = fig.subplots(2, 1, sharex=True)
    ax0.plot(t[idx], np.asarray(res.error_mm)[idx], color="k", lw=1.0, label="$\\|r_d - r_e\\|$")
    for k, c in enumerate(("tab:blue", "tab:green", "tab:purple")):
        ax1.plot(t[idx], err[:, k], color=c, lw=1.0, label=f"$e_{_AXES[k]}$")
    for ax in (ax0, ax1):
        _shade(ax, res)
        ax.grid(True, alpha=0.3)
    ax0.set(ylabel="tracking error [mm]", title=f"{res.name}: tracking error")
    ax1.set(ylabel="axis error $r_d - r_e$ [mm]", xlabel="t [s]")
    _legend(ax0)
    _legend(ax1)
    return fig


def plot_joint_angles(res: RunLike) -> Figure:
    """Measured joint angles θ1..θn over time, locked intervals shaded light red.

    Args:
        res: Simulation result (see :class:`RunLike`).

    Returns:
        Figure with one axes: θ_i [rad] vs t [s].
    """
    idx = _indices(res)
    t = np.asarray(res.t, dtype=float)
    theta = np.asarray(res.theta)[idx]
    fig, ax = _time_axes(f"{res.name}: joint angles")
    for j in range(theta.shape[1]):
        ax.plot(t[idx], theta[:, j], lw=1.0, label=_jlabel(j))
    _shade(ax, res)
    ax.set_ylabel("joint angle [rad]")
    _legend(ax)
    return fig


def plot_joint_velocities(res: RunLike) -> Figure:
    """Commanded joint velocities θ̇1..θ̇n over time, finite speed limits as dotted ±lines
    and the fault windows in lanes at the top (as in :func:`plot_error`).

    The last sample (a zero placeholder, no command is issued there) shows the previous
    command, consistent with the zero-order hold of the commands.

    Args:
        res: Simulation result (see :class:`RunLike`).

    Returns:
        Figure with one axes: commanded θ̇_i [rad/s] vs t [s].
    """
    idx = _indices(res)
    t = np.asarray(res.t, dtype=float)[idx]
    cmd = np.array(res.command, dtype=float)
    if len(cmd) > 1:  # the last row is a zero placeholder: hold the last command instead
        cmd[-1] = cmd[-2]
    cmd = cmd[idx]
    lim = np.asarray(res.speed_limit, dtype=float)[idx]
    fig, ax = _time_axes(f"{res.name}: commanded joint velocities")
    for j in range(cmd.shape[1]):
        (line,) = ax.plot(t, cmd[:, j], lw=1.0, label=_jlabel(j))
        finite = np.isfinite(lim[:, j])
        if finite.any():
            bound = np.where(finite, lim[:, j], np.nan)
            kw: dict[str, Any] = {"color": line.get_color(), "ls": ":", "lw": 1.2}
            ax.plot(t, bound, label=f"{_jlabel(j)} speed limit", **kw)
            ax.plot(t, -bound, **kw)
    _shade(ax, res)
    ax.set_ylabel("commanded joint velocity [rad/s]")
    _legend(ax)
    return fig


def _check_joint(joint: int, n: int) -> int:
    """Validate a 1-based joint number and return its array index."""
    if isinstance(joint, bool) or not isinstance(joint, int | np.integer) or not 1 <= joint <= n:
        raise ValueError(f"joint must be an integer in 1..{n} (1-based), got {joint!r}")
    return int(joint) - 1


def plot_jacobian_column(
    res: RunLike, joint: int, true_jacobian: np.ndarray | None = None
) -> Figure:
    """Estimated (solid) vs true (dashed) Jacobian column of one joint over time (Fig. 7d).

    Args:
        res: Simulation result (see :class:`RunLike`).
        joint: Joint number, 1-based (1..n).
        true_jacobian: Optional precomputed ``res.true_jacobian()`` (N+1, 3, n), to
            avoid recomputing it when several columns are plotted.

    Returns:
        Figure with one axes: the 3 entries of column ``joint`` [m/rad] vs t [s], with
        the intervals where that joint is locked shaded light red.

    Raises:
        ValueError: If ``joint`` is not in 1..n.
    """
    J_est = np.asarray(res.J_est)
    j = _check_joint(joint, J_est.shape[2])
    J_true = np.asarray(res.true_jacobian() if true_jacobian is None else true_jacobian)
    idx = _indices(res)
    t = np.asarray(res.t, dtype=float)
    fig, ax = _time_axes(f"{res.name}: column {j + 1} ({_jlabel(j)}) of estimated vs true Jacobian")
    for k, c in enumerate(("tab:blue", "tab:green", "tab:purple")):
        name = f"$J_{{{_AXES[k]},{j + 1}}}$"
        ax.plot(t[idx], J_est[idx, k, j], color=c, lw=1.2, label=f"{name} estimated")
        ax.plot(t[idx], J_true[idx, k, j], color=c, lw=1.2, ls="--", label=f"{name} true")
    _shade(ax, res, joints=[j])
    ax.set_ylabel(f"Jacobian column {j + 1} [m/rad]")
    _legend(ax)
    return fig


def plot_observer(res: Any) -> Figure:
    """The paper's Fig. 10 for a ``detect`` run: tracking error, ỹ_r, diag(Λ̃) over time.

    Args:
        res: a :class:`~dmfftc.result.Result` with ``sigma_hat``, ``y_tilde`` and
            ``lambda_tilde`` (a run with ``detect``).

    Returns:
        Figure with three axes sharing the time axis; the detections are marked.
    """
    if getattr(res, "y_tilde", None) is None:
        raise ValueError("plot_observer needs a run with detect = true")
    idx = _indices(res)
    t = np.asarray(res.t, dtype=float)
    fig = Figure(figsize=(8.0, 7.5), layout="constrained")
    ax0, ax1, ax2 = fig.subplots(3, 1, sharex=True)
    ax0.plot(t[idx], np.asarray(res.error_mm)[idx], color="k", lw=1.0)
    ax0.set(ylabel="tracking error [mm]", title=f"{res.name}: joint-state observer")
    n = np.asarray(res.theta).shape[1]
    y = np.abs(np.asarray(res.y_tilde, dtype=float))[idx]
    floor = _ROUNDOFF * max(float(np.abs(np.asarray(res.theta)).max()), 1.0)
    at_roundoff = float(y.max(initial=0.0)) <= _ROUNDOFF_FACTOR * floor
    if at_roundoff:  # six lines of noise say less than their envelope
        top = y.max(axis=1)
        ax1.semilogy(t[idx], np.where(top > 0, top, np.nan), color="0.2", lw=0.8,
                     label=r"$\max_j |\tilde y_{r,j}|$")  # fmt: skip
    for j in range(n):
        if not at_roundoff:
            line = np.where(y[:, j] > 0, y[:, j], np.nan)
            ax1.semilogy(t[idx], line, lw=1.0, label=_jlabel(j))
        ax2.plot(t[idx], np.asarray(res.lambda_tilde)[idx, j], lw=1.0, label=_jlabel(j))
    ax1.axhline(floor, color="0.4", lw=0.8, ls="--", label="round-off of θ (ε·max|θ|)")
    positive = y[y > 0]
    low = min(floor, float(np.percentile(positive, 1)) if positive.size else floor)
    ax1.set_ylim(low / 30, max(float(y.max(initial=0.0)), floor) * 30)
    if at_roundoff:
        ax1.text(
            0.01, 0.05, f"|ỹ_r| ≤ {float(y.max(initial=0.0)):.1g} rad: round-off, the observer's "
            "θ̂ equals θ_r (ideal encoders)", transform=ax1.transAxes, fontsize=8,
            ha="left", va="bottom", bbox={"facecolor": "white", "alpha": 0.85, "lw": 0},
        )  # fmt: skip
    ax1.set(ylabel=r"$|\tilde y_r|$ [rad] (log)")
    ax2.set(ylabel=r"diag $\tilde\Lambda$ = 1 − σ̂", xlabel="t [s]")
    for ax in (ax0, ax1, ax2):
        _shade(ax, res)
        for ev in res.detections:  # listed once, in the top legend
            text = f"θ{ev.joint} detected {ev.kind} at {ev.detected_s:g} s"
            ax.axvline(
                ev.detected_s, color="k", lw=0.9, ls="--", label=text if ax is ax0 else "_",
            )  # fmt: skip
        ax.grid(True, alpha=0.3)
        _legend(ax)
    return fig


def save_figures(
    res: RunLike, directory: Path, jacobian_joint: int | None = None, dpi: int = 110
) -> dict[str, Path]:
    """Write the five standard PNG figures of a run into ``directory``.

    Files: ``path.png``, ``error.png``, ``joint_angles.png``, ``joint_velocities.png`` and
    ``jacobian_col{j}.png``.

    Args:
        res: Simulation result (see :class:`RunLike`).
        directory: Output directory (created if missing).
        jacobian_joint: 1-based joint whose Jacobian column is plotted; defaults to the
            first joint that is ever locked, else 3 if n >= 3, else 1.
        dpi: Resolution of the PNG files [dots per inch].

    Returns:
        Mapping from figure name (``"path"``, ``"error"``, ``"joint_angles"``,
        ``"joint_velocities"``, ``"jacobian_col{j}"``) to the written file path.

    Raises:
        ValueError: If ``jacobian_joint`` is not in 1..n (checked before writing anything).
    """
    n = np.asarray(res.theta).shape[1]
    if jacobian_joint is None:
        ever = np.flatnonzero(np.asarray(res.locked, dtype=bool).any(axis=0))
        jacobian_joint = int(ever[0]) + 1 if ever.size else (3 if n >= 3 else 1)
    jj = _check_joint(jacobian_joint, n) + 1
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    makers = {
        "path": lambda: plot_path(res),
        "error": lambda: plot_error(res),
        "joint_angles": lambda: plot_joint_angles(res),
        "joint_velocities": lambda: plot_joint_velocities(res),
        f"jacobian_col{jj}": lambda: plot_jacobian_column(res, jj),
    }
    if getattr(res, "y_tilde", None) is not None:
        makers["observer"] = lambda: plot_observer(res)
    out: dict[str, Path] = {}
    for name, make in makers.items():
        path = directory / f"{name}.png"
        make().savefig(path, dpi=dpi)
        out[name] = path
    return out

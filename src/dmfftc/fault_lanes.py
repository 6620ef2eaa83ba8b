"""Fault windows drawn on time axes: one lane per joint and kind, one band per window.

Every figure with a time axis (:mod:`dmfftc.plotting`, ``dmfftc compare``'s overlay)
shows the faults the same way: each (joint, kind) that is ever faulty gets its own
horizontal lane at the top of the axes, each window a band in it labelled in the plot
(``"θ3 locked [10, 20) s"``), the y-range is widened so no data lies under the lanes,
and legends go outside the axes so that nothing hides a label. Windows are half-open
everywhere a user reads them: ``[a, b) s``, and ``[a, ∞) s`` when the fault lasts to the
end of the run. Joints are 1-based in every label.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes

__all__ = [
    "FaultWindow",
    "draw_fault_lanes",
    "fault_spans",
    "fault_windows",
    "interval_text",
    "outside_legend",
]

LOCK_COLOR = "tab:red"
LIMIT_COLOR = "tab:orange"


def fault_spans(mask: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    """Time intervals of the contiguous ``True`` runs of a sampled boolean mask.

    A run covering samples ``i..j`` (inclusive) is reported as the half-open interval
    ``[t[i], t[j + 1])``, i.e. it ends at the first sample where the mask is ``False``
    again; a run reaching the last sample ends at ``t[-1]``.

    Args:
        mask: (N+1,) boolean mask (e.g. ``res.locked[:, j]``).
        t: (N+1,) sample times [s].

    Returns:
        List of ``(start, end)`` times [s] in increasing order (empty if never ``True``).

    Raises:
        ValueError: If ``mask`` and ``t`` are not 1-D arrays of the same length.
    """
    m = np.asarray(mask, dtype=bool)
    tt = np.asarray(t, dtype=float)
    if m.ndim != 1 or tt.shape != m.shape:
        raise ValueError(f"mask and t must be 1-D of equal length, got {m.shape} and {tt.shape}")
    edges = np.diff(np.concatenate(([0], m.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.minimum(np.flatnonzero(edges == -1), len(tt) - 1)  # first index after a run
    return list(zip(tt[starts].tolist(), tt[stops].tolist(), strict=True))


def interval_text(start: float, end: float, t_end: float | None = None) -> str:
    """A time window in the notation used everywhere a user reads one: ``[a, b) s``.

    Windows are half-open (the joint is faulty from ``a`` up to, not including, ``b``);
    a window still open at the end of the run (``end >= t_end``) or never closing
    (``end = inf``) reads ``[a, ∞) s``.
    """
    if not math.isfinite(end) or (t_end is not None and end >= t_end):
        return f"[{start:g}, ∞) s"
    return f"[{start:g}, {end:g}) s"


@dataclass(frozen=True)
class FaultWindow:
    """One contiguous fault window of one joint, as drawn in the figures.

    Attributes:
        joint: joint number, 1-based.
        kind: ``"locked"`` or ``"speed-limited"``.
        start, end: the half-open window ``[start, end)`` [s] (``end`` is ``t[-1]`` when
            the fault lasts to the end of the run).
        open_end: the fault still holds at the last sample.
    """

    joint: int
    kind: str
    start: float
    end: float
    open_end: bool

    @property
    def label(self) -> str:
        """The text drawn in the lane, e.g. ``"θ3 locked [10, 20) s"``."""
        window = interval_text(self.start, math.inf if self.open_end else self.end)
        return f"θ{self.joint} {self.kind} {window}"


def fault_windows(res: Any, joints: Sequence[int] | None = None) -> list[FaultWindow]:
    """Every lock and speed-limit window of every joint (or of ``joints``, 0-based).

    For a ``detect`` run (``res.believed_locked`` set) also the windows where the
    detector believed the joint locked (kind ``"believed locked"``): the controller acted
    on those, not on the true schedule. Ordered by joint, then kind (locked,
    speed-limited, believed locked), then start time.
    """
    t = np.asarray(res.t, dtype=float)
    locked = np.asarray(res.locked, dtype=bool).reshape(len(t), -1)
    limited = np.isfinite(np.asarray(res.speed_limit, dtype=float)).reshape(len(t), -1)
    kinds = [("locked", locked), ("speed-limited", limited)]
    believed = getattr(res, "believed_locked", None)
    if believed is not None:
        kinds.append(("believed locked", np.asarray(believed, dtype=bool).reshape(len(t), -1)))
    cols = range(locked.shape[1]) if joints is None else joints
    out = []
    for j in cols:
        for kind, masks in kinds:
            for start, end in fault_spans(masks[:, j], t):
                out.append(FaultWindow(j + 1, kind, start, end, bool(masks[-1, j])))
    return out


_LANE_HEIGHT = 0.075
"""Height of one fault lane [fraction of the axes height]."""
_MAX_LABELS = 6
"""A lane with more windows than this labels only its first one, with the count."""
_COLORS = {"locked": LOCK_COLOR, "speed-limited": LIMIT_COLOR, "believed locked": "tab:purple"}


def draw_fault_lanes(ax: Axes, res: Any, joints: Sequence[int] | None = None) -> list[FaultWindow]:
    """Draw one lane per faulty joint and kind at the top of ``ax``, one band per window.

    Each (joint, kind) that is ever faulty gets its own horizontal lane (a strip of
    :data:`_LANE_HEIGHT` of the axes height, from the top down); each window is a band
    in that lane, labelled in the plot with the joint (1-based), the kind and the
    window (``"θ3 locked [10, 20) s"``), and its edges are marked by thin vertical
    lines through the data. The y-limits are widened so that no data lies under the
    lanes, and no legend is placed inside the axes, so nothing hides the labels.

    A ``detect`` run also gets a lane per joint the detector believed locked (purple).
    A lane with more than :data:`_MAX_LABELS` windows labels only its first, with the
    count. Bands have ``gid = "fault:<joint>:<kind>:<start>"``; the label texts ``gid =
    "fault-label:<joint>:<kind>:<start>"``.

    Returns:
        The windows drawn.
    """
    windows = fault_windows(res, joints)
    if not windows:
        return windows
    lanes = list(dict.fromkeys((w.joint, w.kind) for w in windows))
    h = min(_LANE_HEIGHT, 0.4 / len(lanes))
    y0, y1 = ax.get_ylim()
    free = 1.0 - len(lanes) * h - 0.02
    if ax.get_yscale() == "log":
        ax.set_ylim(y0, y0 * (y1 / y0) ** (1.0 / free))
    else:
        ax.set_ylim(y0, y0 + (y1 - y0) / free)
    count = {lane: sum((w.joint, w.kind) == lane for w in windows) for lane in lanes}
    first: set[tuple[int, str]] = set()
    for w in windows:
        lane = lanes.index((w.joint, w.kind))
        top = 1.0 - lane * h
        color = _COLORS[w.kind]
        key = f"{w.joint}:{w.kind}:{w.start:g}"
        band = ax.axvspan(
            w.start, w.end, ymin=top - 0.92 * h, ymax=top, color=color, alpha=0.3, lw=0
        )
        band.set_gid(f"fault:{key}")
        band.set_label(f"_{w.label}")  # labelled in the plot, kept out of legends
        if w.kind != "believed locked":  # the true faults' edges, through the data
            for x in (w.start, *(() if w.open_end else (w.end,))):
                ax.axvline(x, color=color, lw=0.6, ls=":", alpha=0.8, label="_fault edge")
        crowded = count[(w.joint, w.kind)] > _MAX_LABELS
        if crowded and (w.joint, w.kind) in first:
            continue
        first.add((w.joint, w.kind))
        label = f"θ{w.joint} {w.kind}: {count[(w.joint, w.kind)]} windows" if crowded else w.label
        text = ax.text(
            w.start, top - 0.46 * h, f" {label}", transform=ax.get_xaxis_transform(),
            va="center", ha="left", fontsize=7, color="black", clip_on=True,
        )  # fmt: skip
        text.set_gid(f"fault-label:{key}")
    return windows


def outside_legend(ax: Axes, **kwargs: Any) -> None:
    """Legend of the labelled lines, outside the axes on the right (never over data)."""
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    if unique:
        kwargs.setdefault("fontsize", 8)
        ax.legend(
            list(unique.values()), list(unique.keys()), loc="upper left",
            bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, **kwargs,
        )  # fmt: skip

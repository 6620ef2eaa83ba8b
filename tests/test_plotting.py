"""Tests of dmfftc.plotting on a synthetic run object (no simulation needed)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from dmfftc.plotting import (
    fault_spans,
    plot_error,
    plot_jacobian_column,
    plot_joint_angles,
    plot_joint_velocities,
    save_figures,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@dataclass
class FakeRun:
    """Duck-typed stand-in for a simulation result."""

    name: str
    t: np.ndarray
    theta: np.ndarray
    command: np.ndarray
    r_d: np.ndarray
    r_e: np.ndarray
    J_est: np.ndarray
    locked: np.ndarray
    speed_limit: np.ndarray
    error_mm: np.ndarray
    J_true: np.ndarray
    calls: list[int] = field(default_factory=list)

    def true_jacobian(self) -> np.ndarray:
        self.calls.append(1)
        return self.J_true


def make_run(n_steps: int = 500, n: int = 6, tau: float = 0.01) -> FakeRun:
    """Synthetic run: lock of joint index 2 on [1.5, 3.0) s, speed limit on index 4 from 2 s."""
    t = tau * np.arange(n_steps + 1)
    rng = np.random.default_rng(0)
    phase = rng.uniform(0, np.pi, n)
    theta = 0.5 * np.sin(0.8 * t[:, None] + phase)
    command = np.vstack([np.diff(theta, axis=0) / tau, np.zeros((1, n))])
    circle = np.stack([np.cos(t), np.sin(t), 0.1 * t], axis=1)
    r_d = np.array([0.4, 0.0, 0.3]) + 0.05 * circle
    r_e = r_d + 1e-4 * rng.standard_normal(r_d.shape)
    J_true = np.sin(t[:, None, None] + np.arange(3 * n).reshape(1, 3, n))
    J_est = J_true + 0.05 * np.exp(-t)[:, None, None]
    locked = np.zeros((n_steps + 1, n), dtype=bool)
    locked[(t >= 1.5) & (t < 3.0), 2] = True
    speed_limit = np.full((n_steps + 1, n), np.inf)
    speed_limit[t >= 2.0, 4] = 0.2
    error_mm = 1e3 * np.linalg.norm(r_d - r_e, axis=1)
    return FakeRun(
        "fake", t, theta, command, r_d, r_e, J_est, locked, speed_limit, error_mm, J_true
    )


@pytest.fixture
def run() -> FakeRun:
    return make_run()


def test_save_figures_writes_five_pngs(run: FakeRun, tmp_path: Path) -> None:
    out = save_figures(run, tmp_path / "figs")
    assert set(out) == {"path", "error", "joint_angles", "joint_velocities", "jacobian_col3"}
    for name, path in out.items():
        assert path == tmp_path / "figs" / f"{name}.png"
        data = path.read_bytes()
        assert len(data) > 1000
        assert data[:8] == PNG_SIGNATURE
    assert len(run.calls) == 1  # true Jacobian computed once


def test_save_figures_default_joint_without_locks(run: FakeRun, tmp_path: Path) -> None:
    run.locked[:] = False
    assert "jacobian_col3" in save_figures(run, tmp_path)
    run.locked[10:20, 5] = True
    assert "jacobian_col6" in save_figures(run, tmp_path)
    assert "jacobian_col1" in save_figures(run, tmp_path, jacobian_joint=1)


def test_save_figures_rejects_bad_joint_before_writing(run: FakeRun, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"1\.\.6"):
        save_figures(run, tmp_path / "none", jacobian_joint=9)
    assert not (tmp_path / "none").exists()


def test_fault_spans_exact() -> None:
    t = 0.1 * np.arange(10)
    mask = np.array([1, 1, 0, 0, 1, 0, 0, 1, 1, 1], dtype=bool)
    spans = fault_spans(mask, t)
    expected = [(0.0, 0.2), (0.4, 0.5), (0.7, 0.9)]
    assert len(spans) == len(expected)
    for (a, b), (ea, eb) in zip(spans, expected, strict=True):
        assert abs(a - ea) < 1e-12
        assert abs(b - eb) < 1e-12
    assert fault_spans(np.zeros(10, dtype=bool), t) == []
    assert fault_spans(np.ones(10, dtype=bool), t) == [(0.0, 0.9)]


def test_fault_spans_shape_mismatch() -> None:
    with pytest.raises(ValueError):
        fault_spans(np.ones(3, dtype=bool), np.arange(4.0))


@pytest.mark.parametrize("joint", [0, 7, -1])
def test_jacobian_column_rejects_out_of_range(run: FakeRun, joint: int) -> None:
    with pytest.raises(ValueError, match=r"1\.\.6") as info:
        plot_jacobian_column(run, joint)
    assert "\n" not in str(info.value)


def test_jacobian_column_accepts_precomputed(run: FakeRun) -> None:
    fig = plot_jacobian_column(run, 3, true_jacobian=run.J_true)
    assert run.calls == []
    assert [p.get_gid() for p in fig.axes[0].patches] == ["fault:3:locked:1.5"]


def _labels(fig_axes: object) -> list[str]:
    ax = fig_axes
    labels = [p.get_label() for p in ax.patches]  # type: ignore[attr-defined]
    legend = ax.get_legend()  # type: ignore[attr-defined]
    if legend is not None:
        labels += [txt.get_text() for txt in legend.get_texts()]
    labels += [txt.get_text() for txt in ax.texts]  # type: ignore[attr-defined]
    return labels


def test_error_figure_labels_one_based_joints(run: FakeRun) -> None:
    fig = plot_error(run)
    labels = _labels(fig.axes[0])
    assert any("θ3" in s and "locked" in s for s in labels)
    assert any("θ5" in s and "speed-limited" in s for s in labels)
    assert not any("θ2 " in s or "θ4 " in s for s in labels)


def test_joint_figures_labels(run: FakeRun) -> None:
    angles = plot_joint_angles(run)
    drawn = [ln.get_label() for ln in angles.axes[0].lines if not ln.get_label().startswith("_")]
    assert drawn == [f"θ{i}" for i in range(1, 7)]
    vel = plot_joint_velocities(run)
    names = [str(ln.get_label()) for ln in vel.axes[0].lines]
    assert "θ5 speed limit" in names
    assert sum("speed limit" in s for s in names) == 1


def test_long_run_is_subsampled(tmp_path: Path) -> None:
    long_run = make_run(n_steps=20_000, tau=0.001)
    fig = plot_error(long_run)
    x = fig.axes[0].lines[0].get_xdata()
    assert len(x) <= 4100
    assert x[0] == long_run.t[0]
    assert x[-1] == long_run.t[-1]


def _bands(ax: object) -> dict[str, tuple[float, float, float, float]]:
    """gid -> (x0, x1, y0, y1) of every fault band; x in data [s], y in axes fraction."""
    out = {}
    for p in ax.patches:  # type: ignore[attr-defined]
        gid = p.get_gid()
        if gid and gid.startswith("fault:"):
            xy = np.asarray(p.get_xy() if hasattr(p, "get_xy") else p.get_path().vertices)
            if xy.ndim == 1:  # a Rectangle: (x, y) corner plus width and height
                x0, y0 = p.get_x(), p.get_y()
                out[gid] = (x0, x0 + p.get_width(), y0, y0 + p.get_height())
            else:
                out[gid] = (xy[:, 0].min(), xy[:, 0].max(), xy[:, 1].min(), xy[:, 1].max())
    return out


def _paper_e_like() -> FakeRun:
    """θ3 locked on [1, 2) s, θ4 and θ5 locked from 2 s to the end (3 s), like paper-E."""
    r = make_run(n_steps=300)
    r.locked[:] = False
    r.locked[(r.t >= 1.0) & (r.t < 2.0), 2] = True
    r.locked[r.t >= 2.0, 3:5] = True
    r.speed_limit[:] = np.inf
    return r


@pytest.mark.parametrize("make", [plot_error, plot_joint_angles])
def test_one_band_per_joint_and_window_labelled_in_plot(make: object) -> None:
    fig = make(_paper_e_like())  # type: ignore[operator]
    for ax in fig.axes:
        bands = _bands(ax)
        assert set(bands) == {"fault:3:locked:1", "fault:4:locked:2", "fault:5:locked:2"}
        x = {g: (b[0], b[1]) for g, b in bands.items()}
        assert x["fault:3:locked:1"] == pytest.approx((1.0, 2.0), abs=1e-9)
        assert x["fault:4:locked:2"] == pytest.approx((2.0, 3.0), abs=1e-9)
        assert x["fault:5:locked:2"] == pytest.approx((2.0, 3.0), abs=1e-9)
        # each joint has its own lane: the θ4 and θ5 bands do not overlap vertically
        lanes = sorted((b[2], b[3]) for b in bands.values())
        for (_, top_low), (bottom_high, _) in itertools.pairwise(lanes):
            assert top_low <= bottom_high + 1e-12
        texts = {t.get_gid(): t.get_text().strip() for t in ax.texts if t.get_gid()}
        assert texts == {
            "fault-label:3:locked:1": "θ3 locked [1, 2) s",
            "fault-label:4:locked:2": "θ4 locked [2, ∞) s",
            "fault-label:5:locked:2": "θ5 locked [2, ∞) s",
        }
        # no band is listed in (or hidden under) a legend; the legend sits outside the axes
        legend = ax.get_legend()
        if legend is not None:
            assert not any("locked" in t.get_text() for t in legend.get_texts())
            fig.draw_without_rendering()
            box = legend.get_window_extent()
            assert box.x0 >= ax.get_window_extent().x1 - 1e-6


def test_no_data_under_the_lanes() -> None:
    r = _paper_e_like()
    fig = plot_joint_angles(r)
    ax = fig.axes[0]
    y0, y1 = ax.get_ylim()
    lowest_band = min(b[2] for b in _bands(ax).values())  # axes fraction
    data_top = max(float(np.max(ln.get_ydata())) for ln in ax.lines if ln.get_label()[0] != "_")
    assert (data_top - y0) / (y1 - y0) < lowest_band


def test_jacobian_column_shows_only_its_joint() -> None:
    fig = plot_jacobian_column(_paper_e_like(), 4)
    assert set(_bands(fig.axes[0])) == {"fault:4:locked:2"}


def test_speed_limit_windows_get_their_own_lane(run: FakeRun) -> None:
    bands = _bands(plot_error(run).axes[0])
    assert set(bands) == {"fault:3:locked:1.5", "fault:5:speed-limited:2"}
    assert bands["fault:5:speed-limited:2"][:2] == pytest.approx((2.0, 5.0), abs=1e-9)


def _observer_run(y_scale: float) -> FakeRun:
    from types import SimpleNamespace

    r = _paper_e_like()
    rng = np.random.default_rng(1)
    r.y_tilde = y_scale * rng.standard_normal(r.theta.shape)  # type: ignore[attr-defined]
    r.lambda_tilde = np.where(r.locked, 1.0, 0.0)  # type: ignore[attr-defined]
    r.detections = [  # type: ignore[attr-defined]
        SimpleNamespace(joint=3, kind="locked", detected_s=1.01)
    ]
    return r


def test_observer_roundoff_panel_says_so_and_legends_stay_outside() -> None:
    from dmfftc.plotting import plot_observer

    fig = plot_observer(_observer_run(1e-16))
    fig.draw_without_rendering()
    ax1 = fig.axes[1]
    assert ax1.get_yscale() == "log"
    notes = [t.get_text() for t in ax1.texts if "round-off" in t.get_text()]
    assert len(notes) == 1
    # at round-off one envelope line is drawn, not one noisy line per joint
    drawn = [str(ln.get_label()) for ln in ax1.lines if not str(ln.get_label()).startswith("_")]
    assert not any(s in drawn for s in ("θ1", "θ6"))
    for ax in fig.axes:
        assert set(_bands(ax)) == {"fault:3:locked:1", "fault:4:locked:2", "fault:5:locked:2"}
        legend = ax.get_legend()
        assert legend is not None
        assert legend.get_window_extent().x0 >= ax.get_window_extent().x1 - 1e-6
        detected = [t for t in legend.get_texts() if t.get_text() == "θ3 detected locked at 1.01 s"]
        assert len(detected) == (1 if ax is fig.axes[0] else 0)  # listed once, on top
        assert 1.01 in [ln.get_xdata()[0] for ln in ax.lines if ln.get_linestyle() == "--"]


def test_observer_panel_plots_each_joint_when_above_roundoff() -> None:
    from dmfftc.plotting import plot_observer

    fig = plot_observer(_observer_run(1e-6))
    ax1 = fig.axes[1]
    assert not [t for t in ax1.texts if "round-off," in t.get_text()]
    labels = [str(ln.get_label()) for ln in ax1.lines]
    assert all(f"θ{i}" in labels for i in range(1, 7))
    y = np.asarray(ax1.lines[0].get_ydata(), dtype=float)
    ref = np.abs(_observer_run(1e-6).y_tilde[:, 0])  # type: ignore[attr-defined]
    np.testing.assert_allclose(y, np.where(ref > 0, ref, np.nan), rtol=1e-12)


def test_detect_runs_show_the_believed_locks_in_their_own_lanes() -> None:
    r = _paper_e_like()
    believed = np.zeros_like(r.locked)
    believed[(r.t >= 1.01) & (r.t < 2.0), 2] = True  # θ3 found 10 ms late
    for k in range(10):  # θ1: ten short false alarms
        believed[(r.t >= 0.1 * k) & (r.t < 0.1 * k + 0.03), 0] = True
    r.believed_locked = believed  # type: ignore[attr-defined]
    ax = plot_joint_angles(r).axes[0]
    bands = _bands(ax)
    assert bands["fault:3:believed locked:1.01"][:2] == pytest.approx((1.01, 2.0), abs=1e-9)
    assert sum(g.startswith("fault:1:believed locked:") for g in bands) == 10
    assert {b[2:] for g, b in bands.items() if g.startswith("fault:1:")} != {
        b[2:] for g, b in bands.items() if g.startswith("fault:3:locked")
    }  # a lane of its own
    texts = [t.get_text().strip() for t in ax.texts if (t.get_gid() or "").startswith("fault")]
    assert "θ3 believed locked [1.01, 2) s" in texts
    assert "θ1 believed locked: 10 windows" in texts  # one label for a crowded lane
    assert sum("θ1 believed" in s for s in texts) == 1

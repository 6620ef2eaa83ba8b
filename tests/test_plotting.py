"""Tests of dmfftc.plotting on a synthetic run object (no simulation needed)."""

from __future__ import annotations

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
    labels = [p.get_label() for p in fig.axes[0].patches]
    assert labels == ["θ3 locked"]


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
    assert [ln.get_label() for ln in angles.axes[0].lines] == [f"θ{i}" for i in range(1, 7)]
    vel = plot_joint_velocities(run)
    names = [ln.get_label() for ln in vel.axes[0].lines]
    assert "θ5 speed limit" in names
    assert sum("speed limit" in s for s in names) == 1


def test_long_run_is_subsampled(tmp_path: Path) -> None:
    long_run = make_run(n_steps=20_000, tau=0.001)
    fig = plot_error(long_run)
    x = fig.axes[0].lines[0].get_xdata()
    assert len(x) <= 4100
    assert x[0] == long_run.t[0]
    assert x[-1] == long_run.t[-1]

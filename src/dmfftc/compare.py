"""``dmfftc compare``: one scenario under several controllers, estimators and solvers.

Every combination runs on the same plant, start pose, path and faults; the
table has RMSE, max error, time per step and the solver's residual, and one
figure overlays the tracking errors.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from dmfftc.errors import ConfigError
from dmfftc.estimator import resolve_estimator
from dmfftc.result import Result, controller_name
from dmfftc.scenario.config import CONTROLLER_KINDS, ScenarioConfig

__all__ = [
    "CONTROLLERS",
    "CompareRow",
    "compare",
    "own_controller",
    "parse_solver",
    "plot_overlay",
    "write_table",
]

#: Controller names accepted by ``compare``: the kinds, and the model-based ones
#: without end-effector feedback (``-open``).
CONTROLLERS = (*CONTROLLER_KINDS, "model-based-open", "pseudoinverse-open")


@dataclass(frozen=True)
class CompareRow:
    """One combination's figures."""

    label: str
    controller: str
    estimator: str
    solver: str
    rmse_mm: float
    max_error_mm: float
    step_us: float
    residual_median: float
    residual_max: float
    status: str = "ok"


def own_controller(config: ScenarioConfig) -> str:
    """The scenario's own controller as a ``compare`` name (``model-based-open`` for a
    model-based kind with ``feedback = "model"``)."""
    return controller_name(config)


def parse_solver(spec: str) -> tuple[str, int | None]:
    """``"lvi:20"`` → ``("lvi", 20)``; any other name → ``(name, None)``."""
    if spec.startswith("lvi:"):
        tail = spec[4:]
        if not tail.isdigit() or int(tail) < 1:
            raise ConfigError(f"solver '{spec}': write lvi:N with N an integer >= 1")
        return "lvi", int(tail)
    return spec, None


def _configs(
    base: ScenarioConfig,
    controllers: Sequence[str],
    estimators: Sequence[str],
    solvers: Sequence[str],
) -> list[tuple[str, ScenarioConfig]]:
    out = []
    for ctrl in controllers:
        if ctrl not in CONTROLLERS:
            raise ConfigError(f"controller '{ctrl}' is unknown; valid: {', '.join(CONTROLLERS)}")
        kind = ctrl.removesuffix("-open")
        feedback = "model" if ctrl.endswith("-open") else "measured"
        ests = estimators if kind == "model-free" else [base.estimator.kind]
        sols = solvers if kind != "pseudoinverse" else [base.controller.solver]
        for est in ests:
            for sol in sols:
                name, iters = parse_solver(sol)
                c = base.with_overrides(
                    controller=kind, solver=name, iterations=iters, estimator=est
                )
                c = replace(c, controller=replace(c.controller, feedback=feedback))
                solver_label = f"lvi×{iters}" if name == "lvi" and iters else name
                if kind == "pseudoinverse":
                    label = ctrl
                elif kind == "model-free":
                    label = f"{resolve_estimator(est, c.sensors)}/{solver_label}"
                else:
                    label = f"{ctrl}/{solver_label}"
                out.append((label, c))
    return out


def compare(
    base: ScenarioConfig,
    controllers: Sequence[str] | None = None,
    estimators: Sequence[str] = ("ds1",),
    solvers: Sequence[str] = ("exact",),
    progress: Callable[[CompareRow], None] | None = None,
) -> tuple[list[CompareRow], list[Result]]:
    """Run every combination (unknown names fail before anything runs).

    Args:
        base: the scenario; every run shares its plant, start pose, path and faults.
        controllers: :data:`CONTROLLERS` names (default: the scenario's own controller,
            :func:`own_controller`).
        estimators: estimator names for the model-free controller (the baselines use
            their model's Jacobian).
        solvers: QP solver names, ``lvi:N`` for N iterations.
        progress: called with each row as it is done.

    Each run takes the loop :func:`dmfftc.simulate` picks (the fast engine when it
    supports the combination).
    """
    from dmfftc.api import simulate
    from dmfftc.simulation import build_controller
    from dmfftc.task import task_dim

    if controllers is None:
        controllers = (own_controller(base),)
    combos = _configs(base, controllers, estimators, solvers)
    for _, c in combos:  # validate every name and option up front
        build_controller(c, c.robot.n, task_dim(c.task))
    rows, results = [], []
    for label, c in combos:
        res = simulate(c)
        d = res.to_dict()
        row = CompareRow(
            label,
            d["controller"],
            d["estimator"],
            c.controller.label(),
            res.rmse_mm,
            res.max_error_mm,
            1e6 * res.loop_seconds / res.steps,
            d["residual_median"],
            d["residual_max"],
            res.status,
        )
        rows.append(row)
        results.append(res)
        if progress is not None:
            progress(row)
    return rows, results


def _g(v: float) -> str:
    return "nan" if math.isnan(v) else f"{v:.3g}"


def write_table(rows: Sequence[CompareRow], out: Path, scenario: str) -> dict[str, Path]:
    """Write ``compare.csv`` and ``compare.md`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    fields = list(CompareRow.__dataclass_fields__)
    csv_path = out / "compare.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(fields)
        for r in rows:
            w.writerow([getattr(r, f) for f in fields])
    md = out / "compare.md"
    lines = [f"# {scenario}: comparison", "", markdown_table(rows), ""]
    md.write_text("\n".join(lines))
    return {"csv": csv_path, "markdown": md}


def markdown_table(rows: Sequence[CompareRow]) -> str:
    """The table as Markdown."""
    lines = [
        "| run | controller | estimator | solver | RMSE [mm] | max error [mm] | "
        "time/step [µs] | residual median | residual max | status |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        est = r.estimator if r.estimator != "model" else "(model)"
        lines.append(
            f"| {r.label} | {r.controller} | {est} | {r.solver} | {_g(r.rmse_mm)} | "
            f"{_g(r.max_error_mm)} | {r.step_us:.1f} | {_g(r.residual_median)} | "
            f"{_g(r.residual_max)} | {r.status} |"
        )
    return "\n".join(lines)


def plot_overlay(results: Sequence[Result], labels: Sequence[str]) -> Figure:
    """Tracking error ‖r_d − r_e‖ [mm] of every run, log scale, faults in lanes on top.

    Runs that coincide (e.g. a model-based QP and the pseudoinverse when no bound is
    active) stay visible: each run has its own dash pattern and width, drawn widest
    first. Exactly zero errors (t = 0) are left out rather than clamped. The legend
    sits outside the axes.
    """
    from dmfftc.fault_lanes import draw_fault_lanes, outside_legend

    fig = Figure(figsize=(9.5, 4.5), layout="constrained")
    ax = fig.add_subplot()
    styles = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)))
    for i, (res, label) in enumerate(zip(results, labels, strict=True)):
        step = max(1, len(res.t) // 4000)
        err = np.asarray(res.error_mm[::step], dtype=float)
        for j in range(i):  # say so when this curve hides under an earlier one (within 1 %)
            other = np.asarray(results[j].error_mm, dtype=float)
            mine = np.asarray(res.error_mm, dtype=float)
            if other.shape == mine.shape and np.max(np.abs(mine - other)) <= 0.01 * np.max(other):
                label = f"{label} (≈ {labels[j]})"
                break
        width = 1.0 + 1.2 * (len(results) - 1 - i) / max(len(results) - 1, 1)
        ax.semilogy(
            res.t[::step], np.where(err > 0, err, np.nan), label=label,
            lw=width, ls=styles[i % len(styles)], alpha=0.9,
        )  # fmt: skip
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖r_d − r_e‖ [mm]")
    ax.set_title(f"{results[0].name}: tracking error" if results else "tracking error")
    ax.grid(True, which="both", alpha=0.3)
    if results:
        draw_fault_lanes(ax, results[0])  # every run shares the scenario's faults
    outside_legend(ax)
    return fig

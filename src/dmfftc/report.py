"""``dmfftc reproduce``: every paper scenario, the paper's RMSE next to ours, in Markdown."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dmfftc.errors import BackendNotInstalledError
from dmfftc.estimator import resolve_estimator
from dmfftc.result import Result
from dmfftc.scenario import get_scenario
from dmfftc.simulation import simulate
from dmfftc.warmup import warm_readable

__all__ = ["REPRODUCED", "Row", "reproduce", "write_report"]

#: Paper scenarios built so far, in the paper's order.
REPRODUCED = (
    "paper-A",
    "paper-B",
    "paper-C",
    "paper-D",
    "paper-D2",
    "paper-E",
    "paper-F",
    "paper-G",
    "paper-H",
    "paper-exp-drawing",
    "paper-exp-drawing-3",
    "paper-exp-drawing-35",
    "paper-exp-accuracy",
)

#: The acceptance factor: our RMSE must be within this factor of the paper's.
FACTOR = 3.0


@dataclass(frozen=True)
class Row:
    """One line of the report."""

    scenario: str
    description: str
    solver: str
    paper_rmse_mm: float | None
    rmse_mm: float
    max_error_mm: float
    locked_motion_rad: float | None
    loop_seconds: float
    estimator: str
    figures: dict[str, Path]
    detections: str = ""
    skipped: str = ""
    status: str = "ok"

    @property
    def target_mm(self) -> float | None:
        """``FACTOR ×`` the paper's RMSE, if it reports one."""
        return None if self.paper_rmse_mm is None else FACTOR * self.paper_rmse_mm

    @property
    def passed(self) -> bool | None:
        """Whether the RMSE meets the target (None when the paper gives none)."""
        t = self.target_mm
        return None if t is None or self.skipped else self.rmse_mm <= t


def _row(result: Result, figures: dict[str, Path]) -> Row:
    motions = [lm["max_motion_rad"] for lm in result.locked_motion()]
    cfg = result.config
    return Row(
        cfg.name,
        cfg.description,
        cfg.controller.label(),
        cfg.paper_rmse_mm,
        result.rmse_mm,
        result.max_error_mm,
        max(motions) if motions else None,
        result.loop_seconds,
        result.jacobian_source,  # "model" for the model-based baselines
        figures,
        "; ".join(
            f"θ{e.joint} {e.kind}"
            + (f" +{1e3 * e.latency_s:.0f} ms" if e.latency_s is not None else "")
            for e in result.detections
        ),
        status=result.status,
    )


def reproduce(
    out: Path,
    lvi_iterations: int = 50,
    scenarios: tuple[str, ...] | None = None,
    figures: bool = True,
    progress: Any = None,
) -> list[Row]:
    """Run each scenario with ``lvi`` (``lvi_iterations`` per step) and the exact solver.

    Figures are drawn for the ``lvi`` run (the paper's solver) into ``out/<scenario>/``.
    A scenario whose plant needs an extra that is not installed (MuJoCo) gives one row
    with ``skipped`` set to the install hint instead.
    """
    rows = []
    for name in REPRODUCED if scenarios is None else scenarios:
        base = get_scenario(name)
        for solver in ("lvi", "exact"):
            cfg = base.with_overrides(solver=solver, iterations=lvi_iterations)
            try:
                # the readable loop's kernels first, so that its loop time holds no compiling
                compile_seconds = warm_readable(cfg)
                result = simulate(cfg)
                result.compile_seconds = compile_seconds
            except BackendNotInstalledError as exc:
                nan = math.nan
                rows.append(
                    Row(
                        name,
                        base.description,
                        "–",
                        base.paper_rmse_mm,
                        nan,
                        nan,
                        None,
                        nan,
                        resolve_estimator(base.estimator.kind, base.sensors),
                        {},
                        skipped=str(exc),
                    )
                )
                if progress is not None:
                    progress(rows[-1])
                break
            from dmfftc.scenario.dump import scenario_to_toml

            (out / name).mkdir(parents=True, exist_ok=True)  # the resolved config of the run
            (out / name / f"config-{solver}.toml").write_text(scenario_to_toml(cfg), "utf-8")
            figs: dict[str, Path] = {}
            if figures and solver == "lvi":
                figs = result.plot(out / name)
            rows.append(_row(result, figs))
            if progress is not None:
                progress(rows[-1])
    return rows


def _fmt(v: float | None, spec: str = ".2g") -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def write_report(
    rows: list[Row], out: Path, lvi_iterations: int, shown_as: Path | None = None
) -> Path:
    """Write ``out/report.md`` and return its path (``shown_as``: the folder named in it)."""
    estimators = sorted({r.estimator for r in rows})
    lines = [
        "# DMFFTC: the paper's simulations reproduced",
        "",
        f"Command: `dmfftc reproduce --out {shown_as or out}` (lvi at {lvi_iterations} iterations "
        f"per step and the exact solver; estimator {', '.join(estimators)}; φ = 1 ms). "
        f"RMSE is the root mean square of "
        f"‖r_d − r_e‖ over all samples; the target is {FACTOR:g}× the paper's value.",
        "",
        "| scenario | setting | solver | paper RMSE [mm] | RMSE [mm] | target [mm] | "
        "max error [mm] | locked-joint motion [rad] | detections | loop [s] | meets target | "
        "status |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r.skipped:
            lines.append(
                f"| {r.scenario} | {r.description} | skipped: {r.skipped} | | | | | | | | | |"
            )
            continue
        ok = {True: "yes", False: "**no**", None: "–"}[r.passed]
        lines.append(
            f"| {r.scenario} | {r.description} | {r.solver} | {_fmt(r.paper_rmse_mm, 'g')} | "
            f"{r.rmse_mm:.2g} | {_fmt(r.target_mm, 'g')} | {r.max_error_mm:.2g} | "
            f"{_fmt(r.locked_motion_rad)} | {r.detections or '–'} | {r.loop_seconds:.3f} | {ok} | "
            f"{r.status} |"
        )
    lines += ["", "## Figures", ""]
    for r in rows:
        if not r.figures:
            continue
        lines += [f"### {r.scenario} ({r.solver})", ""]
        for key, path in r.figures.items():
            lines.append(f"![{r.scenario} {key}]({path.relative_to(out).as_posix()})")
        lines.append("")
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report

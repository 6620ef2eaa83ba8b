"""The text and JSON forms of a :class:`~dmfftc.result.Result` (``summary()``, ``summary.json``)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dmfftc.result import Result

__all__ = ["format_summary", "json_safe"]


def format_summary(result: Result) -> str:
    """A few human-readable lines: what ran, RMSE and max error [mm], status, faults."""
    d = result.to_dict()
    ctrl = result.config.controller
    if ctrl.kind == "pseudoinverse":  # no QP: the label is the controller
        how = f"controller {ctrl.label()}"
    else:
        solver = f"lvi×{ctrl.iterations}" if ctrl.solver == "lvi" else ctrl.solver
        how = f"controller {d['controller']}, solver {solver}"
    jac = "model Jacobian" if d["estimator"] == "model" else f"estimator {d['estimator']}"
    paper = d["paper_rmse_mm"]
    nominal = float(result.config.trajectory.nominal_duration)
    if paper is not None and abs(result.config.duration - nominal) > 0.5 * result.config.dt:
        paper = None  # the paper's figure is over the whole task, not comparable
    lines = [
        f"{d['scenario']}: {result.steps} steps of {result.config.dt:g} s on {d['robot']}, "
        f"{how}, {jac}",
        f"  RMSE {d['rmse_mm']:.3g} mm"
        + (f" (paper {paper:g} mm)" if paper is not None else "")
        + f", max error {d['max_error_mm']:.3g} mm, loop {d['loop_seconds']:.3f} s",
        f"  solver residual median {d['residual_median']:.2g}, max {d['residual_max']:.2g}",
        f"  status {d['status']}" + (f": {d['reason']}" if d["reason"] else ""),
    ]
    if d["orientation_rmse_deg"] is not None:
        lines.insert(
            2,
            f"  orientation RMSE {d['orientation_rmse_deg']:.3g} deg, max "
            f"{d['orientation_max_deg']:.3g} deg",
        )
    for f in d["faults"]:
        lines.append(f"  fault: {f}")
    for lm in d["locked_joints"]:
        end = "∞" if lm["end_s"] >= float(result.t[-1]) else f"{lm['end_s']:g}"
        lines.append(
            f"  θ{lm['joint']} locked [{lm['start_s']:g}, {end}) s: "
            f"moved {lm['max_motion_rad']:.3g} rad"
        )
    for sl in d["speed_limits"]:
        lines.append(
            f"  θ{sl['joint']} limited to {sl['limit_rad_s']:g} rad/s: command over "
            f"limit by {sl['max_command_over_limit']:.3g} rad/s"
        )
    for e in result.detections:
        lines.append(f"  detected: {e.describe()}")
    if result.estimator_failures:
        lines.append(f"  estimator reset after a non-finite estimate: {result.estimator_failures}")
    if result.rejected_measurements:
        lines.append(f"  rejected non-finite measurements: {result.rejected_measurements}")
    return "\n".join(lines)


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None (strict JSON), recursively."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return obj

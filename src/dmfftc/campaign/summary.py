"""Campaign summaries: one line per fault subset, and RMSE by subset as a figure."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from dmfftc.campaign.coverage import pool_witnesses

__all__ = ["plot_rmse_by_subset", "pool_witnesses", "summarize", "write_summary"]


def _f(v: str) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def summarize(rows: Sequence[dict[str, str]]) -> list[dict[str, Any]]:
    """Per fault subset (and controller/solver/estimator/noise): counts and RMSE statistics."""
    groups: dict[tuple[str, ...], list[dict[str, str]]] = defaultdict(list)
    rows = pool_witnesses(rows)
    for r in rows:
        key = (r["faults"], r["controller"], r["solver"], r["estimator"], r["noise"])
        groups[(*key, r.get("objective") or "min-norm")].append(r)
    out = []
    for (faults, ctrl, solver, est, noise, objective), rs in sorted(
        groups.items(), key=lambda kv: (len(kv[0][0].split("+")), kv[0])
    ):
        rmse = np.array([_f(r["rmse_mm"]) for r in rs])
        ok = np.isfinite(rmse)
        out.append(
            {
                "faults": faults,
                "controller": ctrl,
                "solver": solver,
                "estimator": est,
                "noise": noise,
                "episodes": len(rs),
                "success_rate": sum(r["success"] == "True" for r in rs) / len(rs),
                "errors": sum(bool(r["error"]) for r in rs),
                "rmse_median_mm": float(np.median(rmse[ok])) if ok.any() else math.nan,
                "rmse_max_mm": float(np.max(rmse[ok])) if ok.any() else math.nan,
                "seconds_mean": float(np.mean([_f(r["seconds"]) for r in rs])),
                "objective": objective,
                **_coverage(rs),
            }
        )
    return out


def _coverage(rs: Sequence[dict[str, str]]) -> dict[str, Any]:
    """Feasible episodes, success among them, and the true-model reference (issue 14).

    Empty strings where the campaign ran without ``reference`` / ``oracle``.
    """
    ok = [r["success"] == "True" for r in rs]
    ref = [r.get("reference_ok", "") for r in rs]
    feas = [r.get("feasible", "") for r in rs]
    out: dict[str, Any] = {
        "reference_success_rate": "",
        "lost_vs_reference": "",
        "feasible": "",
        "unknown": "",
        "success_among_feasible": "",
    }
    if all(v in ("True", "False") for v in ref):
        out["reference_success_rate"] = sum(v == "True" for v in ref) / len(rs)
        out["lost_vs_reference"] = sum(v == "True" and not o for v, o in zip(ref, ok, strict=True))
    if all(v in ("yes", "no", "unknown") for v in feas):
        yes = [o for v, o in zip(feas, ok, strict=True) if v == "yes"]
        out["feasible"] = len(yes)
        out["unknown"] = sum(v == "unknown" for v in feas)
        out["success_among_feasible"] = sum(yes) / len(yes) if yes else math.nan
    return out


def write_summary(summary: Sequence[dict[str, Any]], out: Path) -> dict[str, Path]:
    """``summary.csv`` and ``summary.md``."""
    import csv

    keys = list(summary[0]) if summary else []
    p_csv = out / "summary.csv"
    with p_csv.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(summary)
    cov = _has_coverage(summary)
    # the coverage cells name the objective; without them, a column when objectives differ
    obj = not cov and len({s["objective"] for s in summary}) > 1
    lines = [
        "| faults | controller | solver | estimator | noise [rad] | episodes | success | "
        "errors | RMSE median [mm] | RMSE max [mm] | s/episode |"
        + (_COVERAGE_HEAD if cov else "")
        + (" objective |" if obj else ""),
        "|---|---|---|---|---|---|---|---|---|---|---|"
        + ("---|" * 6 if cov else "")
        + ("---|" if obj else ""),
    ]
    for s in summary:
        joints = (
            "none" if s["faults"] == "none" else ", ".join(f"θ{j}" for j in s["faults"].split("+"))
        )
        lines.append(
            f"| {joints} | {s['controller']} | {s['solver']} | {s['estimator']} | "
            f"{s['noise']} | {s['episodes']} | {100 * s['success_rate']:.0f} % | "
            f"{s['errors']} | {s['rmse_median_mm']:.3g} | {s['rmse_max_mm']:.3g} | "
            f"{s['seconds_mean']:.3f} |"
            + (_coverage_cells(s) if cov else "")
            + (f" {s['objective']} |" if obj else "")
        )
    p_md = out / "summary.md"
    p_md.write_text("\n".join(lines) + "\n")
    return {"csv": p_csv, "markdown": p_md}


_COVERAGE_HEAD = (
    " objective | true-model success | lost vs true model | feasible | unknown |"
    " success among feasible |"
)


def _has_coverage(summary: Sequence[dict[str, Any]]) -> bool:
    return any(s.get("reference_success_rate", "") != "" for s in summary)


def _pct(v: Any) -> str:
    return "" if v == "" else ("–" if not math.isfinite(v) else f"{100 * v:.0f} %")


def _coverage_cells(s: dict[str, Any]) -> str:
    return (
        f" {s['objective']} | {_pct(s['reference_success_rate'])} | {s['lost_vs_reference']} | "
        f"{s['feasible']} | {s['unknown']} | {_pct(s['success_among_feasible'])} |"
    )


def plot_rmse_by_subset(rows: Sequence[dict[str, str]]) -> Figure:
    """Box plot of the RMSE [mm] of every fault subset (log scale), joints 1-based."""
    groups: dict[str, list[float]] = defaultdict(list)
    for r in rows:
        v = _f(r["rmse_mm"])
        if math.isfinite(v):
            groups[r["faults"]].append(max(v, 1e-9))
    names = sorted(groups, key=lambda s: (len(s.split("+")), s))
    fig = Figure(figsize=(max(6.0, 0.45 * len(names) + 2), 4.5))
    ax = fig.add_subplot()
    if names:
        ax.boxplot([groups[n] for n in names], showfliers=True)
        ax.set_xticks(range(1, len(names) + 1))
        ax.set_xticklabels(
            ["none" if n == "none" else "θ" + ",".join(n.split("+")) for n in names],
            rotation=60,
            fontsize=8,
        )
        ax.set_yscale("log")
    ax.set_xlabel("locked joints")
    ax.set_ylabel("RMSE [mm]")
    ax.set_title("RMSE by fault subset")
    ax.grid(True, axis="y", which="both", alpha=0.3)
    fig.tight_layout()
    return fig

"""Coverage columns of a campaign row: the true-model reference run and the feasibility oracle."""

from __future__ import annotations

import contextlib
import math
from collections import defaultdict
from collections.abc import Sequence
from typing import Any

from dmfftc.campaign.spec import Episode, SweepSpec
from dmfftc.errors import DmfftcError
from dmfftc.result import Result
from dmfftc.scenario.config import ScenarioConfig

__all__ = [
    "FAST_CHECK_WITHIN",
    "WITNESS_OBJECTIVES",
    "coverage_columns",
    "coverage_markdown",
    "coverage_table",
    "physical",
    "witnessed",
]

#: Objectives of the extra true-model runs tried as witnesses when the reference fails.
WITNESS_OBJECTIVES = ("speed-margin", "mid-range")
#: ``oracle_effort = "fast"`` checks an optimised trajectory only when its knot RMSE is
#: within this multiple of the success threshold (see :func:`dmfftc.oracle.feasibility`).
FAST_CHECK_WITHIN = 100.0


def coverage_columns(
    ep: Episode, spec: SweepSpec, base: ScenarioConfig | None, result: Result | None
) -> dict[str, Any]:
    """``reference_rmse_mm``, ``reference_ok`` and (with ``spec.oracle``) ``feasible``,
    ``oracle_rmse_mm``, ``oracle_note`` of episode ``ep`` whose own run gave ``result``
    (None if it raised).

    The reference is the true-model QP2 with the paper's min-norm objective (the
    ``model-based`` controller, the episode's solver, measured feedback). ``feasible`` is
    ``yes`` (a witness: see :mod:`dmfftc.oracle`), ``no`` (certified) or ``unknown``.
    """
    from dmfftc.engine import run
    from dmfftc.oracle import feasibility

    cfg = ep.config(spec.base_config() if base is None else base, spec)
    ref_cfg = cfg.with_overrides(controller="model-based", objective="min-norm")
    out: dict[str, Any] = {"reference_rmse_mm": math.nan, "reference_ok": False}
    ref: Result | None = None
    try:
        ref = run(ref_cfg)
        out["reference_rmse_mm"] = ref.rmse_mm
        out["reference_ok"] = bool(
            math.isfinite(ref.rmse_mm) and ref.rmse_mm <= spec.success_rmse_mm
        )
    except DmfftcError:
        pass
    if not spec.oracle:
        return out
    initial = [("true-model", ref.theta)] if ref is not None else []
    own_ok = False
    if result is not None and not (spec.detect or ep.noise > 0):
        initial.append((ep.controller, result.theta))  # ideal sensors: θ is the truth
        own_ok = math.isfinite(result.rmse_mm) and result.rmse_mm <= spec.success_rmse_mm
    # the cheap certificates first: a run that tracked is the witness, nothing to optimise
    fast = spec.oracle_effort == "fast"
    if not (out["reference_ok"] or own_ok or fast):  # more candidates: other objectives
        for name in WITNESS_OBJECTIVES:
            with contextlib.suppress(DmfftcError):
                initial.append(
                    (f"true-model {name}", run(ref_cfg.with_overrides(objective=name)).theta)
                )
    if fast:
        verdict = feasibility(
            cfg, spec.success_rmse_mm, initial, h=0.5, starts=1, check_within=FAST_CHECK_WITHIN
        )
    else:
        verdict = feasibility(cfg, spec.success_rmse_mm, initial)
    out["feasible"] = {True: "yes", False: "no", None: "unknown"}[verdict.feasible]
    out["oracle_rmse_mm"] = verdict.rmse_mm
    out["oracle_note"] = verdict.reason
    return out


def _locks(faults: str) -> frozenset[str]:
    return frozenset() if faults in ("", "none") else frozenset(faults.split("+"))


def witnessed(episode: tuple[str, ...], won: set[tuple[str, ...]]) -> bool:
    """Whether ``episode`` (:func:`physical`) has a witness among ``won``.

    Its own, or one of an episode at the same pose on the same path that locks more
    joints (from the same onset, as every fault subset of a campaign does): that joint
    trajectory, with the extra joints held still, breaks no limit of ``episode`` either.
    """
    if episode in won:
        return True
    mine = _locks(episode[2])
    return any(w[:2] == episode[:2] and w[3] == episode[3] and mine < _locks(w[2]) for w in won)


def physical(r: dict[str, str]) -> tuple[str, ...]:
    """What makes two rows the same physical episode: robot, path, locks, start pose.

    The start pose is its angles (the ``theta0`` column), not its index: two specs that
    differ in their fault subsets draw different poses under the same index (the poses
    are kept only where every subset of the spec is well-conditioned). Rows without
    ``theta0`` fall back to the index.
    """
    return (r["robot"], r["trajectory"], r["faults"], r.get("theta0") or f"#{r['pose']}")


def coverage_table(rows: Sequence[dict[str, str]]) -> list[dict[str, Any]]:
    """Per fault subset and objective: success, feasible, success among feasible, true model.

    ``rows`` may join several campaigns over the same episodes (e.g. an oracle campaign
    and one of other objectives): an episode (:func:`physical`) is feasible if
    any row's oracle found a witness or any row succeeded (a witness too), and its
    true-model result is taken from whichever row ran the reference; a witness of a
    fault subset (all locks from the start) is one of each smaller subset at the same
    pose (the joints it locks more are held still). Two more lines sum
    the single and the two-joint locks.
    """
    feas: dict[tuple[str, ...], bool] = {}
    ref: dict[tuple[str, ...], bool] = {}
    for r in rows:
        k = physical(r)
        ran = r["success"] == "True" or r.get("reference_ok") == "True"
        feas[k] = feas.get(k, False) or ran or r.get("feasible") == "yes"
        if r.get("reference_ok") in ("True", "False"):
            ref[k] = ref.get(k, False) or r["reference_ok"] == "True"
    won = {k for k, ok in feas.items() if ok}
    feas = {k: witnessed(k, won) for k in feas}  # and of each episode locking fewer joints
    groups: dict[tuple[str, str], list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        obj = r.get("objective") or "min-norm"
        label = f"{r['controller']}/{r['estimator']}/{obj}"
        groups[(r["faults"], label)].append(r)
        size = "single locks" if "+" not in r["faults"] else "2-joint locks"
        groups[(f"all {size}", label)].append(r)

    def order(key: tuple[str, str]) -> tuple[int, int, str, str]:
        f = key[0]
        return (f.startswith("all"), len(f.split("+")), f, key[1])

    out = []
    for (faults, label), rs in sorted(groups.items(), key=lambda kv: order(kv[0])):
        ok = [r["success"] == "True" for r in rs]
        yes = [o for r, o in zip(rs, ok, strict=True) if feas[physical(r)]]
        refs = [ref[physical(r)] for r in rs if physical(r) in ref]
        out.append(
            {
                "faults": faults,
                "run": label,
                "episodes": len(rs),
                "success": sum(ok),
                "feasible": len(yes),
                "success_among_feasible": sum(yes),
                "true_model_success": sum(refs) if len(refs) == len(rs) else None,
            }
        )
    return out


def coverage_markdown(table: Sequence[dict[str, Any]]) -> str:
    """``coverage_table`` as a markdown table (counts and percentages)."""

    def pct(a: int, b: int) -> str:
        return f"{a}/{b} ({100 * a / b:.0f} %)" if b else "–"

    lines = [
        "| locked | run | episodes | success | feasible | success among feasible | "
        "true-model success |",
        "|---|---|---|---|---|---|---|",
    ]
    for t in table:
        f = t["faults"]
        joints = f if f.startswith("all") else ", ".join(f"θ{j}" for j in f.split("+"))
        n, tm = t["episodes"], t["true_model_success"]
        lines.append(
            f"| {joints} | {t['run']} | {n} | {pct(t['success'], n)} | "
            f"{pct(t['feasible'], n)} | {pct(t['success_among_feasible'], t['feasible'])} | "
            f"{'–' if tm is None else pct(tm, n)} |"
        )
    return "\n".join(lines) + "\n"

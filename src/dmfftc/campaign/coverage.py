"""Coverage columns of a campaign row: the true-model reference run and the feasibility oracle."""

from __future__ import annotations

import contextlib
import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from dmfftc.campaign.spec import Episode, SweepSpec
from dmfftc.errors import DmfftcError
from dmfftc.result import Result
from dmfftc.scenario.config import ScenarioConfig

__all__ = [
    "FAST_CHECK_WITHIN",
    "POOLED_BASE",
    "POOLED_SETTINGS",
    "WITNESS_OBJECTIVES",
    "coverage_columns",
    "coverage_markdown",
    "coverage_table",
    "feasible_episodes",
    "physical",
    "pool_witnesses",
    "poolable",
    "pooled_rows",
    "run_label",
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


#: Spec settings that every campaign pooled into one coverage table must share: with the
#: physical part of the base scenario (:data:`POOLED_BASE`) they fix the episode's
#: physics and what counts as a success.
POOLED_SETTINGS = ("duration", "fault_kind", "fault_start", "success_rmse_mm", "noise")
#: Parts of the base scenario (its ``config.toml``) pooled campaigns must share: the
#: robot and its limits, the path, the plant and the sensors. The controller, estimator,
#: observer, safety and health settings may differ: they are what a table compares.
POOLED_BASE = ("dt", "task", "robot", "trajectory", "plant", "sensors")


def poolable(records: Sequence[tuple[str, dict[str, Any], dict[str, Any]]]) -> None:
    """Refuse to pool campaigns whose episodes are not the same physical problem.

    ``records`` are ``(folder, its sweep.json, its config.toml)`` (both parsed):
    :data:`POOLED_SETTINGS` of the spec and :data:`POOLED_BASE` of the base scenario must
    agree. Raises :class:`~dmfftc.errors.ConfigError` naming the first folder and
    setting that differs.
    """
    from dmfftc.errors import ConfigError

    if not records:
        return
    first, want, want_base = records[0]
    for folder, got, got_base in records[1:]:
        a, b = want.get("spec", {}), got.get("spec", {})
        for key in POOLED_SETTINGS:
            if a.get(key) != b.get(key):
                raise ConfigError(
                    f"{folder} has {key} = {b.get(key)!r} but {first} has {a.get(key)!r}; "
                    f"pool only campaigns with the same {key}"
                )
        for key in POOLED_BASE:
            if want_base.get(key) != got_base.get(key):
                raise ConfigError(
                    f"{folder}'s base scenario has another [{key}] than {first}'s "
                    f"(config.toml); pool only campaigns of the same robot, path, plant and sensors"
                )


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


def feasible_episodes(rows: Sequence[dict[str, str]]) -> set[tuple[str, ...]]:
    """The episodes (:func:`physical`) of ``rows`` that have a witness: the one pooling rule.

    Rows sharing robot, trajectory, faults and start pose (any controller, objective,
    estimator, campaign) track the same path from the same pose under the same limits;
    a run of any of them within the threshold (``success`` or ``reference_ok``) is a
    witness for all (the logged joint trajectory is the plant's truth, the limits are the
    controller's invariants), and so is an oracle's ``feasible = yes``; each witness is
    also one of every subset of its locks at the same pose (:func:`witnessed`).
    """
    keys = {physical(r) for r in rows}
    won = {
        physical(r)
        for r in rows
        if r["success"] == "True" or r.get("reference_ok") == "True" or r.get("feasible") == "yes"
    }
    return {k for k in keys if witnessed(k, won)}


def pool_witnesses(rows: Sequence[dict[str, str]]) -> list[dict[str, str]]:
    """Rows with ``feasible = yes`` wherever :func:`feasible_episodes` finds a witness.

    Rows without an oracle verdict (no ``feasible`` column or an empty one) are left as
    they are.
    """
    won = feasible_episodes(rows)
    return [
        {**r, "feasible": "yes"}
        if r.get("feasible", "") in ("no", "unknown") and physical(r) in won
        else dict(r)
        for r in rows
    ]


def run_label(r: dict[str, str]) -> str:
    """A row's run in the coverage table: ``controller/estimator/objective``."""
    return f"{r['controller']}/{r['estimator']}/{r.get('objective') or 'min-norm'}"


def coverage_table(rows: Sequence[dict[str, str]]) -> list[dict[str, Any]]:
    """Per fault subset and objective: success, feasible, success among feasible, true model.

    ``rows`` may join several campaigns over the same episodes (e.g. an oracle campaign
    and one of other objectives): an episode (:func:`physical`) is feasible when
    :func:`feasible_episodes` finds a witness for it, and its true-model result is taken
    from whichever row ran the reference. Rows group by their ``run`` (when given: e.g. a
    campaign folder's name, where two campaigns share controller, estimator and objective
    but differ in settings) or :func:`run_label`. Two more lines sum the single and the
    two-joint locks.
    """
    won = feasible_episodes(rows)
    feas = {physical(r): physical(r) in won for r in rows}
    ref: dict[tuple[str, ...], bool] = {}
    for r in rows:
        k = physical(r)
        if r.get("reference_ok") in ("True", "False"):
            ref[k] = ref.get(k, False) or r["reference_ok"] == "True"
    groups: dict[tuple[str, str], list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        label = r.get("run") or run_label(r)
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


def pooled_rows(folders: Sequence[str | Path]) -> tuple[list[dict[str, str]], int]:
    """The rows of campaign ``folders`` (``dmfftc sweep --out``) pooled for one coverage table.

    The folders must be the same physical problem (:func:`poolable`). Rows of two folders
    with the same :func:`run_label` (the same controller/estimator/objective with other
    settings) are labelled by their folder (``run``). When any folder ran the oracle, only
    the episodes it has a verdict for are kept (a campaign still running, or one with more
    episodes, is cut to the oracle's).

    Returns:
        The rows, and how many rows were left out for want of an oracle verdict.

    Raises:
        ConfigError: a folder is not a campaign folder, or the folders are not poolable.
    """
    import json

    from dmfftc.campaign.runner import read_rows
    from dmfftc.errors import ConfigError
    from dmfftc.scenario.loader import read_toml

    paths = [Path(f) for f in folders]
    records = []
    for path in paths:
        spec, base = path / "sweep.json", path / "config.toml"
        if not (spec.is_file() and base.is_file()):
            raise ConfigError(f"{path}: no sweep.json or config.toml; give folders of dmfftc sweep")
        records.append((str(path), json.loads(spec.read_text()), read_toml(base, "config")))
    poolable(records)
    names = [p.name for p in paths]
    shown = [p.name if names.count(p.name) == 1 else str(p) for p in paths]  # unique labels
    per_folder = [read_rows(p / "episodes.csv") for p in paths]
    labels = [{run_label(r) for r in rs} for rs in per_folder]
    rows: list[dict[str, str]] = []
    for i, rs in enumerate(per_folder):
        others = set().union(*(labels[j] for j in range(len(paths)) if j != i))
        shared = others & labels[i]
        for r in rs:
            label = run_label(r)
            rows.append({**r, "run": f"{label} ({shown[i]})"} if label in shared else r)
    judged = {physical(r) for r in rows if r.get("feasible")}
    if not judged:
        return rows, 0
    kept = [r for r in rows if physical(r) in judged]
    return kept, len(rows) - len(kept)

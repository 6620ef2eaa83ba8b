"""Coverage columns of a campaign row: the true-model reference run and the feasibility oracle."""

from __future__ import annotations

import math
from typing import Any

from dmfftc.campaign.spec import Episode, SweepSpec
from dmfftc.errors import DmfftcError
from dmfftc.result import Result
from dmfftc.scenario.config import ScenarioConfig

__all__ = ["coverage_columns"]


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
    if result is not None and not (spec.detect or ep.noise > 0):
        initial.append((ep.controller, result.theta))  # ideal sensors: θ is the truth
    verdict = feasibility(cfg, spec.success_rmse_mm, initial)
    out["feasible"] = {True: "yes", False: "no", None: "unknown"}[verdict.feasible]
    out["oracle_rmse_mm"] = verdict.rmse_mm
    out["oracle_note"] = verdict.reason
    return out

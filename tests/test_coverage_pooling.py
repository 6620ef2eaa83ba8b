"""Coverage pooling (issue 14): one rule for summary and table, refused mixtures, the optimiser."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from dmfftc import ConfigError
from dmfftc.campaign import FIELDS, SweepSpec, run_campaign
from dmfftc.campaign.coverage import (
    coverage_table,
    feasible_episodes,
    pool_witnesses,
    poolable,
)

ROOT = Path(__file__).resolve().parent.parent


def _row(faults, pose="0", success="False", ref="False", feasible="unknown"):
    r = dict.fromkeys(FIELDS, "")
    r.update(robot="base", trajectory="-1", faults=faults, pose=pose, objective="min-norm")
    r.update(controller="model-free", estimator="ds1", success=success)
    r.update(reference_ok=ref, feasible=feasible)
    return r


def test_summary_and_table_pool_witnesses_by_one_rule():
    """An oracle witness of 2+4 (no run tracked) is one for 2 and 4 in both places."""
    rows = [
        _row("2+4", feasible="yes"),  # the optimiser's witness
        _row("2"),
        _row("4", pose="1"),  # another pose: no witness
        _row("5", ref="True", feasible="yes"),
    ]
    won = feasible_episodes(rows)
    assert won == {("base", "-1", f, "#0") for f in ("2+4", "2", "5")}
    pooled = pool_witnesses(rows)
    assert [r["feasible"] for r in pooled] == ["yes", "yes", "unknown", "yes"]
    table = {t["faults"]: t for t in coverage_table(rows)}
    for r in pooled:
        if "+" not in r["faults"]:
            assert table[r["faults"]]["feasible"] == (r["feasible"] == "yes")


def _folder(tmp_path: Path, name: str, base_edit=("", ""), **spec_changes) -> Path:
    src = ROOT / "docs" / "campaigns" / "kalman-all"
    out = tmp_path / name
    out.mkdir()
    text = (src / "config.toml").read_text()
    assert base_edit[0] in text
    (out / "config.toml").write_text(text.replace(*base_edit))
    record = json.loads((src / "sweep.json").read_text())
    record["spec"].update(spec_changes)
    (out / "sweep.json").write_text(json.dumps(record))
    lines = (src / "episodes.csv").read_text().splitlines()[:4]  # header + 3 episodes
    (out / "episodes.csv").write_text("\n".join(lines) + "\n")
    return out


def _table(*folders: Path) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, str(ROOT / "examples" / "coverage_table.py"), *map(str, folders)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def test_coverage_table_refuses_folders_of_different_problems(tmp_path: Path):
    a = _folder(tmp_path, "a")
    b = _folder(  # the estimator and objective may differ, in the spec or the base scenario
        tmp_path, "b", ("mu2 = 100.0", "mu2 = 50.0"), estimators=["ds1"], objectives=["excite"]
    )
    ok = _table(a, b)
    assert ok.returncode == 0, ok.stderr
    for name in ("a", "b"):  # the same run label in two folders: told apart by folder name
        assert f"| all single locks | model-free/kalman/min-norm ({name}) | 3 |" in ok.stdout
    c = _folder(tmp_path, "c", success_rmse_mm=0.1)
    bad = _table(a, c)
    assert bad.returncode == 2 and bad.stdout == ""
    assert len(bad.stderr.strip().splitlines()) == 1 and "success_rmse_mm" in bad.stderr
    d = _folder(tmp_path, "d", ("r = 0.03", "r = 0.04"))  # another path
    bad = _table(a, d)
    assert bad.returncode == 2 and "[trajectory]" in bad.stderr and bad.stdout == ""
    with pytest.raises(ConfigError, match="duration"):
        poolable([("a", {"spec": {"duration": 20.0}}, {}), ("b", {"spec": {"duration": 10.0}}, {})])
    with pytest.raises(ConfigError, match=r"\[robot\]"):
        poolable([("a", {}, {"robot": {"a": [0.0]}}), ("b", {}, {"robot": {"a": [0.1]}})])
    poolable([("a", {}, {"estimator": {"mu2": 1.0}}), ("b", {}, {"estimator": {"mu2": 2.0}})])


def test_oracle_campaign_row_of_an_episode_no_run_tracks_comes_from_the_optimiser(tmp_path: Path):
    """A threshold below what any controller reaches: the verdict is the optimiser's."""
    spec = SweepSpec(
        name="cov-opt",
        base="paper-B",
        duration=1.0,
        min_faults=1,
        max_faults=1,
        fault_joints=(6,),
        poses=1,
        min_sigma=0.02,
        oracle=True,
        oracle_effort="fast",
        success_rmse_mm=1e-9,
    )
    (row,) = run_campaign(spec, tmp_path, workers=1, progress=False)
    assert row["success"] == "False" and row["reference_ok"] == "False"
    ref, oracle = float(row["reference_rmse_mm"]), float(row["oracle_rmse_mm"])
    assert math.isfinite(ref) and ref > 1e-9
    # the optimiser ran (its knot RMSE is reported) and nothing within 1e-9 mm was found
    assert row["feasible"] == "unknown", row["oracle_note"]
    note = row["oracle_note"]
    assert note.startswith("unknown: no witness") and "best knot RMSE" in note
    assert 1e-9 < oracle <= ref * (1 + 1e-12)  # the best trajectory tried: at most the reference


def test_kalman_agile_campaign_is_sweep_toml_with_only_the_estimator_changed():
    """Its episodes are sweep.toml's (same start poses) and its base scenario is paper-B's
    physics: its rows pool with the oracle campaign's."""
    from dataclasses import replace

    from dmfftc.campaign import episodes, load_sweep_spec
    from dmfftc.scenario.loader import read_toml

    agile = load_sweep_spec(ROOT / "examples" / "sweep_kalman_agile.toml")
    plain = load_sweep_spec(ROOT / "examples" / "sweep.toml")
    a, p = episodes(agile), episodes(plain)
    assert [(e.faults, e.pose, e.theta0) for e in a] == [(e.faults, e.pose, e.theta0) for e in p]
    base = agile.base_config()
    assert base.estimator.kind == "kalman" and base.estimator.params == {"q": 0.01}
    cfg = a[0].config(base, agile)
    assert cfg.estimator.params == {"q": 0.01}  # the campaign keeps the tuned estimator
    ref = p[0].config(plain.base_config(), plain).with_overrides(estimator="kalman")
    same = dict(name=ref.name, description="", paper_rmse_mm=None)  # labels, not physics
    assert replace(cfg, estimator=ref.estimator, **same) == replace(ref, **same)
    examples = ROOT / "examples"
    poolable(
        [
            (
                "oracle",
                {"spec": {}},
                read_toml(ROOT / "docs/campaigns/oracle-fast/config.toml", "c"),
            ),
            ("agile", {"spec": {}}, read_toml(examples / "paper-B-kalman-agile.toml", "c")),
        ]
    )


def test_pooled_rows_is_the_library_side_of_the_table(tmp_path: Path):
    """Folders of the same name in two places are told apart by path; noise must agree."""
    from dmfftc.campaign.coverage import pooled_rows

    (tmp_path / "x").mkdir()
    (tmp_path / "y").mkdir()
    a, b = _folder(tmp_path / "x", "run"), _folder(tmp_path / "y", "run")
    rows, left = pooled_rows([a, b])
    assert len(rows) == 6 and left == 0
    assert {r["run"] for r in rows} == {
        f"model-free/kalman/min-norm ({a})",
        f"model-free/kalman/min-norm ({b})",
    }
    noisy = _folder(tmp_path, "noisy", noise=[1e-4])  # the sweep's encoder noise differs
    with pytest.raises(ConfigError, match="noise"):
        pooled_rows([a, noisy])
    with pytest.raises(ConfigError, match="no sweep.json"):
        pooled_rows([a, tmp_path])

"""Campaign coverage columns (issue 14): reference run, oracle, objectives, old files resume."""

import csv
import math
from pathlib import Path

import pytest

from dmfftc import ConfigError
from dmfftc.campaign import FIELDS, SweepSpec, episodes, read_rows, run_campaign, summarize
from dmfftc.campaign.summary import write_summary

SMALL = dict(
    name="cov",
    base="paper-B",
    duration=1.0,
    min_faults=1,
    max_faults=1,
    fault_joints=(6,),
    poses=2,
    min_sigma=0.02,
)


@pytest.fixture(scope="module")
def oracle_rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("cov")
    spec = SweepSpec(**SMALL, oracle=True)
    rows = run_campaign(spec, out, workers=1, progress=False)
    return spec, out, rows


def test_oracle_campaign_fills_the_new_columns(oracle_rows):
    spec, _out, rows = oracle_rows
    assert len(rows) == 2
    for r in rows:
        assert r["objective"] == "min-norm"
        ref = float(r["reference_rmse_mm"])
        assert math.isfinite(ref)
        assert (r["reference_ok"] == "True") == (ref <= spec.success_rmse_mm)
        assert r["feasible"] in ("yes", "no", "unknown")
        if r["feasible"] == "yes":  # a witness within the threshold
            assert float(r["oracle_rmse_mm"]) <= spec.success_rmse_mm
            assert r["oracle_note"].startswith("witness")
        if r["success"] == "True" or r["reference_ok"] == "True":
            assert r["feasible"] == "yes"  # a successful run is itself a witness


def test_summary_reports_success_among_feasible(oracle_rows):
    _spec, out, rows = oracle_rows
    (s,) = summarize(rows)
    feas = [r for r in rows if r["feasible"] == "yes"]
    assert s["feasible"] == len(feas)
    want = sum(r["success"] == "True" for r in feas) / len(feas) if feas else math.nan
    assert s["success_among_feasible"] == pytest.approx(want, nan_ok=True)
    ref = sum(r["reference_ok"] == "True" for r in rows) / len(rows)
    assert s["reference_success_rate"] == pytest.approx(ref)
    md = write_summary([s], out)["markdown"].read_text()
    assert "success among feasible" in md and "true-model success" in md


def test_objectives_multiply_the_episodes_and_keep_min_norm_keys():
    plain = episodes(SweepSpec(**SMALL))
    both = episodes(SweepSpec(**SMALL, objectives=["min-norm", "mid-range"]))
    assert len(both) == 2 * len(plain)
    assert {e.key for e in plain} <= {e.key for e in both}  # min-norm keys unchanged
    assert {e.objective for e in both} == {"min-norm", "mid-range"}
    with pytest.raises(ConfigError, match="sweep.objectives: 'bogus' is unknown; valid: min-norm"):
        SweepSpec(**SMALL, objectives=["bogus"])
    with pytest.raises(ConfigError, match="sweep.oracle must be true or false"):
        SweepSpec(**SMALL, oracle="yes")


def test_a_file_written_before_the_new_columns_still_resumes(tmp_path: Path):
    old = FIELDS[: FIELDS.index("seconds") + 1]  # the columns before issue 14
    spec = SweepSpec(**SMALL)
    ep = episodes(spec)[0]
    (first,) = run_campaign(spec, tmp_path, workers=1, progress=False, limit=1)
    row = {k: first[k] for k in old}
    path = tmp_path / "episodes.csv"
    with path.open("w", newline="") as fh:  # the file as a dmfftc before issue 14 wrote it
        w = csv.DictWriter(fh, fieldnames=old)
        w.writeheader()
        w.writerow(row)
    (kept,) = read_rows(path)
    assert kept["key"] == ep.key and kept["feasible"] == ""
    rows = run_campaign(spec, tmp_path, workers=1, progress=False)  # probes the old row
    assert len(rows) == 2 and rows[0] == {**kept, "seconds": row["seconds"]}


def test_coverage_example_campaigns_validate():
    from dmfftc.campaign import load_sweep_spec

    root = Path(__file__).resolve().parent.parent / "examples"
    cov = load_sweep_spec(root / "sweep_coverage.toml")
    assert cov.oracle and len(episodes(cov)) == 21 * 5
    full = episodes(load_sweep_spec(root / "sweep.toml"))
    assert {e.key for e in episodes(cov)} <= {e.key for e in full}  # the same first poses
    obj = load_sweep_spec(root / "sweep_objectives.toml")
    assert len(episodes(obj)) == 6 * 5 * 3


def test_a_success_of_any_row_of_the_same_episode_is_a_witness():
    from dmfftc.campaign.summary import pool_witnesses

    def row(pose, objective, success, feasible):
        r = dict.fromkeys(FIELDS, "")
        r.update(robot="base", trajectory="-1", faults="1", pose=pose, objective=objective)
        r.update(success=success, reference_ok="False", feasible=feasible)
        return r

    rows = [
        row("0", "min-norm", "False", "unknown"),
        row("0", "mid-range", "True", ""),  # same pose, another objective: succeeded
        row("1", "min-norm", "False", "unknown"),
    ]
    pooled = pool_witnesses(rows)
    assert [r["feasible"] for r in pooled] == ["yes", "", "unknown"]
    assert rows[0]["feasible"] == "unknown"  # the input is not modified


def test_coverage_table_pools_feasibility_and_reference_across_campaigns():
    from dmfftc.campaign.coverage import coverage_markdown, coverage_table

    def row(pose, objective, success, ref="", feasible=""):
        r = dict.fromkeys(FIELDS, "")
        r.update(robot="base", trajectory="-1", faults="3", pose=pose, objective=objective)
        r.update(controller="model-free", estimator="ds1", success=success)
        r.update(reference_ok=ref, feasible=feasible)
        return r

    rows = [  # an oracle campaign (min-norm) and a campaign of another objective
        row("0", "min-norm", "False", "True", "yes"),
        row("1", "min-norm", "False", "False", "unknown"),
        row("2", "min-norm", "True", "True", "yes"),
        row("0", "mid-range", "True"),
        row("1", "mid-range", "True"),  # makes pose 1 feasible for every row
        row("2", "mid-range", "False"),
    ]
    t = {(x["faults"], x["run"]): x for x in coverage_table(rows)}
    mn, mr = t[("3", "model-free/ds1/min-norm")], t[("3", "model-free/ds1/mid-range")]
    assert (mn["success"], mn["feasible"], mn["success_among_feasible"]) == (1, 3, 1)
    assert (mr["success"], mr["feasible"], mr["success_among_feasible"]) == (2, 3, 2)
    assert mn["true_model_success"] == 2 and mr["true_model_success"] == 2
    assert t[("all single locks", "model-free/ds1/mid-range")]["episodes"] == 3
    assert "| θ3 | model-free/ds1/min-norm | 3 | 1/3 (33 %) |" in coverage_markdown(
        coverage_table(rows)
    )


def test_a_witness_locking_more_joints_is_one_for_fewer():
    from dmfftc.campaign.coverage import coverage_table, witnessed

    won = {("base", "-1", "2+4", "0")}
    assert witnessed(("base", "-1", "2", "0"), won)  # joint 4 held still: a witness
    assert witnessed(("base", "-1", "4", "0"), won)
    assert witnessed(("base", "-1", "none", "0"), won)
    assert not witnessed(("base", "-1", "2", "1"), won)  # another pose
    assert not witnessed(("base", "-1", "2+4+5", "0"), won)  # more locks: not implied
    assert not witnessed(("base", "-1", "3", "0"), won)

    def row(faults, success):
        r = dict.fromkeys(FIELDS, "")
        r.update(robot="base", trajectory="-1", faults=faults, pose="0", objective="min-norm")
        r.update(controller="model-free", estimator="ds1", success=success)
        r.update(reference_ok="False", feasible="unknown")
        return r

    t = {x["faults"]: x for x in coverage_table([row("2", "False"), row("2+4", "True")])}
    assert t["2"]["feasible"] == 1 and t["2"]["success_among_feasible"] == 0
    from dmfftc.campaign.summary import pool_witnesses

    pooled = pool_witnesses([row("2", "False"), row("2+4", "True")])
    assert pooled[0]["feasible"] == "yes"


def test_oracle_effort_fast_is_a_new_spec_key_that_old_folders_do_not_see(tmp_path: Path):
    from dmfftc.campaign import load_sweep_spec
    from dmfftc.campaign.spec import spec_digest

    root = Path(__file__).resolve().parent.parent / "examples"
    full = load_sweep_spec(root / "sweep_oracle.toml")
    assert full.oracle and full.oracle_effort == "fast" and len(episodes(full)) == 1050
    assert {e.key for e in episodes(full)} == {
        e.key for e in episodes(load_sweep_spec(root / "sweep.toml"))
    }  # the same episodes (keys) as examples/sweep.toml
    assert "oracle_effort" not in spec_digest(SweepSpec(**SMALL, oracle=True))["spec"]
    assert (
        spec_digest(SweepSpec(**SMALL, oracle=True, oracle_effort="fast"))["spec"]["oracle_effort"]
        == "fast"
    )
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nbase = "paper-B"\noracle = true\noracle_effort = "huge"\n')
    with pytest.raises(ConfigError, match="oracle_effort"):
        load_sweep_spec(bad)


def test_fast_oracle_campaign_rows_match_the_full_one_where_a_run_is_the_witness(oracle_rows):
    _spec, _out, rows = oracle_rows
    fast = SweepSpec(**SMALL, oracle=True, oracle_effort="fast")
    from dmfftc.campaign.coverage import coverage_columns

    base = fast.base_config()
    for ep, row in zip(episodes(fast), rows, strict=True):
        cols = coverage_columns(ep, fast, base, None)
        assert cols["feasible"] in ("yes", "unknown")
        assert cols["reference_rmse_mm"] == pytest.approx(float(row["reference_rmse_mm"]), abs=1e-9)
        if row["reference_ok"] == "True":  # the true-model run is the witness for both
            assert cols["feasible"] == "yes"
            assert cols["oracle_rmse_mm"] == pytest.approx(float(row["oracle_rmse_mm"]), abs=1e-9)


def test_rows_pool_by_start_angles_not_by_pose_index():
    from dmfftc.campaign import load_sweep_spec
    from dmfftc.campaign.coverage import coverage_table

    root = Path(__file__).resolve().parent.parent / "examples"
    both = {(e.faults, e.pose): e.theta0 for e in episodes(load_sweep_spec(root / "sweep.toml"))}
    singles = episodes(load_sweep_spec(root / "sweep_objectives.toml"))  # max_faults = 1
    assert any(e.theta0 != both[(e.faults, e.pose)] for e in singles)  # other poses, same index

    def row(theta0, success, feasible=""):
        r = dict.fromkeys(FIELDS, "")
        r.update(robot="base", trajectory="-1", faults="3", pose="0", theta0=theta0)
        r.update(controller="model-free", estimator="ds1", objective="min-norm")
        r.update(success=success, reference_ok="False", feasible=feasible)
        return r

    t = coverage_table([row("0.1 0.2", "False", "unknown"), row("0.3 0.4", "True")])
    assert t[0]["episodes"] == 2 and t[0]["feasible"] == 1  # not pooled into one pose


def test_summary_without_coverage_names_the_objective_of_each_row(tmp_path):
    """Two objectives, no reference/oracle columns: the markdown tells the rows apart."""
    base = {
        "faults": "3",
        "controller": "model-free",
        "solver": "exact",
        "estimator": "ds1",
        "noise": "0",
        "rmse_mm": "0.001",
        "success": "True",
        "error": "",
        "seconds": "1",
        "robot": "base",
        "trajectory": "-1",
        "pose": "0",
    }
    rows = [{**base, "objective": "min-norm"},
            {**base, "objective": "excite", "success": "False", "rmse_mm": "5"}]  # fmt: skip
    summary = summarize(rows)
    lines = write_summary(summary, tmp_path)["markdown"].read_text().splitlines()
    assert lines[0].rstrip().endswith("| objective |")
    cells = {line.split("|")[-2].strip() for line in lines[2:]}
    assert cells == {"min-norm", "excite"}

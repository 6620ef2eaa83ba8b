"""The command line: summaries, JSON, outputs, and one-line errors with exit code 2."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dmfftc.cli import main


def test_run_json_has_the_documented_fields(capsys, tmp_path):
    code = main(["run", "paper-B", "--duration", "1", "--json", "--out", str(tmp_path / "o")])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("scenario", "rmse_mm", "max_error_mm", "steps", "loop_seconds", "locked_joints"):
        assert key in d
    assert d["scenario"] == "paper-B" and d["steps"] == 1000
    assert d["locked_joints"][0]["joint"] == 3
    assert d["locked_joints"][0]["max_motion_rad"] <= 1e-12
    files = {p.name for p in (tmp_path / "o").iterdir()}
    assert {
        "timeseries.npz",
        "summary.json",
        "path.png",
        "error.png",
        "joint_angles.png",
        "joint_velocities.png",
        "jacobian_col3.png",
    } <= files


def test_list_names_the_scenarios_and_solvers(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "paper-A" in out and "lvi" in out and "exact" in out and "ds1" in out


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["run", "paper-Z"], "scenario 'paper-Z' is unknown"),
        (["run", "paper-B", "--solver", "cvxpy"], "solver 'cvxpy' is unknown"),
        (["run", "paper-B", "--estimator", "magic"], "estimator 'magic' is unknown"),
    ],
)
def test_bad_names_exit_2_with_one_line(capsys, tmp_path, argv, match):
    out = tmp_path / "never"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and match in err and "Traceback" not in err
    assert not out.exists()  # nothing half-written


def test_bad_scenario_file_exits_2(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(
        "theta0 = [0.0]\n[robot]\npreset = 'jaco2'\n[trajectory]\nkind = 'paper67'\n"
        "[[faults]]\nkind = 'lock'\njoints = [9]\n"
    )
    assert main(["run", str(p)]) == 2
    err = capsys.readouterr().err
    assert "joint 9 is outside 1..6" in err


def test_infeasible_fault_set_exits_2_and_writes_nothing(tmp_path, capsys):
    p = tmp_path / "rank.toml"
    p.write_text(
        "theta0 = [1.596, 2.341, 3.045, -2.498, -1.131, 0.77]\nduration = 2.0\n"
        "[robot]\npreset = 'jaco2'\n[trajectory]\nkind = 'paper67'\n"
        "[[faults]]\nkind = 'lock'\njoints = [1, 2, 3]\nstart = 1.0\n"
    )
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "rank" in err and err.count("\n") == 0
    assert not out.exists()


def test_argument_errors_exit_2_from_a_real_process(tmp_path):
    for argv in (
        ["run", "paper-B", "--iterations", "0"],
        ["run", "paper-B", "--duration", "-1"],
        ["run", "paper-B", "--duration", "nan"],
    ):
        p = subprocess.run(
            [sys.executable, "-m", "dmfftc", *argv], capture_output=True, text=True, cwd=tmp_path
        )
        assert p.returncode == 2, argv
        assert "Traceback" not in p.stderr and p.stdout == ""


def test_reproduce_writes_a_report(tmp_path, monkeypatch, capsys):
    import dmfftc.report as report

    # the full run is exercised by `dmfftc reproduce`; here two short scenarios
    monkeypatch.setattr(report, "REPRODUCED", ("paper-A", "paper-B"))
    from dmfftc.scenario import config as cfgmod

    orig = cfgmod.ScenarioConfig.with_overrides

    def short(self, **kw):
        kw.setdefault("duration", 0.5)
        return orig(self, **kw)

    monkeypatch.setattr(cfgmod.ScenarioConfig, "with_overrides", short)
    out = tmp_path / "rep"
    assert main(["reproduce", "--out", str(out), "--iterations", "5"]) == 0
    text = (out / "report.md").read_text()
    assert "| paper-B |" in text and "lvi×5" in text and "exact" in text
    assert (out / "paper-B" / "error.png").stat().st_size > 1000
    assert not [p for p in Path(tmp_path).iterdir() if p.name.startswith(".rep")]
    from dmfftc.scenario import load_scenario

    rerun = load_scenario(out / "paper-B" / "config-lvi.toml")  # each run's resolved config
    assert rerun.controller.solver == "lvi" and rerun.controller.iterations == 5


def test_reproduce_skips_a_scenario_whose_extra_is_missing(tmp_path, monkeypatch):
    import dmfftc.report as report
    from dmfftc.errors import BackendNotInstalledError

    def no_mujoco(cfg):
        raise BackendNotInstalledError(
            "the MuJoCo plant needs 'mujoco': pip install 'dmfftc[mujoco]'"
        )

    monkeypatch.setattr(report, "simulate", no_mujoco)
    rows = report.reproduce(tmp_path, scenarios=("paper-exp-drawing",), figures=False)
    (row,) = rows
    assert "pip install" in row.skipped and row.passed is None
    text = report.write_report(rows, tmp_path, 50).read_text()
    assert "| paper-exp-drawing |" in text and "skipped:" in text


def test_reproduce_compiles_each_scenarios_kernels_before_its_timed_loop(tmp_path, monkeypatch):
    """The report's loop times hold no compiling: each run is warmed first (warm_readable)."""
    import dmfftc.report as report

    calls: list[tuple[str, str, float]] = []
    real = report.simulate

    def warm(cfg):
        calls.append(("warm", cfg.controller.solver, cfg.duration))
        return 1.5

    def run(cfg):
        calls.append(("simulate", cfg.controller.solver, cfg.duration))
        return real(cfg.with_overrides(duration=0.05))  # short: the order is under test

    monkeypatch.setattr(report, "warm_readable", warm)
    monkeypatch.setattr(report, "simulate", run)
    rows = report.reproduce(tmp_path, scenarios=("paper-B",), figures=False)
    assert [c[:2] for c in calls] == [
        ("warm", "lvi"),
        ("simulate", "lvi"),
        ("warm", "exact"),
        ("simulate", "exact"),
    ]
    assert calls[0][2] == calls[1][2]  # the very configuration that is then run
    assert [r.solver for r in rows] == ["lvi×50", "exact"]

"""The runnable examples run (the TOML example is run by test_scenario.py)."""

import runpy
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_quickstart_runs_and_both_solvers_track():
    module = runpy.run_path(str(EXAMPLES / "quickstart.py"))
    results = module["main"](duration=2.0)
    assert [r.config.controller.solver for r in results] == ["lvi", "exact"]
    for r in results:
        assert r.rmse_mm < 0.0006
        assert r.locked_motion()[0]["max_motion_rad"] <= 1e-12


def test_quickstart_as_a_script():
    p = subprocess.run(
        [sys.executable, str(EXAMPLES / "quickstart.py"), "--duration", "0.5"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout.count("paper-B") == 2


def test_time_loop_times_the_loop_of_the_run_simulate_fast_makes():
    import numpy as np

    from dmfftc import get_scenario
    from dmfftc.engine import simulate_fast

    module = runpy.run_path(str(EXAMPLES / "time_loop.py"))
    cpu, wall, result = module["time_loop"]("paper-B", runs=2, duration=0.3)
    assert len(cpu) == len(wall) == 2 and all(t > 0.0 for t in cpu + wall)
    reference = simulate_fast(get_scenario("paper-B").with_overrides(duration=0.3))
    np.testing.assert_array_equal(result.command, reference.command)
    assert result.status == "ok" and result.loop_seconds == wall[-1]


def test_time_loop_as_a_script_and_its_bad_input():
    run = [sys.executable, str(EXAMPLES / "time_loop.py")]
    p = subprocess.run([*run, "--runs", "1", "--duration", "0.2"], capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("paper-B: 200 steps, median over 1 runs: loop ")
    bad_input = (
        (["--runs", "0"], "--runs must be at least 1"),
        (["paper-Q"], "paper-Q"),
        (["--iterations", "5"], "iterations applies to the lvi solver only"),  # not ignored
    )
    for bad, says in bad_input:
        p = subprocess.run([*run, *bad], capture_output=True, text=True, timeout=300)
        assert p.returncode == 2 and says in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_time_loop_says_when_the_run_lost_its_path(monkeypatch, capsys):
    """The script's exit status and last line for a run that did not stay ``ok`` (its timing
    function replaced by one returning such a run: the status handling alone)."""
    import dataclasses

    import pytest

    from dmfftc.cli import EXIT_NOT_OK

    module = runpy.run_path(str(EXAMPLES / "time_loop.py"))
    cpu, wall, result = module["time_loop"]("paper-B", runs=1, duration=0.1)
    lost = dataclasses.replace(result.health, status="tracking_lost", reason="error 5 mm")
    monkeypatch.setattr(type(result), "health", property(lambda self: lost))
    monkeypatch.setitem(module, "time_loop", lambda *a, **k: (cpu, wall, result))
    monkeypatch.setattr(sys, "argv", ["time_loop.py", "--runs", "1"])
    with pytest.raises(SystemExit) as stop:
        module["main"]()
    assert stop.value.code == EXIT_NOT_OK
    assert capsys.readouterr().err.strip() == "time_loop.py: status tracking_lost: error 5 mm"


def test_detection_study_runs_and_reports_every_joint():
    module = runpy.run_path(str(EXAMPLES / "detection_study.py"))
    rows = module["study"](runs=2, lock_runs=1, duration=4.0, settings=((0.0, 0.0),))
    (row,) = rows
    assert row["false_alarm_runs"] == 0 and row["tracked"] == 2
    cases = row["locks"]
    assert [c["joint"] for c in cases] == [1, 2, 3, 4, 5, 6]
    # joints 1-5 move the end-effector and are found within a few samples when noise-free,
    # within the bound (one sample without noise) + 20 ms
    for c in cases[:5]:
        assert 0 < c["latency_s"] <= 0.005
        assert module["verdict"](c) == "ok"
    assert "| 0 | 0 | 0 of 2 |" in module["table"](rows)


def test_estimator_study_runs_every_combination():
    module = runpy.run_path(str(EXAMPLES / "estimator_study.py"))
    rmse, resets = module["run"]("paper-B", "kalman", 1e-5, duration=1.0)
    assert rmse < 0.05 and resets == 0
    rmse, _ = module["run"]("paper-B", "ds1", 0.0, duration=1.0)
    assert rmse < 0.001


def test_sweep_example_is_the_issues_campaign(tmp_path):
    from dmfftc.campaign import episodes, load_sweep_spec, run_campaign

    spec = load_sweep_spec(EXAMPLES / "sweep.toml")
    eps = episodes(spec)
    # the 21 one- and two-joint lock subsets of the Jaco2 x 50 start poses
    assert len(eps) == 1050 and len({e.faults for e in eps}) == 21
    rows = run_campaign(spec, tmp_path, workers=1, progress=False, limit=2)
    assert len(rows) == 2 and all(r["error"] == "" for r in rows)


def test_estimator_sweep_example_validates():
    from dmfftc.campaign import episodes, load_sweep_spec

    eps = episodes(load_sweep_spec(EXAMPLES / "sweep_estimators.toml"))
    assert len(eps) == 40 and {e.estimator for e in eps} == {"ds1", "kalman"}
    assert {e.faults for e in eps} == {(6,)}


def test_own_loop_example_tracks_with_the_public_runtime():
    """examples/own_loop.py: ≤ 30 lines, public API only, a noisy arm with a locked joint."""
    path = EXAMPLES / "own_loop.py"
    assert len(path.read_text().splitlines()) <= 30
    p = subprocess.run(
        [sys.executable, str(path)], capture_output=True, text=True, timeout=300, check=False
    )
    assert p.returncode == 0, p.stderr
    words = p.stdout.split()
    assert words[:4] == ["state", "tracking,", "status", "ok,"], p.stdout
    rmse = float(words[words.index("RMSE") + 1])
    assert rmse < 0.5, p.stdout  # measured 0.042 mm (σ = 1 µm sensors, 2 cm circle)


def test_every_example_file_validates():
    """Each TOML in examples/ loads as what its name says (a sweep spec or a scenario)."""
    import pytest

    from dmfftc.campaign import episodes, load_sweep_spec
    from dmfftc.errors import ConfigError
    from dmfftc.scenario import load_scenario

    files = sorted(EXAMPLES.glob("*.toml"))
    assert len(files) >= 10
    for path in files:
        if path.name.startswith("sweep"):
            assert len(episodes(load_sweep_spec(path))) >= 1, path.name
        else:
            cfg = load_scenario(path)
            assert cfg.duration > 0 and cfg.dt > 0, path.name
    with pytest.raises(ConfigError, match="unknown key 'description'"):  # the loader checks
        load_sweep_spec(EXAMPLES / "scenario.toml")

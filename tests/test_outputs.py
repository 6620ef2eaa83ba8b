"""Outputs checked first and never mixed: signals, resumed sweeps, hopeless but valid runs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dmfftc.campaign import SweepSpec, read_rows, run_campaign
from dmfftc.cli import main
from dmfftc.scenario import load_scenario
from dmfftc.simulation import simulate

ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}


def _wait(predicate, timeout: float = 120.0) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def test_sigterm_leaves_no_hidden_temporary_folder(tmp_path):
    out = tmp_path / "report"
    cmd = [sys.executable, "-m", "dmfftc", "reproduce", "--out", str(out), "--no-figures"]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    hidden = lambda: [p for p in tmp_path.iterdir() if p.name.startswith(".report.")]  # noqa: E731
    assert _wait(lambda: bool(hidden())), "the atomic write's temporary folder never appeared"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    lines = err.decode().strip().splitlines()
    assert proc.returncode == 130, lines
    # the interrupt's line (a compile notice may print around it, from its own thread)
    assert "dmfftc: interrupted" in lines, lines
    assert hidden() == [] and not out.exists()


_PROBE = """
import sys
from dmfftc import cli

def interrupt():  # a KeyboardInterrupt out of code run from a source string, as numba's
    exec("raise KeyboardInterrupt")

if sys.argv[1] == "command":  # through dmfftc.cli.main and its own handler
    cli._cmd_list = interrupt  # looked up when `dmfftc list` runs
    sys.exit(cli.main(["list"]))
try:  # the same interrupt handled by plain code: CPython's flag stays set
    interrupt()
except KeyboardInterrupt:
    pass
sys.exit(130)
"""


def test_a_handled_interrupt_exits_130_under_python_m(tmp_path):
    # CPython's python -m exits by SIGINT (-2) after a KeyboardInterrupt left an exec'd source
    # string, even a caught one (the CI failure of test_sigterm above); cli.main's handler
    # clears that flag, so the command's 130 reaches the parent
    (tmp_path / "probe.py").write_text(_PROBE)

    def run(how: str) -> subprocess.CompletedProcess[bytes]:
        cmd = [sys.executable, "-m", "probe", how]
        return subprocess.run(cmd, cwd=tmp_path, env=ENV, capture_output=True, timeout=120)

    bare, command = run("bare"), run("command")
    if (3, 11) <= sys.version_info[:2] <= (3, 13):  # the versions checked: the probe is real
        assert bare.returncode == -2, bare.stderr.decode()
    assert command.returncode == 130, command.stderr.decode()
    assert command.stderr.decode().strip().splitlines() == ["dmfftc: interrupted"]


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def _alive(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in status


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs /proc (Linux)")
def test_pool_workers_die_with_the_main_process(tmp_path):
    spec = tmp_path / "spec.toml"
    # a qpsolvers backend: the readable loop, so worker processes (the fast engine would use
    # threads; kalman and then the pseudoinverse, used here before, run compiled since
    # 2026-12-24 and 2026-12-25)
    spec.write_text(
        'name = "k"\nbase = "paper-B"\nduration = 20.0\nmax_faults = 1\nposes = 4\n'
        'solvers = ["qpsolvers:daqp"]\n'
    )
    from dmfftc.campaign import episodes, load_sweep_spec
    from dmfftc.engine import unsupported_reason

    loaded = load_sweep_spec(spec)
    first = episodes(loaded)[0].config(loaded.base_config(), loaded)
    assert unsupported_reason(first) is not None  # else the episodes run on threads
    cmd = [sys.executable, "-m", "dmfftc", "sweep", str(spec), "--out", str(tmp_path / "o")]
    cmd += ["--jobs", "2", "--chunk", "1", "--no-progress"]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    assert _wait(lambda: len(_children(proc.pid)) >= 2), "no pool workers started"
    workers = _children(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)  # the main process only, not its group
    proc.wait()
    assert _wait(lambda: not any(_alive(w) for w in workers), timeout=20), workers


SMALL = dict(name="r", base="paper-B", duration=0.3, max_faults=1, fault_joints=(3, 4), poses=2)


def _spec(path: Path, **over) -> Path:
    items = {**SMALL, **over}
    lines = [
        f"{k} = {json.dumps(list(v) if isinstance(v, tuple) else v)}" for k, v in items.items()
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_changed_spec_is_refused_in_the_same_out_and_rows_are_kept(tmp_path, capsys):
    out = tmp_path / "camp"
    spec = _spec(tmp_path / "spec.toml")
    assert main(["sweep", str(spec), "--out", str(out), "--no-progress", "--jobs", "1"]) == 0
    capsys.readouterr()
    rows = read_rows(out / "episodes.csv")
    assert len(rows) == 4 and (out / "sweep.json").is_file() and (out / "config.toml").is_file()
    for over, changed in (
        ({"duration": 0.4}, "duration"),
        ({"base": "paper-C"}, "base"),
        ({"pose_seed": 1}, "pose_seed"),
        ({"success_rmse_mm": 1.0}, "success_rmse_mm"),
    ):
        _spec(spec, **over)
        argv = ["sweep", str(spec), "--out", str(out), "--no-progress", "--jobs", "1"]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"changed: {changed}" in err, err
        assert read_rows(out / "episodes.csv") == rows  # untouched
    _spec(spec)  # the same spec again resumes: nothing new to run
    assert main(["sweep", str(spec), "--out", str(out), "--no-progress", "--jobs", "1"]) == 0
    assert read_rows(out / "episodes.csv") == rows


def test_episode_keys_cover_every_setting_that_changes_a_result():
    from dmfftc.campaign import episodes

    base = {e.label: e.key for e in episodes(SweepSpec(**SMALL))}
    for over in ({"duration": 0.4}, {"base": "paper-C"}, {"success_rmse_mm": 1.0}):
        other = {e.label: e.key for e in episodes(SweepSpec(**{**SMALL, **over}))}
        assert set(other) == set(base)  # the same episodes by name ...
        assert not set(other.values()) & set(base.values()), over  # ... never the same key


def test_a_changed_base_scenario_file_is_refused_on_resume(tmp_path):
    scenario = tmp_path / "base.toml"
    text = (
        "theta0 = [1.596, 2.341, 3.045, -2.498, -1.131, 0.77]\nduration = 0.3\n"
        '[robot]\npreset = "jaco2"\n[trajectory]\nkind = "paper67"\n'
    )
    scenario.write_text(text)
    spec = SweepSpec(**{**SMALL, "base": str(scenario)})
    run_campaign(spec, tmp_path / "o", workers=1, progress=False, limit=1)
    scenario.write_text(text + "[controller]\nmu1 = 50.0\n")
    with pytest.raises(Exception, match="base scenario's settings"):
        run_campaign(spec, tmp_path / "o", workers=1, progress=False)
    assert len(read_rows(tmp_path / "o" / "episodes.csv")) == 1


HOPELESS = """\
theta0 = {theta0}
duration = 2.0
[robot]
preset = "jaco2"
[trajectory]
kind = "circle"
radius = {radius}
period = 2.0
"""


@pytest.mark.parametrize(
    ("theta0", "radius"),
    [
        ("[1.596, 2.341, 3.045, -2.498, -1.131, 0.77]", 5.0),  # a 5 m circle: out of reach
        ("[1.596, 1e6, 3.045, -2.498, -1.131, 0.77]", 0.03),  # θ2 = 1e6 rad: far off its range
    ],
)
def test_valid_but_hopeless_runs_finish_and_say_so(tmp_path, theta0, radius):
    path = tmp_path / "hopeless.toml"
    path.write_text(HOPELESS.format(theta0=theta0, radius=radius))
    res = simulate(load_scenario(path))
    d = res.to_dict()
    assert np.all(np.isfinite(res.command))  # safe whatever happens
    # the result says the path was lost: a large error, and a QP whose equality is not met
    assert d["rmse_mm"] > 100.0 and d["residual_median"] > 1.0, d
    if "status" in d:  # added by the runtime work (issue 9): a lost run is not "ok"
        assert d["status"] != "ok"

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
    p = subprocess.run([sys.executable, str(EXAMPLES / "quickstart.py"), "--duration", "0.5"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.count("paper-B") == 2

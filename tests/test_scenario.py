"""Scenario registry and TOML files: the README example runs, bad files are refused."""

import math
from pathlib import Path

import pytest

from dmfftc import ConfigError, UnknownNameError, simulate
from dmfftc.scenario import available_scenarios, get_scenario, load_scenario

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "scenario.toml"

PAPER = ["paper-A", "paper-B", "paper-C", "paper-E", "paper-F", "paper-G"]


def test_registry_has_the_paper_scenarios_with_their_settings():
    assert set(PAPER) <= set(available_scenarios())
    a = get_scenario("paper-A")
    assert a.dt == 1e-3 and a.duration == 20.0
    assert a.controller.mu1 == 100.0 and a.estimator.mu2 == 100.0
    assert a.theta0 == (1.596, 2.341, 3.045, -2.498, -1.131, 0.77)
    e = get_scenario("paper-E")
    assert e.duration == 30.0 and e.controller.mu1 == 200.0 and e.estimator.mu2 == 200.0
    assert [(f.joints, f.start, f.end) for f in e.faults] == [
        ((3,), 10.0, 20.0),
        ((4, 5), 20.0, math.inf),
    ]
    g = get_scenario("paper-G")
    assert [(f.joints, f.start, f.end) for f in g.faults] == [
        ((3,), 8.0, 12.0),
        ((4,), 12.0, math.inf),
    ]


def test_unknown_scenario_lists_the_valid_ones():
    with pytest.raises(UnknownNameError, match="paper-A"):
        load_scenario("paper-Z")


def test_readme_example_file_runs_and_tracks():
    cfg = load_scenario(EXAMPLE)
    assert cfg.robot.n == 7 and cfg.controller.solver == "lvi"
    res = simulate(cfg)
    assert res.rmse_mm < 0.01
    assert all(lm["max_motion_rad"] <= 1e-12 for lm in res.locked_motion())
    (sl,) = res.speed_limit_report()
    assert sl["joint"] == 5 and sl["max_command_over_limit"] <= 1e-12


def test_readme_documents_every_key_of_the_example():
    readme = (EXAMPLE.parents[1] / "README.md").read_text()
    assert "examples/scenario.toml" in readme
    for key in ("theta0", "[robot]", "[trajectory]", "[[faults]]", "[controller]", "[estimator]"):
        assert key in readme


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


BASE = """
theta0 = [1.596, 2.341, 3.045, -2.498, -1.131, 0.77]
[robot]
preset = "jaco2"
[trajectory]
kind = "paper67"
"""


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        ("colour = 'red'\n", "unknown key 'colour'"),
        ("dt = -0.001\n", "dt must be"),
        ("dt = 0.0\n", "dt must be"),
        ("duration = nan\n", "must be a finite number"),
        ("[controller]\nsolvr = 'lvi'\n", "controller: unknown key 'solvr'"),
        ("[estimator]\nmu2 = inf\n", "estimator.mu2"),
        ("[[faults]]\nkind = 'lock'\njoints = [7]\n", "joint 7 is outside 1..6"),
        ("[[faults]]\nkind = 'lock'\njoints = [0]\n", "joint 0 is outside 1..6"),
        ("[[faults]]\nkind = 'lock'\njoints = [1, 2, 3, 4]\n", "leaving 2 free joint"),
    ],
)
def test_bad_scenario_files(tmp_path, extra, match):
    # top-level keys must come before the tables
    text = extra + BASE if not extra.startswith("[") else BASE + extra
    with pytest.raises(ConfigError, match=match):
        load_scenario(_write(tmp_path, text))


def test_theta0_length_and_missing_tables(tmp_path):
    with pytest.raises(ConfigError, match="theta0 must have 6 entries"):
        load_scenario(_write(tmp_path, BASE.replace("0.77]", "0.77, 0.1]")))
    with pytest.raises(ConfigError, match="'robot' is required"):
        load_scenario(_write(tmp_path, "theta0 = [0.0]\n[trajectory]\nkind='circle'\n"))
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(_write(tmp_path, "theta0 = [\n"))

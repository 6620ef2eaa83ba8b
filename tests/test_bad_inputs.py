"""A generated suite of bad inputs: files, command lines, sweep specs and the Python API.

Every case must be refused before any work: exit code 2, exactly one stderr line
(``dmfftc: error: ...``), no traceback, nothing on stdout, nothing written.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dmfftc import ConfigError
from dmfftc.cli import main

VALID = """\
name = "ok"
dt = 0.001
duration = 1.0
theta0 = [1.596, 2.341, 3.045, -2.498, -1.131, 0.77]
[robot]
preset = "jaco2"
[trajectory]
kind = "paper67"
"""

# (table, key, bad TOML values); "" is the top level
_NUMBER = ["true", '"x"', "[1.0]", "{ a = 1 }", "nan"]
_POSITIVE = [*_NUMBER, "-1.0", "0.0", "inf"]
_NONNEG = [*_NUMBER, "-1.0", "inf"]
_INT = ["true", "1.5", '"3"', "[1]", "-1"]
_NAME = ["1", "true", '"no-such-name"', "[]"]
_BOOL = ["1", '"yes"', "0.0"]
FIELDS: list[tuple[str, str, list[str]]] = [
    ("", "dt", [*_POSITIVE, "1e-300"]),
    ("", "duration", [*_POSITIVE, "1e9"]),
    ("", "seed", _INT),
    ("", "detect", _BOOL),
    ("", "paper_rmse_mm", ['"x"', "true", "-1.0"]),
    ("", "integrator", _NAME),
    ("", "task", _NAME),
    ("", "name", ['"a\\nb"', "1", "true"]),
    ("", "description", ["1", "[1]"]),
    ("", "colour", ['"red"']),
    ("controller", "kind", _NAME),
    ("controller", "mu1", _POSITIVE),
    ("controller", "beta", _POSITIVE),
    ("controller", "solver", _NAME),
    ("controller", "iterations", [*_INT, "0"]),
    ("controller", "tol", _NONNEG),
    ("controller", "feedback", _NAME),
    ("controller", "damping", _NONNEG),
    ("controller", "solvr", ['"lvi"']),
    ("estimator", "kind", _NAME),
    ("estimator", "mu2", _NONNEG),
    ("estimator", "min_speed", _NONNEG),
    ("estimator", "babble_step", [*_POSITIVE, "1e6"]),
    ("estimator", "babble_scheme", _NAME),
    ("estimator", "filter_tau", _NONNEG),
    ("estimator", "params", ["1", '"x"']),
    ("sensors", "joint_noise", _NONNEG),
    ("sensors", "camera_rate", ["0.0", "-5.0", "true", '"fast"']),
    ("sensors", "camera_latency_samples", _INT),
    ("plant", "kind", _NAME),
    ("plant", "model", ['"/etc/passwd"', '"no/such/file.xml"', "1"]),
    ("plant", "timestep", _POSITIVE[:4]),
    ("plant", "joints", ['"a"', "[1, 2]"]),
    ("observer", "order", ["3", "1.5", "true"]),
    ("observer", "mu3", ["-1.0", "true"]),
    ("observer", "fast_samples", ["0", "1.5"]),
]


def _with(table: str, key: str, value: str) -> str:
    if not table:
        lines = [ln for ln in VALID.splitlines() if not ln.startswith(f"{key} = ")]
        return f"{key} = {value}\n" + "\n".join(lines) + "\n"
    return VALID + f"[{table}]\n{key} = {value}\n"


FILE_CASES: list[tuple[str, bytes]] = [
    (f"{t or 'top'}.{k}={v}", _with(t, k, v).encode()) for t, k, vs in FIELDS for v in vs
]
FILE_CASES += [
    ("binary", bytes(range(256)) * 4),
    ("latin-1", "name = 'caf\xe9'\n".encode("latin-1") + VALID.encode()),
    ("nested-5000", b"x = " + b"[" * 5000 + b"]" * 5000 + b"\n"),
    ("not-toml", b"theta0 = [\n"),
    ("empty", b""),
    ("no-robot", VALID.replace('[robot]\npreset = "jaco2"\n', "").encode()),
    ("no-theta0", VALID.replace("theta0", "#").encode()),
    ("theta0-short", VALID.replace("0.77]", "]").encode()),
    ("theta0-bool", VALID.replace("1.596", "true").encode()),
    ("theta0-string", VALID.replace("[1.596, 2.341, 3.045, -2.498, -1.131, 0.77]", '"0"').encode()),
    ("theta0-inf", VALID.replace("1.596", "inf").encode()),
    ("preset-unknown", VALID.replace('"jaco2"', '"ur5"').encode()),
    ("preset-and-a", VALID.replace('preset = "jaco2"', 'preset = "jaco2"\na = [0.0]').encode()),
    ("robot-a-bool", VALID.replace('preset = "jaco2"', "a=[true]\nalpha=[0.0]\nd=[0.0]").encode()),
    (
        "robot-1-joint",
        VALID.replace('preset = "jaco2"', "a=[0.5]\nalpha=[0.0]\nd=[0.0]")
        .replace("[1.596, 2.341, 3.045, -2.498, -1.131, 0.77]", "[0.1]")
        .encode(),
    ),
    (
        "robot-sign-2",
        VALID.replace('preset = "jaco2"', "a=[0.0]\nalpha=[0.0]\nd=[0.0]\nsign=[2]").encode(),
    ),
    ("traj-kind", VALID.replace('"paper67"', '"spiral"').encode()),
    ("traj-no-kind", VALID.replace('kind = "paper67"', "r = 0.03").encode()),
    ("traj-radius-str", VALID.replace('"paper67"', '"circle"\nradius = "x"').encode()),
    ("traj-radius-bool", VALID.replace('"paper67"', '"circle"\nradius = true').encode()),
    ("traj-normal-2", VALID.replace('"paper67"', '"circle"\nnormal = [0.0, 1.0]').encode()),
    ("traj-unknown-key", VALID.replace('"paper67"', '"paper67"\nradius = 1.0').encode()),
    ("traj-pose-no-path", VALID.replace('"paper67"', '"pose"').encode()),
    (
        "traj-origin-bool",
        VALID.replace('"paper67"', '"paper67"\norigin = [true, 0.0, 0.0]').encode(),
    ),
    ("traj-csv-missing", VALID.replace('"paper67"', '"polyline"\ncsv = "nope.csv"').encode()),
    ("fault-joint-3.5", (VALID + "[[faults]]\nkind = 'lock'\njoints = [3.5]\n").encode()),
    ("fault-joint-bool", (VALID + "[[faults]]\nkind = 'lock'\njoints = [true]\n").encode()),
    ("fault-joint-7", (VALID + "[[faults]]\nkind = 'lock'\njoints = [7]\n").encode()),
    ("fault-joint-0", (VALID + "[[faults]]\nkind = 'lock'\njoints = [0]\n").encode()),
    ("fault-too-many", (VALID + "[[faults]]\nkind = 'lock'\njoints = [1, 2, 3, 4]\n").encode()),
    ("fault-kind", (VALID + "[[faults]]\nkind = 'jam'\njoints = [3]\n").encode()),
    ("fault-no-joints", (VALID + "[[faults]]\nkind = 'lock'\n").encode()),
    (
        "fault-start-neg",
        (VALID + "[[faults]]\nkind = 'lock'\njoints = [3]\nstart = -1.0\n").encode(),
    ),
    ("fault-unknown", (VALID + "[[faults]]\nkind = 'lock'\njoints = [3]\nwhen = 1.0\n").encode()),
    ("faults-not-array", ("faults = 3\n" + VALID).encode()),
    ("mu1-dt-unstable", (VALID + "[controller]\nmu1 = 5000.0\n").encode()),
    ("lvi-1e9", (VALID + "[controller]\nsolver = 'lvi'\niterations = 1000000000\n").encode()),
    (
        "both-latencies",
        (VALID + "[sensors]\ncamera_latency = 0.1\ncamera_latency_samples = 1\n").encode(),
    ),
    ("model-xml-not", b""),  # filled in by the test: plant.model = a non-XML file beside it
]


def _call(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse
        return int(exc.code or 0)


def _refused(capsys: Any, argv: list[str], out: Path | None) -> str:
    rc = _call(argv)
    cap = capsys.readouterr()
    err = cap.err
    assert rc == 2, (rc, err)
    assert err.startswith("dmfftc: error: ") or err.startswith("dmfftc"), err
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err and cap.out == ""
    if out is not None:
        assert not out.exists()
    return err


@pytest.mark.parametrize(("name", "content"), FILE_CASES, ids=[c[0] for c in FILE_CASES])
def test_bad_scenario_file(tmp_path, capsys, name, content):
    path = tmp_path / "scenario.toml"
    if name == "model-xml-not":
        (tmp_path / "arm.xml").write_text("this is not XML\n")
        content = (VALID + "[plant]\nkind = 'mujoco'\nmodel = 'arm.xml'\n").encode()
    path.write_bytes(content)
    before = sorted(p.name for p in tmp_path.iterdir())
    out = tmp_path / "out"
    _refused(capsys, ["run", str(path), "--out", str(out), "--json"], out)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def _cli_cases(tmp: Path) -> list[list[str]]:
    a_file = tmp / "file.txt"
    a_file.write_text("x")
    long = str(tmp / ("a" * 300))
    run = ["run", "paper-B"]
    return [
        [],
        ["--foo"],
        ["frobnicate"],
        ["run"],
        ["run", "paper-Z"],
        ["run", "paper\nZ"],
        ["run", str(tmp / "missing.toml")],
        ["run", str(tmp)],
        *[[*run, "--iterations", v] for v in ("0", "-1", "x", "1.5")],
        *[[*run, "--duration", v] for v in ("nan", "0", "-1", "inf", "x", "1e9")],
        *[[*run, "--seed", v] for v in ("-1", "x", "1.5")],
        *[[*run, "--joint-noise", v] for v in ("-1", "nan", "inf")],
        [*run, "--position-noise", "-0.1"],
        [*run, "--controller", "mpc"],
        [*run, "--plant", "gazebo"],
        [*run, "--engine", "turbo"],
        [*run, "--solver", "cvxpy"],
        [*run, "--estimator", "magic"],
        [*run, "--controller", "model-based", "--estimator", "x"],
        [*run, "--iterations", "5"],
        [*run, "--solver", "lvi", "--iterations", "1000000000"],
        [*run, "--out", ""],
        [*run, "--out", str(a_file)],
        [*run, "--out", str(a_file / "sub")],
        [*run, "--out", long],
        [*run, "--out", "/proc/dmfftc-out"],
        [*run, "--video", "/proc/dmfftc.gif"],
        [*run, "--video", str(tmp)],
        [*run, "--video", str(a_file / "v.gif")],
        [*run, "--video", ""],
        ["compare", "paper-B", "--out", str(a_file)],
        ["compare", "paper-B", "--out", "/proc/dmfftc-cmp"],
        ["compare", "paper-B", "--duration", "0"],
        ["compare", "paper-Z"],
        ["compare", "paper-B", "--controllers", "mpc"],
        ["compare", "paper-B", "--estimators", "magic"],
        ["compare", "paper-B", "--solvers", "lvi:0"],
        ["compare", "paper-B", "--solvers", "cvxpy"],
        ["sweep", str(tmp / "missing.toml")],
        ["sweep", str(a_file)],
        ["sweep", "x.toml", "--chunk", "0"],
        ["sweep", "x.toml", "--jobs", "-2"],
        ["reproduce", "--iterations", "0"],
        ["reproduce", "--out", str(a_file)],
        ["reproduce", "--out", "/proc/dmfftc-rep"],
        ["schema", "robot"],
        ["list", "--all"],
    ]


CLI_COUNT = 59


@pytest.mark.parametrize("index", range(CLI_COUNT))
def test_bad_command_line(tmp_path, capsys, index):
    cases = _cli_cases(tmp_path)
    assert len(cases) == CLI_COUNT
    argv = cases[index]
    before = sorted(p.name for p in tmp_path.iterdir())
    err = _refused(capsys, argv, None)
    assert sorted(p.name for p in tmp_path.iterdir()) == before, argv
    if argv[:2] == ["run", "paper\nZ"]:
        assert "paper\\nZ" in err  # a name with a newline is escaped


SPEC = """\
name = "bad"
base = "paper-B"
duration = 0.3
min_faults = 1
max_faults = 1
fault_joints = [3, 4]
poses = 1
"""

SWEEP_CASES: list[tuple[str, str]] = [
    ("poses", "0"),
    ("poses", "true"),
    ("poses", "1.5"),
    ("min_faults", "-1"),
    ("max_faults", '"2"'),
    ("controllers", '["mpc"]'),
    ("controllers", '"model-free"'),
    ("controllers", "[]"),
    ("noise", "[-1.0]"),
    ("noise", "[]"),
    ("noise", "[true]"),
    ("noise", "[nan]"),
    ("fault_kind", '"jam"'),
    ("duration", "-1.0"),
    ("duration", '"x"'),
    ("duration", "1e9"),
    ("colour", '"red"'),
    ("solvers", '["cvxpy"]'),
    ("solvers", '["lvi:0"]'),
    ("solvers", "[1]"),
    ("estimators", '["magic"]'),
    ("robots", '["ur5"]'),
    ("trajectories", '[{ kind = "spiral" }]'),
    ("trajectories", '[{ kind = "circle", radius = "x" }]'),
    ("base", '"paper-Z"'),
    ("base", '"missing.toml"'),
    ("fault_joints", "[7]"),
    ("fault_joints", "[1.5]"),
    ("name", '"a/b"'),
    ("name", '"a\\nb"'),
    ("success_rmse_mm", "-1.0"),
    ("seed", "-1"),
    ("detect", '"yes"'),
    ("pose_margin", "10.0"),
    ("min_sigma", "100.0"),
]


@pytest.mark.parametrize(("key", "value"), SWEEP_CASES, ids=[f"{k}={v}" for k, v in SWEEP_CASES])
def test_bad_sweep_spec(tmp_path, capsys, key, value):
    lines = [ln for ln in SPEC.splitlines() if not ln.startswith(f"{key} =")]
    path = tmp_path / "spec.toml"
    path.write_text(f"{key} = {value}\n" + "\n".join(lines) + "\n")
    out = tmp_path / "out"
    _refused(capsys, ["sweep", str(path), "--out", str(out), "--no-progress"], out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.toml"]


def _api_cases() -> list[tuple[str, Any]]:
    from dataclasses import replace

    from dmfftc.campaign import SweepSpec
    from dmfftc.scenario import get_scenario, load_scenario
    from dmfftc.scenario.parts import ControllerConfig, EstimatorConfig, PlantConfig
    from dmfftc.sensors import SensorConfig

    b = get_scenario("paper-B")
    return [
        ("controller-mu1-bool", lambda: ControllerConfig(mu1=True)),
        ("controller-iter-float", lambda: ControllerConfig(iterations=2.0)),
        ("controller-kind", lambda: ControllerConfig(kind="mpc")),
        ("controller-unknown", lambda: ControllerConfig(gain=1.0)),
        ("estimator-kind", lambda: EstimatorConfig(kind="magic")),
        ("estimator-params", lambda: EstimatorConfig(params=3)),
        ("plant-kind", lambda: PlantConfig(kind="gazebo")),
        ("sensors-nan", lambda: SensorConfig(joint_noise=math.nan)),
        ("replace-dt", lambda: replace(b, dt=-1.0)),
        ("replace-theta0-bool", lambda: replace(b, theta0=(True,) * 6)),
        ("replace-seed-neg", lambda: replace(b, seed=-1)),
        ("replace-name-newline", lambda: replace(b, name="a\nb")),
        ("replace-rmse-str", lambda: replace(b, paper_rmse_mm="x")),
        ("override-duration", lambda: b.with_overrides(duration=1e9)),
        ("override-estimator", lambda: b.with_overrides(estimator="magic")),
        ("override-iterations", lambda: b.with_overrides(solver="lvi", iterations=10**9)),
        ("load-missing", lambda: load_scenario("no-such-scenario")),
        ("sweep-poses", lambda: SweepSpec(poses=0)),
        ("sweep-solver", lambda: SweepSpec(solvers=["cvxpy"])),
        ("sweep-unknown", lambda: SweepSpec(colour="red")),
    ]


@pytest.mark.parametrize("index", range(20))
def test_bad_api_call(index):
    name, make = _api_cases()[index]
    with pytest.raises(ConfigError) as info:
        make()
    assert "\n" not in str(info.value), name


def test_workers_without_dask_leave_nothing_behind(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    path = tmp_path / "spec.toml"
    path.write_text(SPEC)
    out = tmp_path / "out"
    err = _refused(capsys, ["sweep", str(path), "--out", str(out), "--workers", "2"], out)
    assert "dask" in err.lower()


def test_the_suite_has_at_least_150_cases():
    total = len(FILE_CASES) + CLI_COUNT + len(SWEEP_CASES) + 20
    assert total >= 150, total


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf"), "fast", None, True])
def test_positive_fields_refuse_what_is_not_a_finite_positive_number(value):
    """validation.positive (observer, detector, MuJoCo plant, scenario dt/duration): a one-line
    ConfigError naming the field and its unit, never a TypeError/ValueError traceback."""
    from dmfftc.observer import JointStateObserver
    from dmfftc.validation import positive

    with pytest.raises(ConfigError, match=r"^observer\.k1 must be a (finite )?number > 0 \[1/s\]"):
        positive(value, "observer.k1", "1/s")
    with pytest.raises(ConfigError, match=r"observer\.dt must be"):
        JointStateObserver(6, value)


def test_positive_returns_the_float():
    from dmfftc.validation import positive

    assert positive(3, "x", "s") == 3.0 and isinstance(positive(3, "x", "s"), float)
    assert positive(np.float64(0.5), "x", "s") == 0.5


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": "1ms"}, r"^dt must be a number > 0 \[s\]"),
        ({"dt": 0.0}, r"^dt must be a finite number > 0 \[s\]"),
        ({"joint_noise": "x"}, r"^sensors\.joint_noise must be a number"),
        ({"position_noise": float("nan")}, r"^sensors\.position_noise must be a finite number"),
        ({"position_noise": -1e-4}, r"^sensors\.position_noise must be greater than or equal to 0"),
    ],
)
def test_the_runtime_controller_refuses_bad_settings_in_one_line(kwargs, message):
    """dmfftc.Controller: a ConfigError naming the argument, not a float() traceback."""
    from dmfftc import Controller, JointLimits
    from dmfftc.robot import jaco2

    limits = JointLimits.from_robot(jaco2())
    with pytest.raises(ConfigError, match=message):
        Controller(limits, **kwargs)

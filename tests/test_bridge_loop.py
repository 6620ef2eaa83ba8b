"""The ROS 2 bridge end to end: controller and simulated robot as separate processes.

Every process runs Cyclone DDS on loopback only (``CYCLONEDDS_URI`` = the package's
loopback.xml) in a DDS domain of its own per test. Time bounds are generous: a test
waits for events, never asserts on a latency.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from dmfftc.bridge import messages as msg
from dmfftc.bridge.config import load_node_config
from dmfftc.bridge.wire import LOOPBACK_XML
from dmfftc.cli import main
from dmfftc.errors import ConfigError

SCENARIO = """
name = "bridge-paper-B-like"
dt = 0.004            # 250 Hz
duration = 20.0
theta0 = [1.596, 2.341, 3.045, -2.498, -1.131, 0.77]
detect = {detect}
[robot]
preset = "jaco2"
[trajectory]
kind = "paper67"
[observer]           # order-2 observer gains stable at dt = 4 ms
k1 = 50.0
k2 = 25.0
[[faults]]
kind = "lock"
joints = [3]
start = {lock_at}
"""

DOMAIN = [40 + os.getpid() % 50]


@pytest.fixture()
def env(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, str]]:
    """Loopback-only DDS in a fresh domain, for this process and its children."""
    DOMAIN[0] += 1
    e = dict(os.environ)
    e.setdefault("CYCLONEDDS_URI", LOOPBACK_XML.resolve().as_uri())
    e["ROS_DOMAIN_ID"] = str(DOMAIN[0] % 200 + 10)
    e["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    for key in ("CYCLONEDDS_URI", "ROS_DOMAIN_ID"):
        monkeypatch.setenv(key, e[key])
    yield e


def _write(tmp: Path, detect: bool, lock_at: float, **node: object) -> Path:
    (tmp / "scen.toml").write_text(SCENARIO.format(detect=str(detect).lower(), lock_at=lock_at))
    lines = ['scenario = "scen.toml"'] + [f"{k} = {json.dumps(v)}" for k, v in node.items()]
    (tmp / "node.toml").write_text("\n".join(lines) + "\n")
    return tmp / "node.toml"


def _start(args: list[str], env: dict[str, str], cwd: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "dmfftc", *args],
        env=env,
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_ready(proc: subprocess.Popen[str]) -> None:
    """Until the node prints its start line on stderr (after its warm-up)."""
    assert proc.stderr is not None
    line = proc.stderr.readline()
    assert line.startswith("dmfftc ros2"), line + proc.stderr.read()


def _stop(*procs: subprocess.Popen[str]) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _summary(proc: subprocess.Popen[str], timeout: float = 180.0) -> dict:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


# ---------------------------------------------------------------- config (no DDS traffic)


def test_node_config_defaults_and_one_line_errors(tmp_path: Path) -> None:
    cfg = load_node_config(_write(tmp_path, False, 0.0, rate=500))
    assert cfg.scenario.dt == pytest.approx(0.002)
    assert cfg.joints == tuple(f"joint{i}" for i in range(1, 7))
    assert cfg.commands_topic == "/dmfftc_controller/commands"
    assert cfg.topics.joint_states == "/joint_states"
    for bad, match in (
        ({"rate": -1}, "rate must be a number > 0"),
        ({"joints": ["a", "b"]}, "joints must be 6 distinct"),
        ({"speed": 1}, r"unknown key\(s\) \['speed'\]"),
        ({"measurement_timeout": 0}, "measurement_timeout"),
    ):
        with pytest.raises(ConfigError, match=match):
            load_node_config(_write(tmp_path, False, 0.0, **bad))
    (tmp_path / "t.toml").write_text('scenario = "scen.toml"\n[topics]\nend_effector_type = "x"\n')
    with pytest.raises(ConfigError, match="end_effector_type"):
        load_node_config(tmp_path / "t.toml")


def test_cli_bad_config_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "bad.toml").write_text('scenario = "nope-scenario"\n')
    assert main(["ros2", str(tmp_path / "bad.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dmfftc: error: ros2 config: scenario")
    assert main(["ros2", str(tmp_path / "missing.toml")]) == 2
    assert main(["ros2-sim", "nope-scenario"]) == 2


# ---------------------------------------------------------------- two processes


def test_paper_b_like_run_at_250_hz_tracks_and_finds_an_injected_lock(
    tmp_path: Path, env: dict[str, str]
) -> None:
    """Joint 3 locks 2.5 s into the simulation, unknown to the controller (detect = true).

    Bound: RMSE < 1 mm and max error < 5 mm over the tracking run (measured here:
    RMSE ≈ 0.003 mm, max ≈ 0.09 mm); joint 3 is found locked and no other joint is.
    The robot runs in lockstep (simulated time waits for each command), so the bound
    does not depend on how loaded the machine is.
    """
    # command_deadline = 0: a lockstep robot applies every command in its gap (none is late)
    node = _write(tmp_path, True, 2.5, duration=4.0, measurement_timeout=1.0, command_deadline=0)
    ctrl = _start(["ros2", str(node), "--json", "--record", "run.mcap"], env, tmp_path)
    _wait_ready(ctrl)
    sim = _start(["ros2-sim", "scen.toml", "--lockstep", "--json"], env, tmp_path)
    try:
        summary = _summary(ctrl)
    finally:
        _stop(sim)
    assert summary["state"] == "tracking" and not summary["stale"], json.dumps(summary)
    assert summary["rmse_mm"] < 1.0 and summary["max_error_mm"] < 5.0, json.dumps(summary)
    locks = [e for e in summary["events"] if "kind='locked'" in e]
    assert locks and all("joint=3," in e for e in locks)
    # the recording: every command finite, within the speed limits, 0 on joint 3 once found
    from mcap_ros2.reader import read_ros2_messages

    from dmfftc.robot import jaco2

    vmax = np.array(jaco2().velocity_limit)
    cmds = np.array(
        [
            m.ros_msg.data
            for m in read_ros2_messages(str(tmp_path / "run.mcap"))
            if m.channel.topic == "/dmfftc_controller/commands"
        ]
    )
    assert len(cmds) > 900 and np.all(np.isfinite(cmds))
    assert np.all(np.abs(cmds) <= vmax + 1e-12)
    assert np.all(cmds[-100:, 2] == 0.0)


def _collect(reader: object, seconds: float) -> list[tuple[float, object]]:
    out: list[tuple[float, object]] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for s in reader.take(N=64):  # type: ignore[attr-defined]
            if hasattr(s, "header"):
                out.append((time.monotonic(), s))
        time.sleep(0.002)
    return out


def _wait_tracking(status_reader: object, timeout: float = 120.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for s in status_reader.take(N=64):  # type: ignore[attr-defined]
            values = {kv.key: kv.value for st in getattr(s, "status", []) for kv in st.values}
            if values.get("state") == "tracking":
                return
        time.sleep(0.01)
    raise AssertionError("the controller never reached tracking")


def test_killing_the_controller_makes_the_robot_hold(tmp_path: Path, env: dict[str, str]) -> None:
    """No command for the 0.1 s timeout: the robot's joint speeds are 0 and it stays put.

    Checked on every JointState received from 0.6 s after the kill on (0.1 s timeout
    plus slack for a loaded machine). Lockstep, so that the robot tracked before the kill
    whatever the load (the hold rule is the same in both modes).
    """
    from dmfftc.bridge.wire import Endpoints

    node = _write(tmp_path, False, 1e9)
    ctrl = _start(["ros2", str(node)], env, tmp_path)
    _wait_ready(ctrl)
    sim = _start(["ros2-sim", "scen.toml", "--lockstep", "--command-timeout", "0.1"], env, tmp_path)
    try:
        ep = Endpoints()
        js = ep.reader("/joint_states", msg.JointState, depth=1)
        _wait_tracking(ep.reader("/diagnostics", msg.DiagnosticArray, reliable=True, depth=10))
        before = _collect(js, 0.5)
        ctrl.kill()  # SIGKILL: no goodbye command
        killed = time.monotonic()
        after = _collect(js, 1.2)
    finally:
        _stop(ctrl, sim)
    assert any(np.any(np.asarray(s.velocity) != 0) for _, s in before)  # it was moving
    late = [s for t, s in after if t > killed + 0.6]
    assert len(late) >= 20
    assert all(np.all(np.asarray(s.velocity) == 0.0) for s in late)
    positions = np.array([s.position for s in late])
    np.testing.assert_array_equal(positions, positions[:1].repeat(len(late), axis=0))


def test_stopped_measurements_make_the_controller_command_zero_and_say_so(
    tmp_path: Path, env: dict[str, str]
) -> None:
    """The robot stops publishing: commands become 0 and the status turns STALE."""
    import threading

    from dmfftc.bridge.sim import SimNode
    from dmfftc.bridge.wire import Endpoints
    from dmfftc.scenario import load_scenario

    node = _write(tmp_path, False, 1e9, measurement_timeout=0.05)
    ctrl = _start(["ros2", str(node), "--json"], env, tmp_path)
    _wait_ready(ctrl)
    robot = SimNode(load_scenario(str(tmp_path / "scen.toml")), lockstep=True)
    ep = Endpoints()
    status = ep.reader("/diagnostics", msg.DiagnosticArray, reliable=True, depth=50)
    commands = ep.reader("/dmfftc_controller/commands", msg.Float64MultiArray, reliable=True)
    stop = threading.Event()
    thread = threading.Thread(target=robot.run, kwargs={"stop": stop.is_set}, daemon=True)
    thread.start()
    try:
        _wait_tracking(status)
        time.sleep(0.3)
        stop.set()
        thread.join(timeout=30)
        commands.take(N=1000)  # drop what was sent while tracking
        seen_stale, zero = None, []
        end = time.monotonic() + 20
        while time.monotonic() < end and (seen_stale is None or len(zero) < 3):
            for s in status.take(N=64):
                for st in getattr(s, "status", []):
                    if st.level == msg.DIAGNOSTIC_LEVELS["stale"]:
                        seen_stale = st
            zero += [s.data for s in commands.take(N=64) if hasattr(s, "data")]
            time.sleep(0.01)
    finally:
        _stop(ctrl)
    out, err = ctrl.communicate()
    assert seen_stale is not None, (out, err)
    assert "no JointState for 0.05 s" in seen_stale.message, seen_stale.message
    assert len(zero) >= 3 and all(np.all(np.asarray(z) == 0.0) for z in zero), zero[:5]
    assert ctrl.returncode == 1 and json.loads(out.strip().splitlines()[-1])["stale"] is True, out


def test_the_demo_configs_load() -> None:
    root = Path(__file__).resolve().parent.parent / "examples" / "ros2"
    cfg = load_node_config(root / "node.toml")
    assert cfg.scenario.dt == pytest.approx(0.004) and cfg.scenario.detect
    assert cfg.measurement_timeout == 0.2 and cfg.duration == 10.0
    assert [f.joints for f in cfg.scenario.faults] == [(3,)]


def test_node_takes_joints_and_limits_from_a_urdf(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    from dmfftc.bridge.control import make_controller
    from test_arm import URDF

    (tmp_path / "arm.urdf").write_text(URDF)
    _write(tmp_path, False, 1e9)
    (tmp_path / "node.toml").write_text(
        'scenario = "scen.toml"\njoints = ["j2", "yaw", "j3", "j4"]\n'
        '[model]\nfile = "arm.urdf"\nend_effector = "tool"\nvelocity_limit = 0.5\n'
    )
    with pytest.warns(UserWarning, match="below the model's own speed limit"):
        cfg = load_node_config(tmp_path / "node.toml")
    assert cfg.joints == ("j2", "yaw", "j3", "j4")
    np.testing.assert_array_equal(cfg.limits.velocity, [0.9, 1.2, 0.5, 2.0])  # reordered
    np.testing.assert_array_equal(cfg.limits.lower, [-1.5, -2.5, -np.inf, -2.0])
    ctrl = make_controller(cfg.scenario, cfg.limits)
    assert ctrl.n == 4 and ctrl.limits.names == cfg.joints
    # the scenario's health policy and safety settings hold with the URDF's limits too
    import dataclasses

    from dmfftc import HealthConfig, SafetyConfig

    sc = dataclasses.replace(
        cfg.scenario, health=HealthConfig(on_loss="stop"), safety=SafetyConfig(stale_after=0.5)
    )
    held = make_controller(sc, cfg.limits)
    assert held.health_config.on_loss == "stop" and held.safety.stale_after == 0.5
    (tmp_path / "node.toml").write_text(
        'scenario = "scen.toml"\n[model]\nfile = "arm.urdf"\nend_effector = "tool"\n'
    )
    with pytest.raises(ConfigError, match="no speed limit"):
        load_node_config(tmp_path / "node.toml")

"""Late commands must not fool the observer (the wall-clock robot keeps its old command).

A robot on the wall clock applies a command that misses its deadline one gap late: over
that gap the joints move as the *previous* command says. An observer that judges the gap
against the command sent raises false lock alarms. The runtime's
``Controller.command_uncertain()`` (called by the node when a command left late, or when
the measured stamps say the robot stepped several gaps) makes the observer take no
evidence from such a gap. Shown three ways: the runtime alone with a deterministic late
robot (with and without the call, and with a real lock); the node's decisions from the
stamps and its clock; the node over loopback DDS with a deliberately delayed
command path against the wall-clock simulated robot.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dmfftc.plant.base import Measurement
from dmfftc.plant.kinematic import KinematicPlant
from dmfftc.runtime.target import Target
from dmfftc.scenario import load_scenario
from dmfftc.simulation import build_runtime


def _late_robot(late_fraction: float, call: bool, lock_at: float | None, seconds: float) -> Any:
    """paper-B's runtime (detection on, 1 kHz) on a kinematic Jaco2 that, in a random
    ``late_fraction`` of the tracking gaps, applies the previous command instead of the
    one just sent; ``call``: the runtime is told of each such gap."""
    sc = load_scenario("paper-B").with_overrides(detect=True)
    plant = KinematicPlant(sc.robot, sc.integrator, task=sc.task)
    meas = plant.reset(np.array(sc.theta0))
    ctrl = build_runtime(sc, 3)
    ctrl.start(meas)
    rng = np.random.default_rng(0)
    previous = np.zeros(sc.robot.n)
    t_track = None
    path: Any = None
    for k in range(200_000):
        t = k * sc.dt
        if ctrl.state == "tracking" and t_track is None:
            t_track = t
            path = sc.trajectory.anchored(meas.position)
        if t_track is not None and t - t_track > seconds:
            break
        target = Target(*path.evaluate(t - t_track)) if t_track is not None else None
        cmd = ctrl.step(Measurement(meas.theta, meas.position, t, t), target)
        late = t_track is not None and rng.random() < late_fraction
        if late and call:
            ctrl.command_uncertain()
        if lock_at is not None and t_track is not None and t - t_track >= lock_at:
            plant.set_faults(np.arange(sc.robot.n) == 2, np.full(sc.robot.n, np.inf))
        applied = previous if late else cmd
        meas = plant.step(applied, sc.dt)
        previous = applied
    return ctrl


def test_late_commands_raise_false_alarms_unless_the_runtime_is_told() -> None:
    """Half of the gaps late, no fault: told, no event at all over 6 s of tracking;
    not told (the control experiment), false lock alarms (measured: from 5.2 s on)."""
    told = _late_robot(0.5, call=True, lock_at=None, seconds=6.0)
    assert told.events == () and told.state == "tracking"
    assert str(told.health.status) == "ok"
    untold = _late_robot(0.5, call=False, lock_at=None, seconds=6.0)
    assert any(e.kind == "locked" for e in untold.events)


def test_a_real_lock_is_still_found_among_late_commands() -> None:
    """Joint 3 locks 2 s into tracking, a quarter of the gaps late (told): the lock is
    found within 0.1 s (measured 3 ms, as without late gaps) and nothing else is."""
    ctrl = _late_robot(0.25, call=True, lock_at=2.0, seconds=3.0)
    assert [(e.joint, e.kind) for e in ctrl.events] == [(3, "locked")]
    assert ctrl.events[0].detected_s < 2.0 + 0.1 + 0.1  # tracking starts ≤ 0.1 s in


def test_motion_of_an_uncertain_gap_is_judged_as_measured() -> None:
    """The call changes only what the observer is given: the command is the same."""
    sc = load_scenario("paper-B").with_overrides(detect=True)
    a, b = build_runtime(sc, 3), build_runtime(sc, 3)
    plant = KinematicPlant(sc.robot, sc.integrator, task=sc.task)
    meas = plant.reset(np.array(sc.theta0))
    J0 = np.eye(3, sc.robot.n)
    for c in (a, b):
        c.start(meas, J0=J0)
    theta = meas.theta.copy()
    for k in range(5):
        m = Measurement(theta + 1e-4 * k, meas.position, k * sc.dt, k * sc.dt)
        if k == 3:
            b.command_uncertain()
        ca = a.step(m, Target(meas.position))
        cb = b.step(m, Target(meas.position))
        np.testing.assert_array_equal(ca, cb)  # the command does not depend on the call
    assert a.detector.observer.steps == b.detector.observer.steps  # both judged every gap
    assert not np.array_equal(a.detector.observer.theta_hat, b.detector.observer.theta_hat)


# ---------------------------------------------------------------- the node's decisions
@pytest.fixture()
def dds_env(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    pytest.importorskip("cyclonedds")
    from dmfftc.bridge.wire import LOOPBACK_XML

    env = dict(os.environ)
    env["CYCLONEDDS_URI"] = LOOPBACK_XML.resolve().as_uri()
    env["ROS_DOMAIN_ID"] = str(200 + os.getpid() % 20)
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    for key in ("CYCLONEDDS_URI", "ROS_DOMAIN_ID"):
        monkeypatch.setenv(key, env[key])
    return env


class _Recorder:
    """A stand-in controller that counts the calls (the node's decisions only)."""

    state = "tracking"

    def __init__(self) -> None:
        self.calls = 0

    def command_uncertain(self) -> None:
        self.calls += 1


def _node(deadline: float | None) -> Any:
    from dmfftc.bridge.config import NodeConfig
    from dmfftc.bridge.node import ControllerNode

    sc = load_scenario("paper-B")  # dt = 1 ms: default deadline 0.5 ms
    cfg = NodeConfig(
        scenario=sc, joints=tuple(f"joint{i + 1}" for i in range(6)), command_deadline=deadline
    )
    return ControllerNode(cfg, controller=_Recorder())


def _stamp(delay_s: float) -> int:
    """A JointState stamp [ns] ``delay_s`` before now."""
    return time.time_ns() - round(delay_s * 1e9)


@pytest.mark.parametrize("offset", [0.0, 1000.0, -3.0])
def test_node_flags_a_command_later_than_the_deadline(dds_env: Any, offset: float) -> None:
    """Delays count from the smallest recent one: a clock offset cancels, and a robot
    whose clock jumps is judged afresh within 256 samples."""
    node = _node(None)
    for delay in (0.0001, 0.0002, 0.0001):
        node._judge_delay(_stamp(offset + delay))
    assert node.ctrl.calls == 0
    node._judge_delay(_stamp(offset + 0.0001 + 0.005))  # 5 ms late ≫ 0.5 ms
    assert node.ctrl.calls == 1 and node.stats.uncertain_gaps == 1
    for _ in range(256):  # the robot's clock jumps 2 s ahead: flagged, then judged afresh
        node._judge_delay(_stamp(offset - 2.0 + 0.0001))
    calls = node.ctrl.calls
    node._judge_delay(_stamp(offset - 2.0 + 0.0002))
    assert node.ctrl.calls == calls
    off = _node(0.0)  # command_deadline = 0: off
    for delay in (0.0001, 1.0):
        off._judge_delay(_stamp(offset + delay))
    assert off.ctrl.calls == 0


def test_node_flags_stamps_more_than_one_and_a_half_gaps_apart(dds_env: Any) -> None:
    node = _node(None)
    dt = node.config.scenario.dt
    for t in (10.0, 10.0 + dt, 10.0 + 2.4 * dt):  # jitter below 1.5 gaps: fine
        node._judge_gap(Measurement(np.zeros(6), np.zeros(3), t, t))
    assert node.ctrl.calls == 0
    node._judge_gap(Measurement(np.zeros(6), np.zeros(3), 10.0 + 4.0 * dt, 0.0))  # a sample lost
    assert node.ctrl.calls == 1


def test_command_deadline_key(tmp_path: Path) -> None:
    from dmfftc.bridge.config import load_node_config
    from dmfftc.errors import ConfigError

    (tmp_path / "a.toml").write_text('scenario = "paper-B"\ncommand_deadline = 0.002\n')
    assert load_node_config(tmp_path / "a.toml").command_deadline == 0.002
    (tmp_path / "b.toml").write_text('scenario = "paper-B"\n')
    assert load_node_config(tmp_path / "b.toml").command_deadline is None
    (tmp_path / "c.toml").write_text('scenario = "paper-B"\ncommand_deadline = -1\n')
    with pytest.raises(ConfigError, match="command_deadline must be a number >= 0"):
        load_node_config(tmp_path / "c.toml")
    (tmp_path / "d.toml").write_text('scenario = "paper-B"\nrealtime_priority = 120\n')
    with pytest.raises(ConfigError, match="realtime_priority must be an integer 0"):
        load_node_config(tmp_path / "d.toml")


# ---------------------------------------------------------------- over DDS, end to end
def test_node_with_a_delayed_command_path_raises_no_false_alarm(
    tmp_path: Path, dds_env: dict[str, str]
) -> None:
    """Every 4th command during tracking leaves 0.9 of a gap late (the wall-clock robot
    applies it one gap late); no fault is injected. The node flags at least those gaps
    and the observer raises no alarm; tracking goes on (RMSE < 1 mm).

    At 100 Hz (10 ms gaps, the robot's deadline 8 ms) the loaded machine's own delays
    rarely make a command late unseen (measured: 0 of 83 late gaps unflagged; at 250 Hz
    under load 10, 19 of 245 were: the return hop is the robot's to see, not the node's).
    """
    import subprocess

    from dmfftc.bridge.config import load_node_config
    from dmfftc.bridge.node import ControllerNode
    from test_bridge_loop import SCENARIO

    (tmp_path / "scen.toml").write_text(SCENARIO.format(detect="true", lock_at=1e9))
    (tmp_path / "node.toml").write_text(
        'scenario = "scen.toml"\nrate = 100\nduration = 3.0\nmeasurement_timeout = 1.0\n'
        "command_deadline = 0.0025\n"  # a quarter of the 10 ms gap
    )
    node = ControllerNode(load_node_config(tmp_path / "node.toml"))
    dt = node.config.scenario.dt
    # babbling offline (the same kinematic Jaco2 at theta0): a loaded machine's late
    # probes would give a wrong J0, a limit of babbling over a link, not what this tests
    from dmfftc.estimator.babbling import motor_babbling

    sc = node.config.scenario
    plant = KinematicPlant(sc.robot, sc.integrator, task=sc.task)
    J0, _ = motor_babbling(plant, plant.reset(np.array(sc.theta0)), dt)
    start = node.ctrl.start
    node.ctrl.start = lambda meas: start(meas, J0=J0)  # type: ignore[method-assign]
    sent = node._publish_command
    delayed = [0]

    def late_publish(cmd: np.ndarray, stamp: float, answers: str = "") -> None:
        # from the 8th step on: the node judges a delay against the smallest it has seen,
        # so a command delayed before it saw an ordinary one cannot be told late
        if (
            node.ctrl.state == "tracking"
            and node.stats.steps >= 8
            and node.stats.steps % 4 == 0
            and answers
        ):
            time.sleep(0.9 * dt)  # the deliberately delayed command path
            delayed[0] += 1
        sent(cmd, stamp, answers)

    node._publish_command = late_publish  # type: ignore[method-assign]
    sim = subprocess.Popen(
        [sys.executable, "-m", "dmfftc", "ros2-sim", "scen.toml", "--rate", "100", "--json"],
        env=dds_env,
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        end = time.monotonic() + 180
        stats = node.run(stop=lambda: time.monotonic() > end)
    finally:
        sim.terminate()
        out, _ = sim.communicate(timeout=30)
    assert node.ctrl.state == "tracking", (node.ctrl.health, node.ctrl.events)
    assert delayed[0] > 50 and stats.uncertain_gaps >= delayed[0]
    assert node.ctrl.events == (), node.ctrl.events
    errors = np.array(stats.errors[len(stats.errors) // 10 :])
    assert np.sqrt(np.mean(errors**2)) < 1e-3
    assert json.loads(out.strip().splitlines()[-1])["late"] >= delayed[0] // 2


def test_node_reads_big_endian_payloads_through_the_idl_classes(dds_env: Any) -> None:
    """Another encapsulation (big-endian CDR from rosbags) takes the IDL fallback and gives
    the same joints by name and the same point; a missing joint is refused."""
    rosbags_typesys = pytest.importorskip("rosbags.typesys")
    from dmfftc.bridge import messages as m

    store = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_HUMBLE)
    t = store.types
    stamp = t["builtin_interfaces/msg/Time"](sec=5, nanosec=7)
    head = t["std_msgs/msg/Header"](stamp=stamp, frame_id="base_link")
    names = [f"joint{i}" for i in (6, 5, 4, 3, 2, 1)]
    theta = np.arange(6.0) / 7.0
    js = t["sensor_msgs/msg/JointState"](
        header=head, name=names, position=theta, velocity=np.array([]), effort=np.array([])
    )
    be = bytes(store.serialize_cdr(js, "sensor_msgs/msg/JointState", little_endian=False))
    le = bytes(store.serialize_cdr(js, "sensor_msgs/msg/JointState"))
    node = _node(None)
    sec, nanosec, got = node._joint_state(be)
    assert be[:4] != le[:4] and (sec, nanosec) == (5, 7)
    np.testing.assert_array_equal(got, theta[::-1])  # joint1 … joint6 by name
    np.testing.assert_array_equal(node._joint_state(le)[2], theta[::-1])
    js.name = ["x", *names[1:]]
    bad = bytes(store.serialize_cdr(js, "sensor_msgs/msg/JointState", little_endian=False))
    assert node._joint_state(bad)[2] is None
    point = t["geometry_msgs/msg/Point"](x=0.1, y=-0.2, z=0.3)
    ps = t["geometry_msgs/msg/PointStamped"](header=head, point=point)
    be_point = bytes(store.serialize_cdr(ps, "geometry_msgs/msg/PointStamped", little_endian=False))
    assert node._point(be_point, m.PointStamped)[2].tolist() == [0.1, -0.2, 0.3]

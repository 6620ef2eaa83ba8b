"""MCAP recordings: decoded with mcap-ros2-support, equal to the run's series."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap_ros2")
pytest.importorskip("cyclonedds")

from mcap_ros2.reader import read_ros2_messages

from dmfftc.cli import main
from dmfftc.recording import record_result
from dmfftc.scenario import load_scenario
from dmfftc.simulation import simulate


def _by_topic(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    for m in read_ros2_messages(str(path)):
        out.setdefault(m.channel.topic, []).append(m)
    return out


def test_run_record_decodes_to_the_runs_series(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    config = load_scenario("paper-B").with_overrides(duration=0.3, position_noise=1e-4, seed=4)
    result = simulate(config)
    record_result(result, path)
    topics = _by_topic(path)
    assert set(topics) == {
        "/joint_states",
        "/end_effector",
        "/dmfftc/desired",
        "/dmfftc_controller/commands",
        "/diagnostics",
    }
    js = topics["/joint_states"]
    assert js[0].schema.name == "sensor_msgs/msg/JointState"
    assert js[0].channel.message_encoding == "cdr"
    assert list(js[0].ros_msg.name) == [f"joint{i}" for i in range(1, 7)]
    # float64 goes through CDR exactly: compare to 0
    np.testing.assert_array_equal([m.ros_msg.position for m in js], result.theta_measured)
    np.testing.assert_array_equal([m.log_time_ns for m in js], np.round(result.t * 1e9))
    ee = [
        [m.ros_msg.point.x, m.ros_msg.point.y, m.ros_msg.point.z] for m in topics["/end_effector"]
    ]
    np.testing.assert_array_equal(ee, result.r_measured)
    rd = [
        [m.ros_msg.point.x, m.ros_msg.point.y, m.ros_msg.point.z] for m in topics["/dmfftc/desired"]
    ]
    np.testing.assert_array_equal(rd, result.r_d)
    cmds = [m.ros_msg.data for m in topics["/dmfftc_controller/commands"]]
    np.testing.assert_array_equal(cmds, result.command)
    status = topics["/diagnostics"]
    assert len(status) == 4  # every 0.1 s of 0.3 s
    values = {kv.key: kv.value for kv in status[-1].ros_msg.status[0].values}
    k = int(np.argmin(np.abs(result.t - status[-1].log_time_ns * 1e-9)))
    err = np.linalg.norm(result.r_e[k] - result.r_d[k])
    assert float(values["tracking_error_mm"]) == pytest.approx(1e3 * err, rel=1e-12)
    assert values["locked_joints"] == "3"  # paper-B locks joint 3


def test_cli_run_record_and_bad_record_path(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "cli.mcap"
    assert main(["run", "paper-B", "--duration", "0.05", "--record", str(path)]) == 0
    assert len(_by_topic(path)["/joint_states"]) == 51
    capsys.readouterr()
    bad = tmp_path / "x.bag"
    assert main(["run", "paper-B", "--duration", "0.05", "--record", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ".mcap" in err[0] and not bad.exists()
    assert main(["run", "paper-B", "--record", str(tmp_path / "no" / "x.mcap")]) == 2

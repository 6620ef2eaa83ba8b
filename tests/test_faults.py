"""Fault schedules: windows, 1-based joints, validation."""

import math

import numpy as np
import pytest

from dmfftc.errors import ConfigError
from dmfftc.faults import Fault, FaultSchedule, fault_from_config


def test_condition_and_timeline_agree():
    s = FaultSchedule(
        (Fault("lock", (3,), 10.0, 20.0), Fault("degrade", (2,), 5.0, 15.0, speed_limit=0.1)), 6
    )
    times = np.arange(0, 30, 0.5)
    locked, limit, gain = s.timeline(times)
    for k, t in enumerate(times):
        lk, lm, g = s.condition(t)
        assert np.array_equal(lk, locked[k])
        assert np.array_equal(lm, limit[k])
        assert np.array_equal(g, gain[k])
    # joint 3 (index 2) locked exactly on [10, 20)
    assert not locked[times == 9.5, 2].any() and locked[times == 10.0, 2].all()
    assert locked[times == 19.5, 2].all() and not locked[times == 20.0, 2].any()
    assert limit[times == 5.0, 1][0] == 0.1 and math.isinf(limit[times == 15.0, 1][0])
    assert s.change_times() == [0.0, 5.0, 10.0, 15.0, 20.0]


def test_joint_outside_range_is_rejected_with_1_based_numbers():
    with pytest.raises(ConfigError, match=r"joint 7 is outside 1\.\.6"):
        FaultSchedule((Fault("lock", (7,)),), 6)
    with pytest.raises(ConfigError, match=r"joint 0 is outside 1\.\.6"):
        FaultSchedule((Fault("lock", (0,)),), 6)


def test_too_many_locked_joints_for_the_task():
    s = FaultSchedule((Fault("lock", (1, 2, 3, 4), 5.0),), 6)
    with pytest.raises(ConfigError, match="leaving 2 free joint"):
        s.check_task(3, 20.0)
    s.check_task(3, 4.0)  # the lock starts after the end: fine


@pytest.mark.parametrize(
    ("params", "msg"),
    [
        ({"kind": "jam", "joints": [3]}, "faults.kind"),
        ({"kind": "lock", "joints": [3], "start": 5.0, "end": 2.0}, "faults.end"),
        ({"kind": "lock", "joints": [3], "start": -1.0}, "faults.start"),
        ({"kind": "degrade", "joints": [3], "speed_limit": -0.1}, "faults.speed_limit"),
        ({"kind": "degrade", "joints": [3], "effectiveness": 1.5}, "faults.effectiveness"),
        ({"kind": "lock", "joints": [3], "colour": "red"}, "unknown key 'colour'"),
        ({"kind": "lock", "joints": [3], "start": math.nan}, "faults.start"),
        ({"kind": "lock", "joints": []}, "faults.joints"),
    ],
)
def test_bad_fault_tables(params, msg):
    with pytest.raises(ConfigError, match=msg):
        fault_from_config(params)


def test_timeline_changes_marks_exactly_the_switches():
    s = FaultSchedule(
        (Fault("lock", (3,), 1.0, 2.0), Fault("degrade", (2,), 1.5, speed_limit=0.1)), 6
    )
    times = np.arange(0, 3.0001, 0.25)
    *_, changes = s.timeline_changes(times)
    np.testing.assert_array_equal(times[changes], [0.0, 1.0, 1.5, 2.0])

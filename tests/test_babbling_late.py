"""Motor babbling when some commands reach the robot one gap late (a bridge's late commands).

A late command leaves the robot running its previous command for that gap (what a
ros2_control velocity controller does when no fresh command arrived): a probe or return
move is then off by one gap, the arm is not back at the pose the next probes are measured
from, and their columns of ``J0`` are wrong. Told (``Controller.command_uncertain``), the
runtime measures those probes again from a fresh start pose.
"""

from __future__ import annotations

import numpy as np

from dmfftc import Controller, JointLimits, Measurement
from dmfftc.robot import jaco2

ROBOT = jaco2()
THETA0 = np.array([1.675, 2.843, -3.216, 4.187, -1.71, -2.65])
DT = 1e-3
LATE = {2, 4, 10}  # gaps whose command arrives late: the robot keeps the previous one


def _babble(tell: bool) -> tuple[np.ndarray, Controller]:
    n = ROBOT.n
    vel = np.where(np.isfinite(ROBOT.velocity_limit), ROBOT.velocity_limit, 1.0)
    ctrl = Controller(JointLimits(n, THETA0 - 3.0, THETA0 + 3.0, vel), DT)
    theta = THETA0.copy()
    t = 0.0
    meas = Measurement(theta.copy(), ROBOT.position(theta), t=t, position_t=t)
    ctrl.start(meas)
    applied = np.zeros(n)
    k = 0
    while ctrl.state == "babbling" and k < 500:
        cmd = ctrl.step(meas)
        if k in LATE:
            if tell:
                ctrl.command_uncertain()
        else:
            applied = cmd
        theta = theta + applied * DT
        t += DT
        meas = Measurement(theta.copy(), ROBOT.position(theta), t=t, position_t=t)
        k += 1
    assert ctrl.state == "tracking", "babbling did not end"
    return ctrl.J0, ctrl


def test_late_probes_spoil_j0_unless_the_runtime_is_told_then_it_probes_again():
    J_true = ROBOT.jacobian(THETA0)
    scale = np.linalg.norm(J_true)
    J_untold, _ = _babble(tell=False)
    J_told, ctrl = _babble(tell=True)
    # untold: a late return move leaves the arm off its start pose, later columns are off
    assert np.linalg.norm(J_untold - J_true) / scale > 0.05
    # told: every column within the forward difference's own error (probe 1e-3 rad)
    err = np.linalg.norm(J_told - J_true, axis=0) / scale
    assert err.max() < 5e-3, err
    assert any("measured again after late commands" in w for w in ctrl.health.warnings)


def test_on_time_commands_give_the_forward_difference_of_the_paper():
    """No late gap: J0 is the paper's forward difference (Sec. IV-B) at the start pose."""
    global LATE
    saved, LATE = LATE, set()
    try:
        J0, ctrl = _babble(tell=True)
    finally:
        LATE = saved
    J_true = ROBOT.jacobian(THETA0)
    err = np.linalg.norm(J0 - J_true, axis=0) / np.linalg.norm(J_true)
    assert err.max() < 5e-3, err
    assert not any("measured again" in w for w in ctrl.health.warnings)


def test_a_nonfinite_sample_without_a_target_holds_still_while_tracking():
    """No target and a NaN sample: a zero command, not an internal assertion."""
    n = ROBOT.n
    vel = np.where(np.isfinite(ROBOT.velocity_limit), ROBOT.velocity_limit, 1.0)
    ctrl = Controller(JointLimits(n, THETA0 - 3.0, THETA0 + 3.0, vel), DT)
    r0 = ROBOT.position(THETA0)
    ctrl.start(Measurement(THETA0.copy(), r0, t=0.0), J0=ROBOT.jacobian(THETA0))
    bad = THETA0.copy()
    bad[2] = np.nan
    cmd = ctrl.step(Measurement(bad, r0, t=DT))
    assert np.array_equal(cmd, np.zeros(n))


def test_babbling_probes_respect_a_known_speed_limit_and_a_still_joint_is_reported():
    """A known limit of 0.2 rad/s on joint 1 spreads its probe over more gaps (column kept);
    a joint that cannot move is reported, not silently zeroed."""
    n = ROBOT.n
    vel = np.where(np.isfinite(ROBOT.velocity_limit), ROBOT.velocity_limit, 1.0)
    upper = THETA0 + 3.0
    upper[1] = THETA0[1]  # joint 2 sits at its upper angle limit: its +probe is cut to 0
    ctrl = Controller(JointLimits(n, THETA0 - 3.0, upper, vel), DT)
    ctrl.set_known_faults(speed_limit={1: 0.2})
    theta = THETA0.copy()
    meas = Measurement(theta.copy(), ROBOT.position(theta), t=0.0, position_t=0.0)
    ctrl.start(meas)
    k = 0
    while ctrl.state == "babbling" and k < 1000:
        cmd = ctrl.step(meas)
        assert abs(cmd[0]) <= 0.2 + 1e-12
        theta = theta + cmd * DT
        k += 1
        meas = Measurement(theta.copy(), ROBOT.position(theta), t=k * DT, position_t=k * DT)
    J_true = ROBOT.jacobian(THETA0)
    assert np.linalg.norm(ctrl.J0[:, 0] - J_true[:, 0]) / np.linalg.norm(J_true) < 5e-3
    assert any("joint(s) 2 did not move when probed" in w for w in ctrl.health.warnings)

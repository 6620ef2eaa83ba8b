"""``DMFFTCController.step_checked`` in one compiled call against the step in Python: same bits.

:mod:`dmfftc.controller_step` runs DS-I/DS-II with the non-strict exact solver in one numba
call. Two controllers, one with ``compiled = False``, are driven through the same sequence of
measurements (a 7-joint arm moving under the commands, with rejected samples, an estimate
that blows up, locks that change, speed limits, a joint limit that binds and a malformed
target); every command, estimate, counter and solver figure must be equal (``==``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmfftc.controller import DMFFTCController
from dmfftc.controller_step import runs_compiled
from dmfftc.estimator import make_estimator
from dmfftc.plant import Measurement
from dmfftc.robot import random_dh_robot
from dmfftc.solver import make_solver


def _pair(order: int, n: int = 7) -> tuple[DMFFTCController, DMFFTCController]:
    """Two identical controllers, the second one stepping in Python."""
    out = []
    for compiled in (True, False):
        c = DMFFTCController(
            n_joints=n,
            task_dim=3,
            dt=1e-3,
            mu1=100.0,
            beta=10.0,
            joint_lower=np.full(n, -2.0),
            joint_upper=np.r_[np.full(n - 1, 2.0), 0.31],  # the last one binds early
            velocity_limit=np.full(n, 1.5),
            solver=make_solver("exact"),
            estimator=make_estimator("ds2" if order == 2 else "ds1", 1e-3),
        )
        c.compiled = compiled
        out.append(c)
    return out[0], out[1]


def _state(c: DMFFTCController) -> tuple:
    theta, r, V, W, Jh, k = c.estimator.kernel_state()  # type: ignore[attr-defined]
    s = c.solver
    return (theta.tobytes(), r.tobytes(), V.tobytes(), W.tobytes(), Jh.tobytes(), k,
            c._J_good.tobytes(), c.rejected_measurements, c.estimator_failures,
            c.solver_failures, c._restart,
            s.iterations, np.float64(s.residual).tobytes(), s.converged)  # fmt: skip


@pytest.mark.parametrize("order", [1, 2])
def test_the_compiled_step_gives_the_python_steps_bits(order: int):
    robot = random_dh_robot(5, n=7)
    fast, slow = _pair(order)
    assert runs_compiled(fast) and not runs_compiled(slow)
    rng = np.random.default_rng(order)
    theta = rng.uniform(-0.8, 0.8, 7)
    theta[6] = 0.2
    J0 = robot.jacobian(theta) + 0.01 * rng.normal(size=(3, 7))
    start = Measurement(theta.copy(), robot.position(theta))
    for c in (fast, slow):
        c.reset(start, J0)
    centre = robot.position(theta)
    locked = np.zeros(7, dtype=bool)
    limit = np.full(7, math.inf)
    kinds = {"rejected": 0, "blown": 0, "locks": 0, "bad": 0}
    for k in range(1500):
        t = k * 1e-3
        r_d = centre + 0.05 * np.array([math.sin(2 * t), math.cos(2 * t) - 1.0, 0.3 * t])
        rd_dot = 0.05 * np.array([2 * math.cos(2 * t), -2 * math.sin(2 * t), 0.3])
        if k == 400:
            locked = locked.copy()
            locked[2] = True  # a lock: the Python step (rank check), then compiled again
            kinds["locks"] += 1
        if k == 900:
            limit = limit.copy()
            limit[4] = 0.05  # a degraded joint
        pos = robot.position(theta)
        meas_theta, meas_pos = theta.copy(), pos.copy()
        if k % 97 == 13:
            meas_pos[1] = math.nan  # rejected: command 0, restart
            kinds["rejected"] += 1
        if k == 700:
            meas_pos = meas_pos + 1e306  # the estimate overflows: back to the last finite one
            kinds["blown"] += 1
        meas = Measurement(meas_theta, meas_pos)
        if k == 1200:  # a malformed target: both raise the same error, state unchanged alike
            errors = []
            for c in (fast, slow):
                with pytest.raises(ValueError) as info:
                    c.step_checked(meas, np.full(3, math.nan), rd_dot, locked, limit)
                errors.append(str(info.value))
            assert errors[0] == errors[1]
            assert _state(fast) == _state(slow)
            kinds["bad"] += 1
            continue
        cmds = [c.step_checked(meas, r_d, rd_dot, locked, limit) for c in (fast, slow)]
        np.testing.assert_array_equal(cmds[0], cmds[1])
        assert _state(fast) == _state(slow), k
        assert np.all(np.isfinite(cmds[0])) and np.all(np.abs(cmds[0]) <= 1.5)
        assert cmds[0][2] == 0.0 or not locked[2]
        theta = theta + 1e-3 * np.where(locked, 0.0, cmds[0])
    assert min(kinds.values()) >= 1
    assert fast.estimator_failures >= 1 and fast.rejected_measurements >= 10
    assert theta[6] <= 0.31 + 1e-9  # the bound of the last joint held


def test_other_components_step_in_python():
    """A strict or LVI solver, an objective or a position model: not the compiled step."""
    fast, _ = _pair(1)
    assert runs_compiled(fast)
    fast.solver = make_solver("exact", strict=True)
    assert not runs_compiled(fast)
    fast.solver = make_solver("lvi")
    assert not runs_compiled(fast)
    fast.solver = make_solver("exact")
    fast.position_model = lambda q: np.zeros(3)
    assert not runs_compiled(fast)
    fast.position_model = None
    fast.estimator = make_estimator("kalman", 1e-3)
    assert not runs_compiled(fast)


def test_an_input_that_is_not_kernel_ready_takes_the_python_step_and_its_error():
    """step_checked is public: a vector of the wrong length reaches no kernel in either step,
    and both refuse it with the same MeasurementError (the estimator's shape check)."""
    from dmfftc.errors import MeasurementError

    robot = random_dh_robot(5, n=7)
    theta = np.full(7, 0.1)
    messages = []
    for c in _pair(1):
        c.reset(Measurement(theta, robot.position(theta)), robot.jacobian(theta))
        before = _state(c)
        short = Measurement(theta[:6].copy(), robot.position(theta))
        with pytest.raises(MeasurementError) as info:
            c.step_checked(short, np.zeros(3), np.zeros(3), np.zeros(7, bool), np.full(7, 1.0))
        messages.append(str(info.value))
        assert _state(c) == before
    assert messages[0] == messages[1] and "7 joint angles" in messages[0]


@pytest.mark.parametrize("kind", ["strided", "read-only"])
def test_a_vector_numba_types_apart_takes_the_python_step_with_the_same_command(kind: str):
    """A strided view or a read-only buffer is another numba type: numba would compile the
    big kernel again for it, inside the caller's loop. step_compiled declines it (None),
    compiles nothing, and the Python step gives the same command as for a C array."""
    import dmfftc.controller_step as compiled
    from dmfftc.controller_step import step_compiled

    robot = random_dh_robot(5, n=7)
    theta = np.full(7, 0.1)
    others = {
        "strided": lambda: np.repeat(theta, 2)[::2],  # the same values, stride 2
        "read-only": lambda: np.frombuffer(theta.tobytes()),  # as a message's buffer
    }
    other = others[kind]()
    assert not other.flags.carray
    signatures = len(compiled.compiled_step.signatures)
    cmds = []
    for view in (theta, other):
        fast, _ = _pair(1)
        fast.reset(Measurement(theta, robot.position(theta)), robot.jacobian(theta))
        meas = Measurement(view, robot.position(theta))
        args = (np.array([0.3, 0.1, 0.5]), np.zeros(3), np.full(7, 1.0))
        declined = step_compiled(fast, meas, *args) is None
        assert declined == (view is other)
        fast.reset(Measurement(theta, robot.position(theta)), robot.jacobian(theta))
        cmds.append(fast.step_checked(meas, args[0], args[1], np.zeros(7, bool), args[2]))
    np.testing.assert_array_equal(cmds[0], cmds[1])
    assert len(compiled.compiled_step.signatures) <= max(signatures, 1)  # nothing compiled

"""The streaming runtime (dmfftc.Controller): safety invariants under bad measurements,
entry checks, babbling through step, health status and the loss policy."""

from __future__ import annotations

import dataclasses
import importlib.util
import json

import numpy as np
import pytest

import dmfftc
from dmfftc import (
    Controller,
    ControllerConfig,
    EstimatorConfig,
    HealthConfig,
    JointLimits,
    KinematicPlant,
    Measurement,
    MeasurementError,
    Target,
)
from dmfftc.errors import ConfigError
from dmfftc.estimator import available_estimators, motor_babbling
from dmfftc.runtime.safety import violations

ROBOT = dmfftc.jaco2()
THETA0 = np.array(dmfftc.get_scenario("paper-B").theta0)
DT = 1e-3
N = ROBOT.n
SEQUENCES = 100
STEPS = 24

SOLVERS = ["exact", "lvi"] + (
    ["qpsolvers:quadprog"] if importlib.util.find_spec("quadprog") is not None else []
)
#: estimators of the registry that take the runtime's default settings
ESTIMATORS = [e for e in available_estimators()]

BAD = ("nan", "inf", "huge", "jump", "past_limit", "stale", "position_huge", "position_jump")
SHAPES = ("short_theta", "short_r", "matrix", "complex", "strings")


def _limits(rng: np.random.Generator) -> tuple[JointLimits, np.ndarray]:
    """Finite limits around θ0, one joint already past its upper (or lower) limit."""
    lower = THETA0 - 0.3
    upper = THETA0 + 0.3
    j = int(rng.integers(N))
    if rng.random() < 0.5:
        upper[j] = THETA0[j] - 0.01
    else:
        lower[j] = THETA0[j] + 0.01
    vel = np.array(ROBOT.velocity_limit, dtype=float)
    vel = np.where(np.isfinite(vel), vel, 1.0)
    return JointLimits(N, lower, upper, vel), vel


def _corrupt(meas: Measurement, prev: Measurement, kind: str, rng: np.random.Generator, limits):
    theta, r = meas.theta.copy(), meas.position.copy()
    j = int(rng.integers(N))
    if kind == "nan":
        theta[j] = np.nan
    elif kind == "inf":
        r[int(rng.integers(3))] = np.inf * rng.choice([-1, 1])
    elif kind == "huge":
        theta[j] = 1e300 * rng.choice([-1, 1])
    elif kind == "jump":
        theta[j] += rng.choice([-1, 1]) * rng.uniform(0.05, 3.0)
    elif kind == "past_limit":
        theta[j] = limits.upper[j] + 0.5
    elif kind == "stale":
        return prev
    elif kind == "position_huge":
        r[:] = 1e200
    elif kind == "position_jump":
        r += rng.normal(size=3) * 0.2
    return Measurement(theta, r, meas.t, meas.position_t)


def _bad_shape(meas: Measurement, kind: str) -> Measurement:
    if kind == "short_theta":
        return Measurement(meas.theta[:-1], meas.position)
    if kind == "short_r":
        return Measurement(meas.theta, meas.position[:2])
    if kind == "matrix":
        return Measurement(meas.theta[None, :], meas.position)
    if kind == "complex":
        return Measurement(meas.theta.astype(complex), meas.position)
    return Measurement(np.array(["a"] * N), meas.position)


def _run_sequence(seed: int, estimator: str, solver: str) -> dict[str, int]:
    rng = np.random.default_rng(seed)
    limits, vel = _limits(rng)
    ctrl = Controller(
        limits,
        DT,
        controller=ControllerConfig(solver=solver),
        estimator=EstimatorConfig(kind=estimator),
    )
    plant = KinematicPlant(ROBOT)
    meas = plant.reset(THETA0)
    ctrl.start(meas, ROBOT.jacobian(THETA0))
    locked = np.zeros(N, dtype=bool)
    limit = np.full(N, np.inf)
    if rng.random() < 0.5:
        locked[int(rng.integers(N))] = True
    if rng.random() < 0.5:
        limit[int(rng.integers(N))] = 0.05
    plant.set_faults(locked, limit)
    ctrl.set_known_faults(locked=locked, speed_limit=limit)
    far = meas.position + rng.normal(size=3) * 0.3  # far: the QP saturates at the limits
    stamps = rng.random() < 0.5
    prev = meas
    checked = 0
    for k in range(STEPS):
        if stamps:
            meas = Measurement(meas.theta, meas.position, t=k * DT)
        target = Target(far, rng.normal(size=3) * 0.5)
        if rng.random() < 0.15:
            with pytest.raises(MeasurementError):
                ctrl.step(_bad_shape(meas, str(rng.choice(SHAPES))), target)
        seen = (
            _corrupt(meas, prev, str(rng.choice(BAD)), rng, limits) if rng.random() < 0.4 else meas
        )
        cmd = ctrl.step(seen, target)
        truth = plant._theta.copy()
        bad = violations(cmd, truth, limits.lower, limits.upper, vel, limit, locked)
        assert not bad, f"seed {seed}, step {k}: {bad}"
        checked += 1
        prev = meas
        meas = plant.step(cmd, DT)
    return ctrl.counts | {"checked": checked}


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_invariants_hold_on_every_command_of_bad_measurement_sequences(estimator, solver):
    """≥ 100 generated sequences of NaN, inf, 1e300, jumps, readings past limits, stale
    repeats and wrong shapes/dtypes: every command is finite, within the speed and degraded
    limits, 0 on locked joints, and only back toward the range for a joint past a limit."""
    totals: dict[str, int] = {}
    for seed in range(SEQUENCES):
        for key, v in _run_sequence(seed, estimator, solver).items():
            totals[key] = totals.get(key, 0) + v
    assert totals["checked"] == SEQUENCES * STEPS
    # the gate saw each kind of bad sample (the counts are what the health report shows)
    assert totals["nonfinite"] > 0 and totals["outlier"] > 0 and totals["stale"] > 0


def test_a_glitch_past_a_limit_is_clamped_in_the_core_controller():
    """Issue 9: 0.5 rad past a limit commanded 7.96× the speed limit; 1e200 gave 1.6e201×."""
    from dmfftc.simulation import build_controller

    cfg = dmfftc.get_scenario("paper-B")
    core = build_controller(cfg, N, 3)
    plant = KinematicPlant(ROBOT)
    meas = plant.reset(THETA0)
    core.reset(meas, ROBOT.jacobian(THETA0))
    vmax = np.array(ROBOT.velocity_limit)
    upper = np.array(ROBOT.upper)
    j = int(np.flatnonzero(np.isfinite(upper))[0])
    for glitch in (upper[j] + 0.5, 1e200):
        theta = meas.theta.copy()
        theta[j] = glitch
        cmd = core.step(
            Measurement(theta, meas.position),
            meas.position + 0.1,
            np.zeros(3),
            np.zeros(N, bool),
            np.full(N, np.inf),
        )
        assert np.all(np.isfinite(cmd))
        assert np.all(np.abs(cmd) <= vmax + 0.0)
        assert cmd[j] <= 0.0


@pytest.mark.parametrize("estimator", ["ds1", "ds2", "broyden", "kalman", "rls"])
def test_wrong_shapes_raise_a_measurement_error_not_an_abort(estimator):
    from dmfftc.simulation import build_controller

    cfg = dmfftc.get_scenario("paper-B").with_overrides(estimator=estimator)
    core = build_controller(cfg, N, 3)
    meas = KinematicPlant(ROBOT).reset(THETA0)
    core.reset(meas, ROBOT.jacobian(THETA0))
    args = (meas.position, np.zeros(3), np.zeros(N, bool), np.full(N, np.inf))
    with pytest.raises(MeasurementError, match="theta"):
        core.step(Measurement(meas.theta[:-1], meas.position), *args)
    with pytest.raises(MeasurementError, match="position"):
        core.step(Measurement(meas.theta, meas.position[:2]), *args)
    est = core.estimator
    with pytest.raises(MeasurementError):
        est.update(meas.theta[:-1], meas.position)


def test_babbling_through_step_gives_motor_babblings_J0_bit_for_bit():
    limits = JointLimits.from_robot(ROBOT)
    ctrl = Controller(limits, DT)
    plant = KinematicPlant(ROBOT)
    meas = plant.reset(THETA0)
    ctrl.start(meas)
    assert ctrl.state == "babbling"
    steps = 0
    while ctrl.state == "babbling":
        cmd = ctrl.step(meas)  # no target needed while babbling
        meas = plant.step(cmd, DT)
        steps += 1
        assert steps < 10_000
    ref_plant = KinematicPlant(ROBOT)
    start = ref_plant.reset(THETA0)
    J0, back = motor_babbling(ref_plant, start, DT, 1e-3, np.array(ROBOT.velocity_limit))
    np.testing.assert_array_equal(ctrl.J0, J0)
    np.testing.assert_array_equal(meas.theta, back.theta)
    assert ctrl.state == "tracking"


def test_babbling_averages_samples_when_noise_is_declared():
    """σr = 1e-5 m: averaging 10 samples per probe shrinks the J0 error (√10 expected)."""
    from dmfftc.sensors import SensedPlant, SensorConfig

    J_true = ROBOT.jacobian(THETA0)
    err = {}
    for samples in (1, 10):
        e = []
        for seed in range(5):
            plant = SensedPlant(KinematicPlant(ROBOT), SensorConfig(position_noise=1e-5), seed=seed)
            start = plant.reset(THETA0)
            vmax = np.array(ROBOT.velocity_limit)
            J0, _ = motor_babbling(plant, start, DT, 1e-3, vmax, "forward", samples)
            e.append(np.linalg.norm(J0 - J_true))
        err[samples] = float(np.mean(e))
    assert err[10] < 0.6 * err[1], err


def test_known_faults_by_joint_number_equal_the_mask():
    limits = JointLimits.from_robot(ROBOT)
    a, b = Controller(limits, DT), Controller(limits, DT)
    a.set_known_faults(locked=[3], speed_limit={5: 0.1})
    mask = np.arange(N) == 2
    lim = np.full(N, np.inf)
    lim[4] = 0.1
    b.set_known_faults(locked=mask, speed_limit=lim)
    np.testing.assert_array_equal(a._known_locked, b._known_locked)
    np.testing.assert_array_equal(a._known_limit, b._known_limit)
    with pytest.raises(dmfftc.ConfigError, match="1..6"):
        a.set_known_faults(locked=[0])


def _out_of_reach(duration: float = 1.5) -> dmfftc.ScenarioConfig:
    from dmfftc.trajectory import trajectory_from_config

    base = dmfftc.get_scenario("paper-B")
    traj = trajectory_from_config({"kind": "circle", "radius": 2.0, "period": 2.0})
    return dataclasses.replace(base, trajectory=traj, duration=duration, name="far")


def test_a_path_out_of_reach_is_reported_lost_by_both_engines():
    from dmfftc.engine import run

    cfg = _out_of_reach()
    slow = dmfftc.simulate(cfg)
    fast = run(cfg, "fast")
    assert slow.status == fast.status == "tracking_lost"
    assert slow.first_loss_s == fast.first_loss_s and slow.first_loss_s is not None
    assert 0.0 < slow.first_loss_s < 1.5
    assert slow.reason == fast.reason and "1 mm" in slow.reason
    d = slow.to_dict()
    assert d["status"] == "tracking_lost" and d["first_loss_s"] == slow.first_loss_s


def test_paper_B_is_ok():
    res = dmfftc.simulate(dmfftc.get_scenario("paper-B").with_overrides(duration=1.0))
    assert res.status == "ok" and res.first_loss_s is None and res.reason == ""
    assert res.warnings == ()


def test_run_exits_3_when_lost_and_still_writes_results(tmp_path, capsys):
    from dmfftc.cli import EXIT_NOT_OK, main

    toml = tmp_path / "far.toml"
    toml.write_text(
        'name = "far"\nduration = 1.5\ntheta0 = '
        + json.dumps(list(THETA0))
        + '\n[robot]\npreset = "jaco2"\n[trajectory]\nkind = "circle"\nradius = 2.0\n'
        "period = 2.0\n"
    )
    code = main(["run", str(toml), "--json", "--out", str(tmp_path / "o")])
    captured = capsys.readouterr()
    assert code == EXIT_NOT_OK == 3
    d = json.loads(captured.out)
    assert d["status"] == "tracking_lost"
    assert "warning: status tracking_lost" in captured.err
    saved = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert saved["status"] == "tracking_lost" and saved["first_loss_s"] == d["first_loss_s"]
    assert main(["run", "paper-B", "--duration", "0.5"]) == 0


def test_a_blown_up_estimate_is_named_not_blamed_on_the_faults():
    """Issue 9: paper-E --joint-noise 1e-5 (with ds1, then the default) stopped with exit 2
    blaming the fault set."""
    cfg = dmfftc.get_scenario("paper-E").with_overrides(joint_noise=1e-5, estimator="ds1")
    faults = tuple(dataclasses.replace(f, start=f.start * 0.1, end=f.end * 0.1) for f in cfg.faults)
    res = dmfftc.simulate(dataclasses.replace(cfg, faults=faults, duration=2.5))
    assert res.status in ("aborted", "tracking_lost")
    assert "estimate" in res.reason and "blew up" in res.reason
    assert any("differences noisy samples" in w for w in res.warnings)


def test_stop_policy_commands_zero_and_holds_after_a_loss():
    limits = JointLimits.from_robot(ROBOT)
    ctrl = Controller(limits, DT, health=HealthConfig(on_loss="stop"))
    plant = KinematicPlant(ROBOT)
    meas = plant.reset(THETA0)
    ctrl.start(meas, ROBOT.jacobian(THETA0))
    far = Target(meas.position + np.array([2.0, 0.0, 0.0]))
    cmds = []
    for _ in range(200):
        cmd = ctrl.step(meas, far)
        cmds.append(cmd)
        meas = plant.step(cmd, DT)
    h = ctrl.health
    assert h.status == "tracking_lost" and ctrl.state == "holding"
    k = round(h.first_loss_s / DT) + round(HealthConfig().loss_persistence / DT) - 1
    assert np.any(cmds[k - 1] != 0)
    assert all(np.all(c == 0) for c in cmds[k:])


def test_the_gate_reacquires_after_a_persistent_offset():
    limits = JointLimits.from_robot(ROBOT)
    ctrl = Controller(limits, DT)
    plant = KinematicPlant(ROBOT)
    meas = plant.reset(THETA0)
    ctrl.start(meas, ROBOT.jacobian(THETA0))
    target = Target(meas.position + 0.01)
    offset = np.zeros(N)
    offset[0] = 0.3  # e.g. an encoder re-homed: every later sample is shifted
    zeros = 0
    for _ in range(40):
        cmd = ctrl.step(Measurement(meas.theta + offset, meas.position), target)
        zeros += int(np.all(cmd == 0))
        meas = plant.step(cmd, DT)
    assert zeros == ctrl.safety.reacquire_after - 1
    assert ctrl.counts["reacquired"] == 1
    assert any("re-acquired" in w for w in ctrl.health.warnings)


def test_missing_and_stale_measurements_command_zero_and_are_reported():
    limits = JointLimits.from_robot(ROBOT)
    ctrl = Controller(limits, DT)
    plant = KinematicPlant(ROBOT)
    meas = plant.reset(THETA0)
    ctrl.start(meas, ROBOT.jacobian(THETA0))
    target = Target(meas.position + 0.01)
    for k in range(5):
        cmd = ctrl.step(Measurement(meas.theta, meas.position, t=k * DT), target)
        meas = plant.step(cmd, DT)
    assert np.any(cmd != 0)
    # the same stamp again: stale, zero command
    stale = ctrl.step(Measurement(meas.theta, meas.position, t=4 * DT), target)
    assert np.all(stale == 0) and ctrl.counts["stale"] == 1
    # the measurements stop: zero commands, a warning once the gap exceeds 10 dt
    for _ in range(12):
        assert np.all(ctrl.missed() == 0)
    assert ctrl.counts["missed"] == 12
    assert any("no measurement" in w for w in ctrl.health.warnings)
    # they come back late: accepted, tracking resumes, the late gap is reported
    cmd = ctrl.step(Measurement(meas.theta, meas.position, t=20 * DT), target)
    assert np.any(cmd != 0) and ctrl.counts["late"] == 1


def _reference_detect_loop(config: dmfftc.ScenarioConfig) -> np.ndarray:
    """The detection glue as it was in simulate() before the runtime: commands (N, n)."""
    from dmfftc.simulation import build_controller, make_plant

    plant = make_plant(config)
    n, dt, N = plant.n_joints, config.dt, config.steps
    times = np.arange(N + 1) * dt
    locked_tl, limit_tl, gain_tl, changes = config.schedule().timeline_changes(times)
    meas = plant.reset(np.array(config.theta0))
    est = config.estimator
    vmax = np.array(config.robot.velocity_limit)
    J0, meas = motor_babbling(plant, meas, dt, est.babble_step, vmax, est.babble_scheme)
    traj = config.trajectory.anchored(meas.position)
    ctrl = build_controller(config, n, 3)
    ctrl.reset(meas, J0)
    det = config.observer.build(n, dt, config.sensors.joint_noise)
    det.reset(meas.theta, t0=0.0)
    r_d, rd_dot = traj.sample(times)
    command = np.zeros((N, n))
    believed = np.zeros(n, dtype=bool)
    for k in range(N):
        if changes[k]:
            plant.set_faults(locked_tl[k], limit_tl[k], gain_tl[k])
        if k > 0:
            det.update(meas.theta, command[k - 1], t=times[k])
        lock = det.locked_mask()
        if not np.array_equal(lock, believed) and not ctrl.feasible(lock):
            for j in np.argsort(det.locked_since()):
                if lock[j]:
                    det.release(int(j) + 1, times[k])
                    lock = det.locked_mask()
                    if ctrl.feasible(lock):
                        break
        believed = lock
        scale = det.speed_scale()
        degraded = (scale < 1.0) & ~lock
        cmd = ctrl.step(meas, r_d[k], rd_dot[k], lock, np.where(degraded, scale * vmax, np.inf))
        if degraded.any():
            cmd[degraded] /= scale[degraded]
        command[k] = cmd + det.probe_command(times[k])
        meas = plant.step(command[k], dt)
    return command


def test_detection_inside_the_runtime_gives_the_old_glues_commands_bit_for_bit():
    cfg = dmfftc.get_scenario("paper-H")
    faults = tuple(dataclasses.replace(f, start=f.start * 0.1) for f in cfg.faults)
    cfg = dataclasses.replace(cfg, faults=faults, duration=2.0)
    res = dmfftc.simulate(cfg)
    assert res.detections and res.detections[0].joint == 3
    np.testing.assert_array_equal(res.command[:-1], _reference_detect_loop(cfg))


@pytest.mark.parametrize("engine", ["readable", "fast"])
def test_a_scenarios_stop_policy_holds_after_the_loss_in_simulate(engine):
    from dmfftc.engine import run

    cfg = _out_of_reach()
    cfg = dataclasses.replace(cfg, health=HealthConfig(on_loss="stop"))
    res = run(cfg, engine)  # tests/test_engine_stop.py: the two loops against each other
    assert res.status == "tracking_lost"
    k = round(res.first_loss_s / cfg.dt) + round(cfg.health.loss_persistence / cfg.dt) - 1
    assert np.any(res.command[k - 1] != 0)
    assert np.all(res.command[k:] == 0)


def test_health_and_safety_tables_load_from_toml(tmp_path):
    from dmfftc.scenario import load_scenario

    toml = tmp_path / "s.toml"
    toml.write_text(
        'name = "s"\nduration = 0.1\ntheta0 = '
        + json.dumps(list(THETA0))
        + '\n[robot]\npreset = "jaco2"\n[trajectory]\nkind = "circle"\nradius = 0.01\n'
        '[health]\non_loss = "stop"\nloss_floor_mm = 2.0\n[safety]\noutlier_sigmas = 5.0\n'
    )
    cfg = load_scenario(str(toml))
    assert cfg.health.on_loss == "stop" and cfg.health.loss_floor_mm == 2.0
    assert cfg.safety.outlier_sigmas == 5.0
    toml.write_text(toml.read_text().replace('on_loss = "stop"', 'on_loss = "panic"'))
    with pytest.raises(dmfftc.ConfigError, match="health.on_loss"):
        load_scenario(str(toml))


def test_glitches_while_babbling_are_skipped_and_J0_is_unchanged():
    def babble(glitch_every: int) -> tuple[np.ndarray, int]:
        ctrl = Controller(JointLimits.from_robot(ROBOT), DT)
        plant = KinematicPlant(ROBOT)
        meas = plant.reset(THETA0)
        ctrl.start(meas)
        k = 0
        while ctrl.state == "babbling":
            k += 1
            seen = meas
            if glitch_every and k % glitch_every == 0:
                theta = meas.theta.copy()
                theta[k % N] += 0.7 if k % 2 else np.nan
                seen = Measurement(theta, meas.position)
            meas = plant.step(ctrl.step(seen), DT)
        return ctrl.J0, ctrl.counts["outlier"] + ctrl.counts["nonfinite"]

    clean, _ = babble(0)
    glitched, rejected = babble(3)
    assert rejected >= 5
    np.testing.assert_array_equal(glitched, clean)


@pytest.mark.parametrize("stamped", [False, True])
def test_babbling_finishes_with_a_joint_locked_from_the_start(stamped):
    """A locked joint answers its probe with a bit-identical sample: not a frozen sensor
    forever (stamps that advance say the sample is fresh; unstamped repeats are taken after
    ``reacquire_after``). J0's column of that joint is then zero."""
    plant = KinematicPlant(ROBOT)
    meas = plant.reset(THETA0)
    locked = np.arange(ROBOT.n) == 2
    plant.set_faults(locked, np.full(ROBOT.n, np.inf))
    ctrl = Controller(JointLimits.from_robot(ROBOT), DT)
    ctrl.start(meas)
    for k in range(2000):
        if ctrl.state != "babbling":
            break
        cmd = ctrl.step(meas if not stamped else Measurement(meas.theta, meas.position, t=k * DT))
        meas = plant.step(cmd, DT)
    assert ctrl.state == "tracking", "babbling never finished"
    np.testing.assert_allclose(ctrl.J0[:, 2], 0.0, atol=1e-12)
    free = ~locked
    np.testing.assert_allclose(ctrl.J0[:, free], ROBOT.jacobian(THETA0)[:, free], atol=2e-3)


def test_clamp_command_refuses_mismatched_shapes_before_the_kernel():
    """A public entry: a short array is a one-line ConfigError, never a read past the end."""
    from dmfftc.runtime.safety import clamp_command

    ones, inf = np.ones(3), np.full(3, np.inf)
    out = clamp_command(2 * ones, 0 * ones, -ones, ones, 0.5 * ones, inf, np.zeros(3, bool))
    np.testing.assert_array_equal(out, [0.5, 0.5, 0.5])  # within the speed limit, exactly
    with pytest.raises(ConfigError, match=r"velocity must have shape \(3,\), got \(2,\)"):
        clamp_command(ones, 0 * ones, -ones, ones, np.ones(2), inf, np.zeros(3, bool))
    with pytest.raises(ConfigError, match=r"locked must have shape \(3,\)"):
        clamp_command(ones, 0 * ones, -ones, ones, ones, inf, np.zeros(4, bool))


def test_clamp_commands_kernel_ready_path_equals_its_converting_path():
    """clamp_command hands float64 vectors of n entries (a control loop's own arrays: the
    runtime's clamp at every step) straight to the kernel: the same bits as its converting
    path (lists here), and anything of the wrong length is still refused."""
    from dmfftc.runtime.safety import clamp_command

    rng = np.random.default_rng(8)
    limits = JointLimits(N, lower=-1.0, upper=1.0, velocity=0.7)
    ctrl = Controller(limits, DT)
    ctrl.set_known_faults(locked=[2], speed_limit={4: 0.1})
    args = (limits.lower, limits.upper, limits.velocity, ctrl._known_limit, ctrl._known_locked)
    for _ in range(200):
        cmd = 2.0 * rng.normal(size=N)
        theta = 1.3 * rng.uniform(-1.0, 1.0, size=N)  # some past a limit
        got = ctrl._clamp(cmd, theta)
        ref = clamp_command(cmd.tolist(), theta.tolist(), *(a.tolist() for a in args))
        np.testing.assert_array_equal(got, ref)
        assert got is not cmd and got[1] == 0.0 and abs(got[3]) <= 0.1
        assert violations(got, theta, *args) == []
    with pytest.raises(ConfigError, match="theta must have shape"):
        ctrl._clamp(np.zeros(N), np.zeros(N - 1))


def test_a_solver_that_returns_nan_holds_the_joints_and_is_reported():
    """A registered solver whose command is not finite: every such step sends 0, and the
    count reaches the runtime's counters and its health warnings (the JSON and the summary
    print those), not only a silent zero."""
    from dmfftc.plant.kinematic import KinematicPlant
    from dmfftc.runtime.target import Target
    from dmfftc.scenario import get_scenario
    from dmfftc.simulation import build_runtime
    from dmfftc.solver import ExactSolver

    class NaNSolver(ExactSolver):  # a subclass: the compiled step does not take it
        def solve(self, C, d, lower, upper):  # type: ignore[no-untyped-def]
            x = super().solve(C, d, lower, upper)
            return x * np.nan

    sc = get_scenario("paper-B")
    plant = KinematicPlant(sc.robot, sc.integrator, task=sc.task)
    meas = plant.reset(np.array(sc.theta0))
    ctrl = build_runtime(sc, 3)
    ctrl.start(meas, sc.robot.jacobian(np.array(sc.theta0)))  # track at once, no babbling
    ctrl.core.solver = NaNSolver()
    for _ in range(5):
        cmd = ctrl.step(meas, Target(meas.position + 1e-3, np.zeros(3)))
        assert np.array_equal(cmd, np.zeros(sc.robot.n))
        meas = plant.step(cmd, sc.dt)
    assert ctrl.counts["solver_failures"] == 5
    assert any("non-finite command 5 times" in w for w in ctrl.health.warnings)

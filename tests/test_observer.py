"""Joint-state observer (Sec. V, Eqs. (54)–(66)) and the fault detector on top of it.

Synthetic tests drive the observer with known commands and measurements
``θ_{k+1} = θ_k + φ σ u_k`` (what the kinematic plant does); the end-to-end test runs
the real plant + controller loop with θ3 locking at 12 s in the plant only.

``python tests/test_observer.py`` prints the latency / false-alarm table of
docs/observer.md from the same harness.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from typing import Any

import numpy as np
import pytest

from dmfftc.detector import DetectionEvent, FaultDetector
from dmfftc.errors import ConfigError, MeasurementError
from dmfftc.estimator import motor_babbling
from dmfftc.observer import JointStateObserver, observer_update
from dmfftc.plant.kinematic import KinematicPlant
from dmfftc.scenario.paper import PAPER_SCENARIOS
from dmfftc.simulation import build_controller
from dmfftc.trajectory import Paper67

DT = 1e-3
LOCK_T = 12.0
PAPER_LATENCY = 0.023  # [s] Sec. VI-H: "detected within 0.023 seconds"

#: Observer/detector settings compared in docs/observer.md.
CONFIGS: dict[str, dict[str, dict[str, Any]]] = {
    "paper": {"observer": {}, "detector": {}},  # μ3 = 100, k1 = 200, k2 = 100, order 2
    "fast": {
        "observer": {"order": 1, "k1": 800.0, "k2": 400.0},
        "detector": {"lock_persistence": 0.001},
    },
    "slow": {"observer": {"k1": 50.0, "k2": 25.0}, "detector": {}},
}


def commands(t: np.ndarray, n: int, amp: float = 0.1, offset: float = 0.0) -> np.ndarray:
    """Persistently exciting joint-velocity commands [rad/s], one frequency per joint."""
    freqs = 0.21 + 0.13 * np.arange(n)
    return offset + amp * np.sin(2 * np.pi * np.outer(t, freqs) + 0.7 * np.arange(n) + 0.3)


def integrate(u: np.ndarray, sigma: np.ndarray, theta0: np.ndarray | None = None) -> np.ndarray:
    """Joint angles of joints that follow ``sigma`` of their command: θ_{k+1} = θ_k + φσ_k u_k.

    ``sigma`` is (N, n) or (n,); row k of the result is the angle at t_k (N+1 rows).
    """
    N, n = u.shape
    sig = np.broadcast_to(sigma, (N, n))
    theta = np.empty((N + 1, n))
    theta[0] = np.zeros(n) if theta0 is None else theta0
    theta[1:] = theta[0] + DT * np.cumsum(sig * u, axis=0)
    return theta


def run_detector(
    theta: np.ndarray,
    u: np.ndarray,
    *,
    noise: float = 0.0,
    seed: int = 0,
    observer: dict[str, Any] | None = None,
    detector: dict[str, Any] | None = None,
    record: bool = False,
) -> tuple[FaultDetector, np.ndarray | None]:
    """Feed ``theta[k]`` (plus noise) and ``u[k−1]`` to a fresh detector, k = 1..N.

    The observer is told ``noise_std = noise``. Returns the detector and, with ``record``,
    σ̂ at every instant (N+1, n).
    """
    n = theta.shape[1]
    rng = np.random.default_rng(seed)
    meas = theta + noise * rng.standard_normal(theta.shape) if noise > 0 else theta
    obs = JointStateObserver(n, DT, noise_std=noise, **(observer or {}))
    det = FaultDetector(obs, **(detector or {}))
    det.reset(meas[0], t0=0.0)
    sig = np.ones_like(theta) if record else None
    for k in range(1, len(theta)):
        det.update(meas[k], u[k - 1], t=k * DT)
        if sig is not None:
            sig[k] = obs.sigma_hat
    return det, sig


# --------------------------------------------------------------------------- observer maths


@pytest.mark.parametrize("order", [1, 2])
def test_estimate_converges_to_a_constant_effectiveness(order):
    """Eq. (58): σ̂ → σ for a joint following 40 % (and 70 %) of exciting commands."""
    t = np.arange(0, 8.0, DT)
    u = commands(t, 3)
    sigma = np.array([1.0, 0.4, 0.7])
    theta = integrate(u, sigma)
    det, sig = run_detector(theta, u, observer={"order": order}, record=True)
    assert sig is not None
    err = np.abs(sig[-1] - sigma)
    assert err[1] < 1e-3, f"σ̂2 = {sig[-1, 1]}, expected 0.4 ± 1e-3"
    assert err[2] < 1e-3, f"σ̂3 = {sig[-1, 2]}, expected 0.7 ± 1e-3"
    assert err[0] < 1e-9  # a healthy joint never leaves σ̂ = 1 (noise-free, exact plant)
    # within 0.5 s the estimate is already within 1e-3 (the error decays as e^{−100 t})
    assert np.abs(sig[500:, 1:] - sigma[1:]).max() < 1e-3
    assert [e.kind for e in det.events] == ["degraded", "degraded"]


def test_distance_variables_follow_eq_60():
    """ỹ = θ̂ − θ_r → 0 and Λ̃ = 1 − σ̂ → 1 − σ; read-only views."""
    t = np.arange(0, 2.0, DT)
    u = commands(t, 2, offset=0.05)
    theta = integrate(u, np.array([1.0, 0.0]))
    obs = JointStateObserver(2, DT)
    obs.reset(theta[0])
    peak = 0.0
    for k in range(1, len(theta)):
        obs.update(theta[k], u[k - 1])
        peak = max(peak, abs(obs.y_tilde[1]))
    np.testing.assert_allclose(obs.lambda_tilde, [0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(obs.y_tilde, 0.0, atol=1e-9)
    # the innovation of the locked joint left zero (by about σ̂u/k1 ≈ 3e-4 rad) and came back
    assert peak > 1e-4
    np.testing.assert_allclose(obs.theta_hat, theta[-1], atol=1e-9)
    for view in (obs.sigma_hat, obs.y_tilde, obs.lambda_tilde, obs.excited):
        with pytest.raises(ValueError):
            view[0] = 0


def test_error_system_has_the_designed_dynamics():
    """Euler step at a constant command: the linearised error system of the observer has
    the characteristic polynomial of Eq. (60) normalised, s² + k1 s + k1 k2 (to O(φ))."""
    obs = JointStateObserver(1, DT, order=1)
    # Euler: z² − (2 − φk1 − φ²k1k2) z + (1 − φk1) for x = [ỹ, σ̂] (the other states are copies)
    k1, k2 = 200.0, 100.0
    z = np.roots([1.0, -(2 - DT * k1 - DT**2 * k1 * k2), 1 - DT * k1])
    assert abs(obs.spectral_radius - np.abs(z).max()) < 1e-12
    s = np.log(z.astype(complex)) / DT  # continuous-time equivalents
    expected = np.roots([1.0, k1, k1 * k2])
    assert np.abs(np.sort_complex(s) - np.sort_complex(expected)).max() < 0.15 * abs(expected[0])


@pytest.mark.parametrize("order", [1, 2])
def test_predicted_noise_of_the_estimate(order):
    """std(σ̂) = noise_gain · σ_θ / |u| (linearised error system) within 10 %."""
    obs = JointStateObserver(1, DT, order=order, noise_std=1e-5)
    rng = np.random.default_rng(5)
    N, speed = 60_000, 0.05
    u = np.full((N, 1), speed)
    theta = integrate(u, np.ones(1)) + 1e-5 * rng.standard_normal((N + 1, 1))
    obs.reset(theta[0])
    sig = np.empty(N)
    for k in range(1, N + 1):
        sig[k - 1] = obs.update(theta[k], u[k - 1])[0]
    measured = sig[1000:].std()
    predicted = obs.predicted_sigma_std(speed)
    assert abs(measured / predicted - 1) < 0.1, (measured, predicted)


def test_estimate_is_frozen_without_excitation():
    """A locked joint that is not commanded cannot be diagnosed: σ̂ stays, no event; once
    commanded it is detected."""
    t = np.arange(0, 3.0, DT)
    u = commands(t, 2, offset=0.05)
    u[:2000, 1] = 0.0  # joint 2 is not commanded for 2 s
    u[1000:1500, 1] = 5e-5  # ... except 0.05 mrad/s, below the noise-free gate (0.1 mrad/s)
    theta = integrate(u, np.array([1.0, 0.0]))
    det, sig = run_detector(theta, u, record=True)
    assert sig is not None
    assert np.all(sig[:2001, 1] == 1.0)  # exactly frozen while the command is below the gate
    (ev,) = det.events
    assert ev.joint == 2 and ev.kind == "locked"
    assert 2.0 < ev.detected_s <= 2.0 + PAPER_LATENCY


def test_kernel_can_be_called_directly():
    """observer_update is a plain numba kernel on float64 arrays (for compiled loops)."""
    n = 2
    theta_prev = np.zeros(n)
    Y = np.zeros((3, n))
    S = np.ones((3, n))
    E = np.zeros(n)
    excited = np.zeros(n, dtype=bool)
    k = observer_update(
        np.array([1e-4, 0.0]),
        np.array([0.1, 0.1]),
        theta_prev,
        Y,
        S,
        E,
        excited,
        0,
        2,
        DT,
        100.0,
        200.0,
        100.0,
        1e-4,
        -0.5,
        1.5,
    )
    assert k == 1 and excited.all()
    assert S[0, 0] == 1.0 and S[0, 1] < 1.0  # joint 2 did not move: its σ̂ starts to fall
    np.testing.assert_allclose(Y[0], [0.0, DT * 0.1], atol=1e-15)  # Eq. (62), ỹ = θ̂ − θ_r


# --------------------------------------------------------------------------- detector


def _lock_case(n: int = 6, joint: int = 3, T: float = 13.0, amp: float = 0.1):
    t = np.arange(0, T, DT)
    u = commands(t, n, amp=amp, offset=0.02)
    sigma = np.ones((len(t), n))
    sigma[t >= LOCK_T, joint - 1] = 0.0  # gap [t_k, t_k+1) with t_k ≥ 12 s does not move
    return integrate(u, sigma), u


def test_lock_is_detected_within_the_paper_latency():
    """Lock of θ3 at 12 s: one 'locked' event, 1-based joint, latency ≤ 23 ms (paper gains)."""
    theta, u = _lock_case()
    det, _ = run_detector(theta, u)
    (ev,) = det.events
    ev = ev.with_onset(LOCK_T)
    assert (ev.joint, ev.kind, ev.effectiveness) == (3, "locked", 0.0)
    assert ev.latency_s is not None and 0.0 < ev.latency_s <= PAPER_LATENCY
    assert ev.latency_s <= 0.020  # measured 19 ms (σ̂ < 0.2 after 17 ms, + 2 ms persistence)
    assert det.locked_mask().tolist() == [False, False, True, False, False, False]
    assert det.speed_scale().tolist() == [1.0, 1.0, 0.0, 1.0, 1.0, 1.0]
    assert det.states()[2] == "locked"


def test_fast_gains_detect_a_lock_within_5_ms():
    """The latency is the observer's bandwidth: k1 = 800, k2 = 400 (Euler) take ≤ 5 ms."""
    theta, u = _lock_case()
    det, _ = run_detector(theta, u, **CONFIGS["fast"])
    (ev,) = det.events
    assert ev.joint == 3 and ev.kind == "locked"
    assert 0.0 < ev.detected_s - LOCK_T <= 0.005 + 1e-9


@pytest.mark.parametrize("noise", [0.0, 1e-5])
def test_no_false_alarm_in_a_healthy_run(noise):
    """20 s at 1 kHz, all joints healthy, commands crossing zero: no event (σ_θ = 0, 1e-5 rad)."""
    t = np.arange(0, 20.0, DT)
    u = commands(t, 6)
    theta = integrate(u, np.ones(6))
    det, sig = run_detector(theta, u, noise=noise, seed=11, record=True)
    assert det.events == ()
    assert sig is not None
    if noise == 0.0:
        assert np.abs(sig - 1.0).max() < 1e-9  # rounding of the measured differences only
    else:  # the estimate wanders but stays far from the degrade level 0.8 on average
        assert abs(np.median(sig) - 1.0) < 0.01


@pytest.mark.parametrize("noise", [0.0, 1e-5])
def test_degradation_is_reported_with_its_effectiveness(noise):
    """A joint following 40 % of its command from 2 s: one 'degraded' event, σ within ±0.05."""
    t = np.arange(0, 4.0, DT)
    u = commands(t, 4, offset=0.03)
    sigma = np.ones((len(t), 4))
    sigma[t >= 2.0, 1] = 0.4
    theta = integrate(u, sigma)
    det, _ = run_detector(theta, u, noise=noise, seed=3)
    (ev,) = det.events
    assert (ev.joint, ev.kind) == (2, "degraded")
    assert abs(ev.effectiveness - 0.4) < 0.05
    assert 2.0 < ev.detected_s < 2.3  # persistence 0.1 s of excited samples, + the transient
    assert abs(det.speed_scale()[1] - 0.4) < 0.05 and not det.locked_mask().any()


def test_degraded_joint_recovers():
    """σ = 0.5 on [1, 2.5) s, then 1: 'degraded' then 'recovered' (hysteresis 0.8 / 0.9)."""
    t = np.arange(0, 4.0, DT)
    u = commands(t, 2, offset=0.04)
    sigma = np.ones((len(t), 2))
    sigma[(t >= 1.0) & (t < 2.5), 0] = 0.5
    theta = integrate(u, sigma)
    det, _ = run_detector(theta, u)
    kinds = [(e.joint, e.kind) for e in det.events]
    assert kinds == [(1, "degraded"), (1, "recovered")]
    deg, rec = det.events
    assert abs(deg.effectiveness - 0.5) < 0.05
    assert 2.5 < rec.detected_s < 2.5 + 0.05  # σ̂ > 0.9 after ≈ 14 ms, + 20 ms persistence
    assert rec.effectiveness == 1.0 and det.states() == ("healthy", "healthy")


def test_locked_joint_recovery_is_found_by_probing():
    """Closed loop as it will be: a joint believed locked is commanded 0 plus the detector's
    probes; the joint frees itself at 3.3 s and the next probe reports it recovered."""
    n, T = 3, 5.0
    obs = JointStateObserver(n, DT)
    det = FaultDetector(obs)
    theta = np.zeros(n)
    det.reset(theta, t0=0.0)
    steps = round(T / DT)
    base = commands(np.arange(steps) * DT, n, offset=0.03)
    for k in range(steps):
        t = k * DT
        cmd = base[k].copy()
        cmd[det.locked_mask()] = 0.0  # what the controller does for a locked joint (A θ̇ = 0)
        cmd += det.probe_command(t)
        sigma = np.ones(n)
        if 1.0 <= t < 3.3:
            sigma[1] = 0.0
        theta = theta + DT * sigma * cmd
        det.update(theta, cmd, t=t + DT)
    kinds = [(e.joint, e.kind) for e in det.events]
    assert kinds == [(2, "locked"), (2, "recovered")]
    locked, recovered = det.events
    assert locked.detected_s - 1.0 <= PAPER_LATENCY
    # probes at detection + 1 s, + 2 s (joint still locked: no effect), + 3 s (recovered)
    first_free_probe = locked.detected_s + 3.0
    assert first_free_probe <= recovered.detected_s <= first_free_probe + 0.05
    assert not det.locked_mask().any() and not det.probe_command(recovered.detected_s).any()


def test_probe_pattern():
    """Probes: only for locked joints, from probe_period after detection, +v then −v."""
    theta, u = _lock_case(n=3, joint=1, T=12.05)
    det, _ = run_detector(theta, u)
    (ev,) = det.events
    t_det = ev.detected_s
    v = det.probe_speed
    assert v == pytest.approx(0.01)  # max(0.01, 3 · min_command)
    assert not det.probe_command(t_det + 0.5).any()
    assert det.probe_command(t_det + 1.01).tolist() == [v, 0.0, 0.0]
    assert det.probe_command(t_det + 1.07).tolist() == [-v, 0.0, 0.0]
    assert not det.probe_command(t_det + 1.2).any()
    assert det.probe_command(t_det + 2.02).tolist() == [v, 0.0, 0.0]


def test_event_record():
    ev = DetectionEvent(joint=3, onset_s=None, detected_s=12.018, kind="locked", effectiveness=0.0)
    assert ev.latency_s is None
    ev2 = ev.with_onset(12.0)
    assert ev2.latency_s == pytest.approx(0.018, abs=1e-12)
    assert ev2.describe() == "θ3 locked at 12.018 s, 18.0 ms after onset"
    with pytest.raises(ConfigError, match="event.joint"):
        DetectionEvent(joint=0, onset_s=None, detected_s=1.0, kind="locked", effectiveness=0.0)
    with pytest.raises(ConfigError, match="event.kind"):
        DetectionEvent(
            joint=1,
            onset_s=None,
            detected_s=1.0,
            kind="stuck",  # type: ignore
            effectiveness=0.0,
        )


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_joints": 0}, "observer.n_joints"),
        ({"n_joints": 2.5}, "observer.n_joints"),
        ({"dt": 0.0}, "observer.dt"),
        ({"dt": math.nan}, "observer.dt"),
        ({"mu3": -1.0}, "observer.mu3"),
        ({"mu3": 2000.0}, r"observer.mu3 \* dt"),
        ({"k1": 0.0}, "observer.k1"),
        ({"k2": math.inf}, "observer.k2"),
        ({"k1": 800.0, "k2": 400.0}, "unstable"),
        ({"order": 3}, "observer.order"),
        ({"noise_std": -1e-5}, "observer.noise_std"),
        ({"min_command": 0.0}, "observer.min_command"),
        ({"sigma_bounds": (0.0, 0.5)}, "observer.sigma_bounds"),
        ({"sigma_bounds": "ab"}, "observer.sigma_bounds"),
    ],
)
def test_observer_arguments_are_validated(kwargs, match):
    args = {"n_joints": 6, "dt": DT, **kwargs}
    with pytest.raises(ConfigError, match=match) as info:
        JointStateObserver(**args)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"lock_level": 0.5}, "lock_level < lock_release"),
        ({"recover_level": 0.7}, "lock_level < lock_release"),
        ({"lock_persistence": 0.0}, "detector.lock_persistence"),
        ({"probe_speed": -0.1}, "detector.probe_speed"),
        ({"probe_duration": 2.0}, "detector.probe_duration"),
    ],
)
def test_detector_arguments_are_validated(kwargs, match):
    with pytest.raises(ConfigError, match=match) as info:
        FaultDetector(JointStateObserver(6, DT), **kwargs)
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="detector.observer"):
        FaultDetector("observer")  # type: ignore[arg-type]


def test_measurements_are_checked():
    obs = JointStateObserver(3, DT)
    obs.reset(np.zeros(3))
    with pytest.raises(MeasurementError, match=r"theta_measured must have shape \(3,\)"):
        obs.update(np.zeros(4), np.zeros(3))
    with pytest.raises(MeasurementError, match="command_previous must be finite"):
        obs.update(np.zeros(3), np.array([0.0, math.nan, 0.0]))
    with pytest.raises(MeasurementError, match="theta0 must be finite"):
        obs.reset(np.array([0.0, math.inf, 0.0]))
    # a non-finite measurement is rejected, the estimate held, the differences restarted
    u = np.array([0.1, 0.1, 0.1])
    obs.reset(np.zeros(3))
    th = np.zeros(3)
    for _ in range(10):
        th = th + DT * u
        obs.update(th, u)
    before = obs.sigma_hat.copy()
    np.testing.assert_array_equal(obs.update(np.full(3, math.nan), u), before)
    assert obs.rejected_measurements == 1 and not obs.excited.any()
    th = th + 5 * DT * u  # the robot moved meanwhile: no spurious velocity is seen
    obs.update(th, u)
    th = th + DT * u
    np.testing.assert_array_equal(obs.update(th, u), before)
    assert obs.excited.all()


# --------------------------------------------------------------------------- end to end


def closed_loop_lock_run(lock_t: float = LOCK_T, joint: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """The real loop of ``dmfftc.simulate`` (paper-A settings, Eq. (67) with r = 0.02 m,
    Sec. VI-H) with θ``joint`` locking at ``lock_t`` in the plant only: the controller is
    never told. Returns the measured joint angles (N+1, n) and the commands (N+1, n),
    ``command[k]`` applied over ``[t_k, t_{k+1})``."""
    cfg = PAPER_SCENARIOS["paper-A"]()
    cfg = dataclasses.replace(cfg, trajectory=Paper67(r=0.02, T_d=20.0))
    robot = cfg.robot
    plant = KinematicPlant(robot, cfg.integrator)
    n, m = plant.n_joints, plant.task_dim
    N = cfg.steps
    meas = plant.reset(np.array(cfg.theta0))
    J0, meas = motor_babbling(
        plant,
        meas,
        cfg.dt,
        cfg.estimator.babble_step,
        np.array(robot.velocity_limit),
        cfg.estimator.babble_scheme,
    )
    traj = cfg.trajectory.anchored(meas.position)
    controller = build_controller(cfg, n, m)
    controller.reset(meas, J0)
    free = np.zeros(n, dtype=bool)
    lock = free.copy()
    lock[joint - 1] = True
    no_limit = np.full(n, math.inf)
    k_lock = round(lock_t / cfg.dt)
    theta = np.empty((N + 1, n))
    command = np.zeros((N + 1, n))
    for k in range(N + 1):
        theta[k] = meas.theta
        if k == N:
            break
        if k == k_lock:
            plant.set_faults(lock, no_limit)
        pd, vd = traj.evaluate(k * cfg.dt)
        command[k] = controller.step(meas, pd, vd, free, no_limit)
        meas = plant.step(command[k], cfg.dt)
    return theta, command


@pytest.fixture(scope="module")
def lock_run() -> tuple[np.ndarray, np.ndarray]:
    return closed_loop_lock_run()


def summarise(det: FaultDetector, lock_t: float = LOCK_T, joint: int = 3) -> dict[str, Any]:
    """False alarms before ``lock_t``, the detection latency of the lock, other events."""
    evs = [e.with_onset(lock_t) if e.joint == joint else e for e in det.events]
    before = [e for e in evs if e.detected_s < lock_t]
    hit = next(
        (e for e in evs if e.detected_s >= lock_t and e.joint == joint and e.kind == "locked"), None
    )
    others = [e for e in evs if e.detected_s >= lock_t and e is not hit]
    return {
        "false_alarms": before,
        "latency": None if hit is None else hit.latency_s,
        "others": others,
    }


@pytest.mark.parametrize("noise", [0.0, 1e-5])
def test_end_to_end_lock_of_theta3_is_detected(lock_run, noise):
    """Sec. VI-H: the observer, fed the commands and measured angles of the real loop,
    finds θ3 locked within 23 ms (measured 18 ms), and nothing before 12 s.

    Noise is added to the observer's input only (the loop does not depend on it)."""
    theta, command = lock_run
    det, _ = run_detector(theta, command, noise=noise, seed=1)
    s = summarise(det)
    assert s["false_alarms"] == []
    assert s["latency"] is not None and 0.0 < s["latency"] <= PAPER_LATENCY
    assert s["others"] == []
    assert det.locked_mask().tolist() == [False, False, True, False, False, False]


def test_end_to_end_high_noise_has_no_false_alarm(lock_run):
    """σ_θ = 1e-4 rad: θ3's command at 12 s (≈ 5 mrad/s) is below the noise-derived gate
    (37 mrad/s), so the lock is only seen once θ3 is driven faster (about 1.5 s later)."""
    theta, command = lock_run
    det, _ = run_detector(theta, command, noise=1e-4, seed=1)
    s = summarise(det)
    assert s["false_alarms"] == [] and s["others"] == []
    assert s["latency"] is not None and s["latency"] < 2.0


# --------------------------------------------------------------------------- the table


def latency_table(seeds: range = range(5)) -> str:
    """The table of docs/observer.md: latency and false alarms of the end-to-end run."""
    theta, command = closed_loop_lock_run()
    rows = [
        "| setting | σ_θ [rad] | gate [rad/s] | latency [ms] (min / median / max) "
        "| false alarms before 12 s | other events after |",
        "|---|---|---|---|---|---|",
    ]
    for name, cfg in CONFIGS.items():
        for noise in (0.0, 1e-5, 1e-4):
            lat, fa, other, gate = [], 0, 0, 0.0
            for seed in seeds if noise > 0 else range(1):
                det, _ = run_detector(theta, command, noise=noise, seed=seed, **cfg)
                gate = det.observer.min_command
                s = summarise(det)
                fa += len(s["false_alarms"])
                other += len(s["others"])
                lat.append(math.inf if s["latency"] is None else 1e3 * s["latency"])
            lats = np.array(lat)
            text = " / ".join(
                f"{v:.0f}" if math.isfinite(v) else "none"
                for v in (lats.min(), np.median(lats), lats.max())
            )
            runs = len(lat)
            rows.append(
                f"| {name} | {noise:g} | {gate:.2g} | {text} | {fa} in {runs} run(s) | {other} |"
            )
    return "\n".join(rows)


if __name__ == "__main__":  # pragma: no cover
    sys.stdout.write(latency_table() + "\n")


def test_the_observer_table_and_the_detector_declare_the_same_settings_and_defaults(monkeypatch):
    """ObserverConfig (the scenario's ``[observer]``) and FaultDetector's keywords agree, and a
    scenario's values reach the detector (each field set to a distinct valid value)."""
    import inspect

    from dmfftc.detector import SETTINGS
    from dmfftc.scenario.parts import ObserverConfig

    keywords = {
        name: p.default
        for name, p in inspect.signature(FaultDetector.__init__).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    }
    fields = {f.name: f.default for f in dataclasses.fields(ObserverConfig)}
    assert set(SETTINGS) == set(keywords) - {"effectiveness_tau"}
    assert set(SETTINGS) <= set(fields)
    for name in SETTINGS:
        assert fields[name] == keywords[name], name
    changed = {  # every setting away from its default, the levels still ordered
        "lock_level": 0.15, "lock_release": 0.3, "degrade_level": 0.7, "recover_level": 0.85,
        "lock_persistence": 0.004, "degrade_persistence": 0.2, "recover_persistence": 0.03,
        "probe_speed": 0.05, "probe_period": 2.0, "probe_duration": 0.2, "fast_lock": False,
        "fast_ratio": 0.3, "fast_sigmas": 5.0, "fast_samples": 2, "fast_window": 0.4,
        "confidence": 2.5, "sigma_std_max": 0.02, "release_conditioning": 0.04,
    }  # fmt: skip
    assert set(changed) == set(SETTINGS)
    passed: dict[str, Any] = {}

    class Recording(FaultDetector):
        def __init__(self, observer: JointStateObserver, **kwargs: Any) -> None:
            passed.update(kwargs)
            super().__init__(observer, **kwargs)  # and the detector accepts them

    monkeypatch.setattr("dmfftc.detector.FaultDetector", Recording)
    assert isinstance(ObserverConfig(**changed).build(6, 0.001, 0.0), Recording)
    assert passed == changed

"""Detection on noisy encoders (issue 15): the displacement test, its bound, false alarms,
every joint's lock, recovery, and the closed loop at σθ = 1e-4 rad."""

import math
from dataclasses import replace

import numpy as np
import pytest

from dmfftc import simulate
from dmfftc.detector import FaultDetector
from dmfftc.displacement import MONOTONE, DisplacementTest, lock_bound, window_sizes
from dmfftc.observer import JointStateObserver
from dmfftc.scenario import get_scenario

DT = 1e-3
NOISE = 1e-4
K = 15.0  # max(fast_sigmas, confidence / fast_ratio) with the defaults 6, 3, 0.2


def smooth_commands(steps: int, n: int, rng: np.random.Generator, jitter: float = 0.0):
    """Joint-velocity commands [rad/s] with speeds 0.05–0.2 rad/s, crossing zero, plus an
    optional white jitter (what camera noise in the feedback does to the commands)."""
    t = np.arange(steps) * DT
    amp = rng.uniform(0.05, 0.2, n)
    freq = rng.uniform(0.1, 0.4, n)
    phase = rng.uniform(0, 2 * np.pi, n)
    u = amp * np.sin(2 * np.pi * np.outer(t, freq) + phase)
    return u + jitter * rng.standard_normal(u.shape)


def feed(det: FaultDetector, theta: np.ndarray, u: np.ndarray, rng: np.random.Generator):
    """Noisy θ[k] and u[k−1] to the detector, k = 1..N."""
    meas = theta + NOISE * rng.standard_normal(theta.shape)
    det.reset(meas[0], t0=0.0)
    for k in range(1, len(theta)):
        det.update(meas[k], u[k - 1], t=k * DT)


def detector(n: int) -> FaultDetector:
    return FaultDetector(JointStateObserver(n, DT, noise_std=NOISE))


# --------------------------------------------------------------------------- the bound


def test_lock_bound_is_the_matched_filter_bound_of_a_ramp():
    """At constant speed v the centred energy of p_i = vφi, i = 0..N, is
    vφ √(N(N+1)(N+2)/12): the bound is the first N where it reaches K σθ."""
    for v in (0.2, 0.05, 0.01):
        N = 1
        while v * DT * math.sqrt(N * (N + 1) * (N + 2) / 12) < K * NOISE:
            N += 1
        assert lock_bound(np.full(2000, v), DT, NOISE) == pytest.approx(N * DT)
    # two samples: energy |D|/√2, so a single gap needs |φu| ≥ √2 K σθ
    need = math.sqrt(2) * K * NOISE / DT
    assert lock_bound(np.full(5, 1.001 * need), DT, NOISE) == pytest.approx(DT)
    assert lock_bound(np.full(1, 0.999 * need), DT, NOISE) == math.inf
    # no noise: the first commanded step is enough
    assert lock_bound(np.full(5, 1e-3), DT, 0.0) == pytest.approx(DT)


# --------------------------------------------------------------------------- the kernel


def test_displacement_scan_agrees_with_a_direct_computation():
    """The prefix-sum ring kernel against block means computed from scratch (random data
    with a lock half-way, 300 samples, every window)."""
    rng = np.random.default_rng(4)
    n, steps = 3, 300
    u = rng.uniform(-0.2, 0.3, (steps, n))
    sig = np.ones((steps, n))
    sig[150:, 1] = 0.0
    theta = np.vstack([np.zeros(n), DT * np.cumsum(sig * u, axis=0)])
    meas = theta + NOISE * rng.standard_normal(theta.shape)
    test = DisplacementTest(n, DT, NOISE, window=0.12)
    test.reset(meas[0])
    p = np.vstack([np.zeros(n), DT * np.cumsum(u, axis=0)])
    q = np.vstack([np.zeros(n), DT * np.cumsum(np.abs(u), axis=0)])
    Bs, Gs = window_sizes(test.span)
    for k in range(1, steps + 1):
        test.update(meas[k], u[k - 1])
        for i in range(n):
            lock, best, rho, span, recent = False, -1.0, math.nan, 10**9, math.nan
            for B, G in zip(Bs, Gs, strict=True):
                a = k + 1 - 2 * B - G
                if a < 0:
                    continue
                ref, end = slice(a, a + B), slice(k + 1 - B, k + 1)
                D = p[end, i].mean() - p[ref, i].mean()
                if abs(D) < max(test.min_step, 1e-4 * DT * (B + G)):
                    continue
                M = meas[end, i].mean() - meas[ref, i].mean()
                s = NOISE * math.sqrt(2 / B)
                r = M / D
                lock |= r + 3 * s / abs(D) <= 0.2 and (1 - r) * abs(D) >= 6 * s
                path = q[end, i].mean() - q[ref, i].mean()
                if abs(D) >= MONOTONE * path:
                    if s / abs(D) <= test.std_target and span > 2 * B + G:
                        span, recent = 2 * B + G, r
                    if abs(D) / s > best:
                        best, rho = abs(D) / s, r
            assert test.lock[i] == lock, (k, i)
            want = recent if span < 10**9 else rho
            if math.isfinite(want):
                assert test.rho[i] == pytest.approx(want, rel=1e-6, abs=1e-9)
    assert test.lock[1] and not test.lock[[0, 2]].any()  # the joint locked at 150


# --------------------------------------------------------------------------- false alarms


@pytest.mark.parametrize("jitter", [0.0, 0.03])
def test_no_false_alarm_in_healthy_noisy_runs(jitter):
    """12 seeded runs × 6 joints × 5 s at σθ = 1e-4 rad: no event. Tolerance: 0 alarms
    (a healthy joint passes the lock test only on a 6σ excursion). With command jitter
    of 0.03 rad/s (camera noise in the feedback) as well."""
    for seed in range(12):
        rng = np.random.default_rng(100 + seed)
        u = smooth_commands(5000, 6, rng, jitter)
        theta = np.vstack([np.zeros(6), DT * np.cumsum(u, axis=0)])
        det = detector(6)
        feed(det, theta, u, rng)
        assert det.events == (), (seed, [e.describe() for e in det.events])


# --------------------------------------------------------------------------- every joint


@pytest.mark.parametrize("joint", [1, 2, 3, 4, 5, 6])
def test_each_joint_lock_is_found_within_the_bound(joint):
    """A lock of each joint at a random instant, 5 seeds: found once, within the physical
    bound + 20 ms of the commands sent, and within 100 ms (all commanded ≥ 0.05 rad/s
    here... or slower near a zero crossing, where only the bound applies)."""
    for seed in range(5):
        rng = np.random.default_rng(10 * joint + seed)
        u = smooth_commands(3000, 6, rng)
        onset = int(rng.integers(1000, 2000))
        sig = np.ones_like(u)
        sig[onset:, joint - 1] = 0.0
        theta = np.vstack([np.zeros(6), DT * np.cumsum(sig * u, axis=0)])
        det = detector(6)
        feed(det, theta, u, rng)
        (ev,) = det.events
        assert (ev.joint, ev.kind) == (joint, "locked")
        latency = ev.detected_s - onset * DT
        bound = lock_bound(u[onset:, joint - 1], DT, NOISE)
        assert 0 < latency <= bound + 0.020 + 1e-9, (seed, latency, bound)
        if np.abs(u[onset : onset + 20, joint - 1]).min() >= 0.05:
            assert latency <= 0.100


# --------------------------------------------------------------------------- recovery


def test_recovery_under_noise_is_found_by_a_probe():
    """A joint believed locked gets only probes; it frees itself at 3.3 s and the probe
    at detection + 3 s reports it recovered within 0.1 s (its latency from 3.3 s)."""
    n, T = 3, 5.0
    rng = np.random.default_rng(7)
    det = detector(n)
    theta = np.zeros(n)
    det.reset(theta, t0=0.0)
    steps = round(T / DT)
    base = smooth_commands(steps, n, rng) + 0.1
    for k in range(steps):
        t = k * DT
        cmd = base[k].copy()
        cmd[det.locked_mask()] = 0.0
        cmd += det.probe_command(t)
        sigma = np.ones(n)
        if 1.0 <= t < 3.3:
            sigma[1] = 0.0
        theta = theta + DT * sigma * cmd
        det.update(theta + NOISE * rng.standard_normal(n), cmd, t=t + DT)
    assert [(e.joint, e.kind) for e in det.events] == [(2, "locked"), (2, "recovered")]
    locked, recovered = det.events
    probe = locked.detected_s + 3.0
    assert probe < recovered.detected_s <= probe + 0.1
    assert det.probe_speed == pytest.approx(60 * NOISE / 0.1)


# --------------------------------------------------------------------------- closed loop


def _noisy(name: str, position_noise: float = 0.0):
    cfg = get_scenario(name).with_overrides(
        detect=True, joint_noise=NOISE, position_noise=position_noise, estimator="kalman"
    )
    return replace(cfg, estimator=replace(cfg.estimator, filter_tau=0.005))


@pytest.mark.parametrize("position_noise", [0.0, 1e-4])
def test_paper_h_at_1e4_rad_finds_theta3_within_the_bound(position_noise):
    """Sec. VI-H at σθ = 1e-4 rad (and 1e-4 m of camera noise): θ3 alone, within the
    bound + 20 ms; without camera noise the path is kept (RMSE ≤ 0.05 mm)."""
    res = simulate(_noisy("paper-H", position_noise))
    (ev,) = res.detections
    assert (ev.joint, ev.kind, ev.onset_s) == (3, "locked", 12.0)
    k0 = 12000
    bound = lock_bound(res.command[k0 : k0 + round(ev.latency_s / DT), 2], DT, NOISE)
    # the bound from the commands sent until the detection (inf: found before it)
    assert not math.isfinite(bound) or ev.latency_s <= bound + 0.020
    if position_noise == 0.0:
        assert ev.latency_s <= 0.1 and res.rmse_mm <= 0.05


@pytest.mark.parametrize(
    ("name", "locks"),
    [("paper-E", {(3, 10.0), (4, 20.0), (5, 20.0)}), ("paper-G", {(3, 8.0), (4, 12.0)})],
)
def test_transitions_at_1e4_rad_keep_the_path(name, locks):
    """Sec. VI-E/G at σθ = 1e-4 rad with --detect: every lock found within 100 ms, θ3's
    recovery seen by a probe or its belief released when the next locks need it, no
    other event, and the path kept (RMSE ≤ 0.05 mm; the Kalman estimator's floor with
    the faults told is ≈ 0.03 mm)."""
    res = simulate(_noisy(name))
    assert {(e.joint, e.onset_s) for e in res.detections if e.kind == "locked"} == locks
    others = [(e.joint, e.kind) for e in res.detections if e.kind != "locked"]
    assert others in ([(3, "recovered")], [(3, "released")])
    assert all(e.latency_s is not None and e.latency_s <= 0.1 for e in res.detections)
    assert res.rmse_mm <= 0.05

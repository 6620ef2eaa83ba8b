"""The pruned displacement scan gives the full scan's outputs bit for bit.

``DisplacementTest.update`` runs :func:`~dmfftc.displacement_prune.displacement_scan_pruned`;
after every sample the reference :func:`~dmfftc.displacement.displacement_scan` is run on
the same rings and must give the same ``lock``, ``rho`` and ``rho_std`` (exact equality,
NaN where NaN). Sequences: random piecewise joint conditions (healthy, locked, degraded,
reversing, idle, probing), restarts and non-finite samples, with and without encoder
noise; and a recorded detected run of the noisy campaign.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dmfftc.displacement import DisplacementTest, displacement_scan


def _reference(test: DisplacementTest) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = test.n
    lock, rho, std = np.zeros(n, bool), np.full(n, math.nan), np.full(n, math.inf)
    displacement_scan(test._CE, test._CP, test._CQ, test._k, test._first, test._Bs, test._Gs,
                      test.noise_std, test.sigmas, test.ratio, test.conf, test.belief,
                      test.min_step, test.min_speed * test.dt, test.std_target, lock, rho,
                      std)  # fmt: skip
    return lock, rho, std


def _same(test: DisplacementTest) -> int:
    """Assert the pruned outputs equal the full scan's; return the number of locks."""
    lock, rho, std = _reference(test)
    np.testing.assert_array_equal(test.lock, lock)
    np.testing.assert_array_equal(test.rho, rho)  # NaN == NaN here, bits otherwise
    np.testing.assert_array_equal(test.rho_std, std)
    return int(lock.sum())


def _random_run(seed: int, noise: float, steps: int, window: float = 0.12) -> tuple[int, int]:
    rng = np.random.default_rng(seed)
    n, dt = 4, 0.001
    test = DisplacementTest(n, dt, noise, window=window)
    theta = rng.uniform(-1, 1, n)
    gain = np.ones(n)
    speed = rng.uniform(-0.5, 0.5, n)
    locks = checked = 0
    for k in range(steps):
        if rng.random() < 0.01:  # a new condition of one joint
            i = int(rng.integers(n))
            kind = rng.integers(6)
            gain[i] = (1.0, 0.0, 0.5, 0.1, 1.0, 0.0)[kind]
            slow = rng.choice([-1, 1]) * 10 ** rng.uniform(-5, -3)  # near the thresholds
            speed[i] = (rng.uniform(-0.5, 0.5), slow, 0.3, slow, 0.0, 0.0)[kind]
        if rng.random() < 0.005:  # the detector's belief changes: restart the windows
            i = int(rng.integers(n))
            test.belief[i] = float(rng.choice([1.0, 0.5, 0.0]))
            test.restart(i)
        u = speed * np.sign(np.sin(0.02 * k + np.arange(n)))  # reverses now and then
        u[speed == 0.0] = 0.0
        probe = (k % 97) < 6
        u = np.where((speed == 0.0) & probe, 0.05 * (1 - 2 * ((k % 97) >= 3)), u)
        theta = theta + dt * gain * u
        sample = theta + noise * rng.standard_normal(n)
        if rng.random() < 0.002:
            sample = sample.copy()
            sample[0] = math.nan
        test.update(sample, u)
        if np.isfinite(sample).all():
            locks += _same(test)
            checked += 1
    return locks, checked


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("noise", [0.0, 1e-5])
def test_pruned_scan_equals_full_scan_on_random_sequences(seed: int, noise: float) -> None:
    locks, checked = _random_run(seed, noise, 4000)
    assert checked > 3900
    assert locks > 0  # the sequences do contain locks (the test is not vacuous)


def test_pruned_scan_equals_full_scan_on_random_sequences_at_1e4_rad() -> None:
    """At 1e-4 rad, the detector's own 0.5 s windows (262: the monotone-run bound prunes
    most of the lock search); a sequence may hold no lock there, the four together do."""
    runs = [_random_run(seed, 1e-4, 4000, window=0.5) for seed in range(4)]
    assert all(checked > 3900 for _, checked in runs)
    assert sum(locks for locks, _ in runs) > 0


@pytest.mark.parametrize(("noise", "encoders"), [(0.0, 0.0), (1e-4, 0.0), (1e-4, 1e-4)])
def test_pruned_scan_equals_full_scan_on_a_recorded_detected_run(
    noise: float, encoders: float
) -> None:
    """paper-B with θ3 locked and found online (its probes at 1 s and 2 s), replayed: on
    ideal encoders, with camera noise, and on 1e-4 rad encoder noise (the measured angles;
    the monotone-run bound prunes the lock search there)."""
    from dmfftc.scenario import get_scenario
    from dmfftc.simulation import simulate

    cfg = get_scenario("paper-B").with_overrides(duration=2.5)
    cfg = dataclasses.replace(cfg, detect=True, seed=3)
    sensors = dataclasses.replace(cfg.sensors, position_noise=noise, joint_noise=encoders)
    res = simulate(dataclasses.replace(cfg, sensors=sensors))
    assert any(e.kind == "locked" and e.joint == 3 for e in res.detections)
    n = res.theta.shape[1]
    test = DisplacementTest(n, cfg.dt, encoders, min_speed=1e-4)
    events = sorted(res.detections, key=lambda e: e.detected_s)
    locks = rated = 0
    for k in range(res.theta.shape[0]):
        for e in events:  # the detector's belief changes: its window restarts
            if round(e.detected_s / cfg.dt) == k:
                test.belief[e.joint - 1] = 0.0 if e.kind == "locked" else 1.0
                test.restart(e.joint - 1)
        test.update(res.theta_measured[k], res.command[k - 1] if k > 0 else np.zeros(n))
        locks += _same(test)
        rated += int(np.isfinite(test.rho).sum())
    # locks flagged sample by sample; on noisy encoders the detector's verdict came from the
    # ratio's zone instead, and the ratio windows are found (the pruning starts after them)
    assert locks > 0 if encoders == 0.0 else rated > n * res.theta.shape[0] // 2


@pytest.mark.parametrize("speed", [1.01e-4, 1.5e-4, 3e-4])
def test_a_slow_lock_is_flagged_at_its_first_sample(speed: float) -> None:
    """A joint commanded just above the tested speed locks: flagged at once, as in the full scan.

    The residual then varies by one commanded step, ≈ T = min_speed·φ: the pruning bound
    (range of e below T / 2) must not hide it.
    """
    n, dt = 2, 0.001
    test = DisplacementTest(n, dt, 0.0, window=0.12)
    theta = np.zeros(n)
    u = np.array([speed, 0.3])
    flagged = []
    for k in range(300):
        moved = u if k < 200 else np.array([0.0, u[1]])  # joint 1 locked from sample 200 on
        theta = theta + dt * moved
        test.update(theta, u)
        _same(test)
        flagged.append(bool(test.lock[0]))
    assert not any(flagged[:200])
    assert flagged[200]  # the first sample that should have moved and did not

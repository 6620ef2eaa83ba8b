"""detect = true in the compiled loop: the same arrays, beliefs and events as the readable loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dmfftc.batch import simulate_many
from dmfftc.engine import simulate_fast, supports
from dmfftc.faults import Fault
from dmfftc.scenario import get_scenario
from dmfftc.simulation import simulate

TOL = 1e-9
SERIES = ("theta", "command", "r_e", "J_est", "residual", "sigma_hat", "y_tilde", "lambda_tilde")


def _assert_same(fast, ref) -> None:  # type: ignore[no-untyped-def]
    for name in (*SERIES, "theta_measured", "r_measured"):
        a, b = getattr(fast, name), getattr(ref, name)
        assert a.shape == b.shape, name
        assert float(np.max(np.abs(a - b))) <= TOL, name
    np.testing.assert_array_equal(fast.believed_locked, ref.believed_locked)
    assert fast.detections == ref.detections
    assert fast.status == ref.status and fast.health == ref.health


def _paper_b(duration: float, noise: float = 0.0):  # type: ignore[no-untyped-def]
    cfg = get_scenario("paper-B").with_overrides(duration=duration)
    cfg = replace(cfg, sensors=replace(cfg.sensors, position_noise=noise), detect=True, seed=3)
    return cfg.with_overrides(estimator="auto")


@pytest.mark.parametrize("noise", [0.0, 1e-4])
def test_paper_b_with_the_lock_found_online_equals_the_readable_loop(noise: float) -> None:
    """θ3 locked from the start, found by the lock test; 2.5 s: the probes at 1 s and 2 s."""
    cfg = _paper_b(2.5, noise)
    assert supports(cfg)
    fast, ref = simulate_fast(cfg), simulate(cfg)
    _assert_same(fast, ref)
    kinds = [(e.joint, e.kind) for e in ref.detections]
    assert kinds[0] == (3, "locked")
    assert ref.believed_locked[-1, 2] and not ref.believed_locked[0].any()
    # the probes of the believed-locked joint are in the commands (and move nothing)
    assert np.abs(fast.command[:, 2]).max() > 0.0
    assert np.ptp(fast.theta[:, 2]) == 0.0


def test_a_lock_mid_run_and_a_degraded_joint_equal_the_readable_loop() -> None:
    base = get_scenario("paper-A").with_overrides(detect=True, duration=2.0)
    lock = replace(base, faults=(Fault("lock", (3,), 0.8),))
    degrade = replace(base, faults=(Fault("degrade", (3,), 0.5, effectiveness=0.4),))
    for cfg, kind in ((lock, "locked"), (degrade, "degraded")):
        fast, ref = simulate_fast(cfg), simulate(cfg)
        _assert_same(fast, ref)
        assert any(e.kind == kind and e.joint == 3 for e in ref.detections), kind


def test_detected_episodes_in_one_parallel_call_equal_the_readable_runs() -> None:
    cfgs = [_paper_b(0.5, 1e-4), replace(_paper_b(0.5), seed=5)]
    for fast, cfg in zip(simulate_many(cfgs), cfgs, strict=True):
        _assert_same(fast, simulate(cfg))


def _encoders(cfg, joint_noise: float = 1e-4, **observer):  # type: ignore[no-untyped-def]
    """``cfg`` on noisy encoders (σθ [rad]), the observer's settings replaced by ``observer``."""
    cfg = replace(cfg, sensors=replace(cfg.sensors, joint_noise=joint_noise))
    return replace(cfg, observer=replace(cfg.observer, **observer)) if observer else cfg


@pytest.mark.parametrize("camera", [0.0, 1e-4])
def test_a_lock_found_on_noisy_encoders_equals_the_readable_loop(camera: float) -> None:
    """σθ = 1e-4 rad: the displacement ratio's zones decide (not σ̂); θ3 locked from the
    start is found, alone, and the compiled loop gives the readable loop's run (1e-9)."""
    cfg = _encoders(_paper_b(1.5, camera))
    assert supports(cfg)
    fast, ref = simulate_fast(cfg), simulate(cfg)
    _assert_same(fast, ref)
    assert [(e.joint, e.kind) for e in ref.detections][:1] == [(3, "locked")]


def test_a_degraded_joint_on_noisy_encoders_equals_the_readable_loop() -> None:
    """θ3 at effectiveness 0.4 from 0.5 s: a degraded verdict from ρ̂'s confidence interval
    (``FaultDetector._window_zone``), with its effectiveness estimate, as the readable loop."""
    base = get_scenario("paper-A").with_overrides(detect=True, duration=2.0)
    cfg = _encoders(replace(base, faults=(Fault("degrade", (3,), 0.5, effectiveness=0.4),)))
    fast, ref = simulate_fast(cfg), simulate(cfg)
    _assert_same(fast, ref)
    assert any(e.kind == "degraded" and e.joint == 3 for e in ref.detections)


def test_the_conditioning_release_on_noisy_encoders_equals_the_readable_loop() -> None:
    """``settle``'s release of old beliefs on a poorly conditioned free Ĵ (σθ > 0 only):
    with ``release_conditioning`` 0.9 every lock set is poor, so θ3's belief (locked at
    0 s) is given up when θ4's lock (at 1.5 s) changes the set, and found again."""
    base = get_scenario("paper-A").with_overrides(detect=True, duration=3.0)
    faults = (Fault("lock", (3,), 0.0), Fault("lock", (4,), 1.5))
    cfg = _encoders(replace(base, faults=faults), release_conditioning=0.9)
    fast, ref = simulate_fast(cfg), simulate(cfg)
    _assert_same(fast, ref)
    assert (3, "released") in [(e.joint, e.kind) for e in ref.detections]

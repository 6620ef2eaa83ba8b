"""detect = true in the compiled loop: the same arrays, beliefs and events as the readable loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dmfftc.batch import simulate_many
from dmfftc.engine import simulate_fast, supports, unsupported_reason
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


def test_detect_with_encoder_noise_is_left_to_the_readable_loop() -> None:
    cfg = replace(_paper_b(0.1), sensors=replace(_paper_b(0.1).sensors, joint_noise=1e-4))
    assert not supports(cfg)
    reason = unsupported_reason(cfg)
    assert reason is not None and "readable" in reason

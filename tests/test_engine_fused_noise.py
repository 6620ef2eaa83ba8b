"""The fused filter on encoder noise (Eq. (F0)) and its revolute chain in the fast engine.

The kernel against the numpy reading of Eq. (F0) it replaced, and the compiled loop against
the readable one on encoder noise, with camera noise (the revolute chain by default, and
unstructured), late frames, the Hessian state, the params' own ``joint_noise`` and a lock.
Timing is never asserted here.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from compare_runs import assert_same_runs
from dmfftc import get_scenario
from dmfftc.engine import simulate_fast, unsupported_reason
from dmfftc.errors import MeasurementError
from dmfftc.estimator.joint_filter import JOINT_FLOOR, JOINT_GATE, JointAngleFilter
from dmfftc.scenario.config import ScenarioConfig
from dmfftc.simulation import simulate


def _numpy_step(
    theta_hat: np.ndarray, var: np.ndarray, theta: np.ndarray, move: np.ndarray | None,
    theta_var: float, slip: float,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Eq. (F0) as numpy expressions (the class's code before the kernel)."""
    theta_hat, var = theta_hat.copy(), var.copy()
    if theta_var == 0.0 or move is None:
        return theta.copy(), np.full(theta.shape, theta_var)
    theta_hat += move
    var += (slip * move) ** 2 + JOINT_FLOOR * theta_var
    nu = theta - theta_hat
    s = var + theta_var
    jump = nu * nu > JOINT_GATE**2 * s
    if jump.any():
        var[jump] = np.maximum(var[jump], nu[jump] ** 2)
        s = var + theta_var
    k = var / s
    theta_hat += k * nu
    var *= 1.0 - k
    return theta_hat, var


@pytest.mark.parametrize("theta_var", [0.0, 1e-8, 1e-6])
def test_the_joint_filter_kernel_gives_the_numpy_formulas_bits(theta_var: float) -> None:
    rng = np.random.default_rng(11)
    n, slip = 7, 0.02
    filt = JointAngleFilter(theta_var, slip)
    truth = rng.normal(size=n)
    filt.reset(truth + np.sqrt(theta_var) * rng.normal(size=n))
    ref_hat, ref_var = filt.theta.copy(), filt.var.copy()
    jumps = 0
    for k in range(400):
        move = None if k % 37 == 0 else 1e-3 * rng.normal(size=n)
        actual = np.zeros(n) if move is None else move.copy()
        if k % 50 == 25 and move is not None:  # a joint that did not follow a move of 20 σθ:
            move[k % n] = 20.0 * np.sqrt(theta_var) + 1e-3  # the gate re-anchors θ̂
            actual[k % n] = 0.0
        truth = truth + actual
        reading = truth + np.sqrt(theta_var) * rng.normal(size=n)
        if move is not None and theta_var > 0:
            nu = reading - (ref_hat + move)
            var = ref_var + (slip * move) ** 2 + JOINT_FLOOR * theta_var
            jumps += int(np.any(nu * nu > JOINT_GATE**2 * (var + theta_var)))
        ref_hat, ref_var = _numpy_step(ref_hat, ref_var, reading, move, theta_var, slip)
        out = filt.step(reading, move)
        np.testing.assert_array_equal(out, ref_hat)
        np.testing.assert_array_equal(filt.var, ref_var)
    assert filt.mean_var == pytest.approx(float(ref_var.mean()), rel=1e-15, abs=0.0)
    if theta_var > 0:
        assert jumps > 0  # the gate's branch was exercised


def test_the_joint_filter_refuses_a_reading_of_another_shape() -> None:
    """The kernel does not check bounds: the class refuses before it (n = 3 here)."""
    filt = JointAngleFilter(1e-8, 0.02)
    filt.reset(np.zeros(3))
    for theta, move in ((np.zeros(4), np.zeros(3)), (np.zeros(3), np.zeros(2))):
        with pytest.raises(MeasurementError, match="shape"):
            filt.step(theta, move)
    np.testing.assert_array_equal(filt.theta, np.zeros(3))  # nothing was written


def _noisy(duration: float = 2.0, scenario: str = "paper-B", **sensors: float) -> ScenarioConfig:
    base = get_scenario(scenario).with_overrides(duration=duration, estimator="fused")
    return replace(base, sensors=replace(base.sensors, **sensors), seed=4)


def _with(cfg: ScenarioConfig, **params: float) -> ScenarioConfig:
    est = replace(cfg.estimator, params={**cfg.estimator.params, **params})
    return replace(cfg, estimator=est)


def _early_faults(cfg: ScenarioConfig, scale: float = 0.1) -> ScenarioConfig:
    faults = tuple(replace(f, start=f.start * scale, end=f.end * scale) for f in cfg.faults)
    return replace(cfg, faults=faults)


CASES = {
    "encoders": lambda: _noisy(joint_noise=1e-4),
    # both noises: the default structure is the revolute chain's (Eqs. (F8)–(F10))
    "encoders+camera": lambda: _noisy(joint_noise=1e-4, position_noise=1e-4),
    "encoders+camera-unstructured": lambda: _with(
        _noisy(joint_noise=1e-4, position_noise=1e-4), structure="none"
    ),
    # frames at 100 Hz, 20 ms late: the ring's replays with filtered increments (revolute)
    "late-frames": lambda: _noisy(
        joint_noise=1e-4, position_noise=1e-4, camera_rate=100.0, camera_latency=0.02
    ),
    # the revolute chain on a noise-free encoder and camera noise (given, not the default)
    "revolute-camera": lambda: _with(_noisy(position_noise=1e-4), structure="revolute"),
    # track = "frame" (Eq. (F7)) on a slow, late camera: the offset carried through replays
    "frame": lambda: _with(
        _noisy(position_noise=1e-4, camera_rate=30.0, camera_latency=0.02),
        track="frame",  # type: ignore[arg-type]
        frame_weight=0.5,
    ),
    "frame-both-noises": lambda: _with(
        _noisy(joint_noise=1e-4, position_noise=1e-4),
        track="frame",  # type: ignore[arg-type]
    ),
    # the dense covariance with the Hessian state (Eqs. (F1h), (F2h))
    "hessian": lambda: _with(
        _noisy(joint_noise=1e-4, position_noise=1e-4), hessian=0.03, drift_rate=0.0
    ),
    # the params' own joint_noise on ideal sensors: the filter believes the encoders noisy
    "params": lambda: _with(_noisy(), joint_noise=1e-4),
    # θ3 locked at 1 s, θ3 free and θ4, θ5 locked at 2 s: pauses for the rank checks
    "locks": lambda: _early_faults(_noisy(duration=3.0, scenario="paper-E", joint_noise=1e-4)),
}


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("case", sorted(CASES))
def test_encoder_noise_under_the_fused_filter_runs_compiled_and_equals_the_readable_loop(
    case: str,
) -> None:
    cfg = CASES[case]()
    assert unsupported_reason(cfg) is None
    fast, readable = simulate_fast(cfg), simulate(cfg)
    assert_same_runs(fast, readable)
    assert fast.status == "ok", fast.reason


def test_every_fused_option_runs_compiled_detect_on_encoder_noise_too() -> None:
    cfg = _noisy(joint_noise=1e-4, position_noise=1e-4)
    for params in ({}, {"track": "frame"}, {"structure": "none"}, {"hessian": 0.03}):
        assert unsupported_reason(_with(cfg, **params)) is None, params  # type: ignore[arg-type]
    assert unsupported_reason(replace(cfg, detect=True)) is None  # tests/test_engine_detect.py

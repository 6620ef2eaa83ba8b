"""The model-based baseline (Sec. VI-D) in the compiled loop: the readable loop's run.

Its controller is DMFFTC's QP on the Jacobian of a kinematic model (``ModelJacobian``:
``dh_position_jacobian`` at the measured angles), optionally in open loop (``feedback =
"model"``: the error term on the model's position). Each test runs a scenario in both
loops and requires the arrays to agree to 1e-9 (``tests/compare_runs.py``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from compare_runs import assert_same_runs
from dmfftc.engine import simulate_fast, supports, unsupported_reason
from dmfftc.faults import Fault
from dmfftc.scenario import get_scenario
from dmfftc.simulation import simulate


def _model_based(name: str = "paper-D", duration: float = 2.0, **controller):  # type: ignore[no-untyped-def]
    cfg = get_scenario(name).with_overrides(duration=duration)
    return replace(cfg, controller=replace(cfg.controller, **controller)) if controller else cfg


def _both(cfg):  # type: ignore[no-untyped-def]
    assert supports(cfg), unsupported_reason(cfg)
    fast, ref = simulate_fast(cfg), simulate(cfg)
    assert_same_runs(fast, ref, runtime=True)
    return fast, ref


@pytest.mark.parametrize("solver", ["exact", "lvi"])
def test_paper_d_on_the_biased_model_equals_the_readable_loop(solver: str) -> None:
    """θ3 locked, the Jaco2 table with Sec. VI-D's bias: the model's Jacobian, not the
    babbled one, after the first step (J_est[1] is the model's at θ_1, not J0)."""
    cfg = _model_based(solver=solver)
    fast, _ = _both(cfg)
    theta1 = fast.theta_measured[1]
    J_model = np.asarray(cfg.model.jacobian(theta1))  # type: ignore[union-attr]
    assert float(np.max(np.abs(fast.J_est[1] - J_model))) <= 1e-12
    assert float(np.max(np.abs(fast.J_est[1] - fast.J0))) > 1e-6


def test_the_open_loop_baseline_equals_the_readable_loop() -> None:
    """``feedback = "model"`` (paper-D2, θ3 and θ5 locked): the error term on f_model(θ),
    so the biased model's error stays in the path (it is larger than in closed loop)."""
    closed, _ = _both(_model_based("paper-D2"))
    open_, _ = _both(_model_based("paper-D2", feedback="model"))
    assert open_.rmse_mm > closed.rmse_mm


def test_a_lock_told_mid_run_on_noisy_sensors_equals_the_readable_loop() -> None:
    """The rank check's pause on the model's Jacobian (θ4 locked at 1 s as well), on
    1e-4 rad encoder and 1e-4 m camera noise (the model's J at the measured angles)."""
    cfg = _model_based(duration=2.0)
    cfg = replace(cfg, faults=(*cfg.faults, Fault("lock", (4,), 1.0)), seed=2)
    _both(replace(cfg, sensors=replace(cfg.sensors, joint_noise=1e-4, position_noise=1e-4)))


def test_a_lock_found_online_equals_the_readable_loop() -> None:
    """``detect = true``: the detector's settle on the model's Jacobian."""
    fast, ref = _both(replace(_model_based(duration=1.5), detect=True))
    assert [(e.joint, e.kind) for e in ref.detections][:1] == [(3, "locked")]
    assert fast.detections == ref.detections

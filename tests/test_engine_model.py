"""The baselines of Sec. VI-D in the compiled loop: the readable loop's runs.

The model-based controller is DMFFTC's QP on the Jacobian of a kinematic model
(``ModelJacobian``: ``dh_position_jacobian`` at the measured angles), optionally in open
loop (``feedback = "model"``: the error term on the model's position); the pseudoinverse
baseline replaces the QP by the damped pseudoinverse of the free columns, saturated
(``pinv_kernel``, checked here against numpy). Each run test runs a scenario in both loops
and requires the arrays to agree to 1e-9 (``tests/compare_runs.py``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from compare_runs import assert_same_runs
from dmfftc.engine import simulate_fast, supports, unsupported_reason
from dmfftc.faults import Fault
from dmfftc.pseudoinverse import pinv_kernel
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


@pytest.mark.parametrize("damping", [0.0, 0.01])
def test_the_pseudoinverse_baseline_equals_the_readable_loop(damping: float) -> None:
    """paper-D2 (θ3, θ5 locked) on the biased model: the same run compiled, the locked
    joints at zero and every command inside ξ± (the saturation)."""
    fast, _ = _both(_model_based("paper-D2", kind="pseudoinverse", damping=damping))
    assert not fast.command[:, [2, 4]].any()


def test_pinv_kernel_is_the_damped_pseudoinverse_saturated() -> None:
    """Against numpy's formulas (1e-12): J_Fᵀ(J_F J_Fᵀ + λ²I)⁻¹d, the SVD pseudoinverse
    when J_F J_Fᵀ is singular (λ = 0, two equal free columns of a 2-row task), the
    saturation and the residual ‖J x − d‖."""
    rng = np.random.default_rng(4)
    n, m = 7, 3
    for trial in range(20):
        J = rng.standard_normal((m, n))
        locked = rng.random(n) < 0.3
        damping = 0.0 if trial % 2 else 0.05
        lim = rng.uniform(0.2, 2.0, n)
        C = np.vstack([J, np.eye(n)[locked]])
        d = np.concatenate([rng.standard_normal(m), np.zeros(int(locked.sum()))])
        x = np.empty(n)
        res = pinv_kernel(C, d, -lim, lim, locked, damping, m, x)
        Jf = J[:, ~locked]
        want = np.zeros(n)
        H = Jf @ Jf.T + damping**2 * np.eye(m)
        want[~locked] = Jf.T @ np.linalg.solve(H, d[:m])
        want = np.clip(want, -lim, lim)
        assert float(np.max(np.abs(x - want))) <= 1e-12
        assert res == pytest.approx(np.linalg.norm(J @ want - d[:m]), abs=1e-12)
    J = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 0.0]])  # rank 1: J Jᵀ singular
    x = np.empty(3)
    pinv_kernel(J, np.array([0.4, 0.2]), -np.ones(3), np.ones(3), np.zeros(3, bool), 0.0, 2, x)
    np.testing.assert_allclose(x, np.linalg.pinv(J) @ np.array([0.4, 0.2]), atol=1e-12)


def test_settings_a_baseline_ignores_do_not_send_it_to_the_readable_loop() -> None:
    """The baselines use their model's Jacobian (not ``[estimator]``) and the pseudoinverse
    solves no QP (not ``controller.solver``): a prefilter before ``fused`` or a qpsolvers
    backend, which the compiled loop does not run, leave them compiled, and the run is the
    readable loop's."""
    base = _model_based(duration=0.5)
    fused = base.with_overrides(estimator="fused")
    prefiltered = replace(fused, estimator=replace(fused.estimator, filter_tau=0.005))
    assert unsupported_reason(prefiltered.with_overrides(controller="model-free")) is not None
    _both(prefiltered)
    pinv = _model_based(duration=0.5, kind="pseudoinverse")
    _both(pinv.with_overrides(solver="qpsolvers:daqp"))
    free = pinv.with_overrides(controller="model-free", solver="qpsolvers:daqp")
    assert unsupported_reason(free) is not None

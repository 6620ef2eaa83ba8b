"""Build the QP controller core of the runtime from its settings (no plant, no path)."""

from __future__ import annotations

from typing import Any

from dmfftc.controller import DMFFTCController, PseudoinverseController
from dmfftc.estimator import make_estimator
from dmfftc.estimator.filtered import FilteredEstimator
from dmfftc.estimator.model import ModelJacobian
from dmfftc.runtime.config import JointLimits
from dmfftc.scenario.parts import ControllerConfig, EstimatorConfig
from dmfftc.solver import make_solver

__all__ = ["build_core", "config_warnings"]

#: Estimators that difference raw samples (a warning when sensor noise is declared).
DIFFERENCING = ("ds1", "ds2", "broyden")


def build_core(
    limits: JointLimits,
    dt: float,
    task_dim: int,
    controller: ControllerConfig,
    estimator: EstimatorConfig,
    model: Any = None,
) -> DMFFTCController:
    """The DMFFTC controller (solver and estimator by name) for ``limits``.

    The model-free controller is given the robot's datasheet limits only; the model-based
    baselines (``controller.kind`` ≠ ``model-free``) need ``model``, a
    :class:`~dmfftc.robot.DHRobot` (the kinematic model they are given).
    """
    common: dict[str, Any] = dict(
        n_joints=limits.n,
        task_dim=task_dim,
        dt=dt,
        mu1=controller.mu1,
        beta=controller.beta,
        joint_lower=limits.lower,
        joint_upper=limits.upper,
        velocity_limit=limits.velocity,
    )
    if controller.kind == "model-free":
        est = make_estimator(estimator.kind, dt, **estimator.options())
        if estimator.filter_tau > 0:
            est = FilteredEstimator(est, dt, estimator.filter_tau)
        return DMFFTCController(
            solver=make_solver(controller.solver, **controller.solver_options()),
            estimator=est,
            **common,
        )
    from dmfftc.errors import ConfigError

    if model is None:
        raise ConfigError(
            f"controller.kind = {controller.kind!r} needs a kinematic model (model=DHRobot); "
            f"use kind = 'model-free' for the model-free scheme"
        )
    jac = ModelJacobian(model)
    if controller.feedback == "model":
        common["position_model"] = jac.position
    if controller.kind == "pseudoinverse":
        return PseudoinverseController(damping=controller.damping, estimator=jac, **common)
    return DMFFTCController(
        solver=make_solver(controller.solver, **controller.solver_options()),
        estimator=jac,
        **common,
    )


def config_warnings(
    estimator: EstimatorConfig, dt: float, joint_noise: float, position_noise: float
) -> list[str]:
    """Warnings about settings that are known to go badly (issue 9, point 4)."""
    out = []
    if (joint_noise > 0 or position_noise > 0) and estimator.kind in DIFFERENCING:
        out.append(
            f"estimator {estimator.kind} differences raw samples and loses the path on noisy "
            f"sensors (declared σθ = {joint_noise:g} rad, σr = {position_noise:g} m); "
            f"use a filtering estimator"
        )
    if estimator.filter_tau > 5 * dt:
        out.append(
            f"estimator.filter_tau = {estimator.filter_tau:g} s is above 5·dt = {5 * dt:g} s: "
            f"the prefilter's lag makes the loop fail on some runs; use <= {5 * dt:g} s"
        )
    return out

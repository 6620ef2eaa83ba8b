"""Build the QP controller core of the runtime from its settings (no plant, no path)."""

from __future__ import annotations

from typing import Any

from dmfftc.controller import DMFFTCController
from dmfftc.errors import ConfigError
from dmfftc.estimator import build_estimator, estimator_choice_warnings, resolve_estimator
from dmfftc.estimator.model import ModelJacobian, check_model_task
from dmfftc.objective import make_objective
from dmfftc.pseudoinverse import PseudoinverseController
from dmfftc.runtime.config import JointLimits
from dmfftc.scenario.parts import ControllerConfig, EstimatorConfig
from dmfftc.sensors import SensorConfig
from dmfftc.solver import make_solver

__all__ = ["build_core", "config_warnings"]


def build_core(
    limits: JointLimits,
    dt: float,
    task_dim: int,
    controller: ControllerConfig,
    estimator: EstimatorConfig,
    model: Any = None,
    sensors: SensorConfig | None = None,
) -> DMFFTCController:
    """The DMFFTC controller (solver and estimator by name) for ``limits``.

    The model-free controller is given the robot's datasheet limits only, and its
    estimator is resolved against the declared ``sensors``
    (:func:`~dmfftc.estimator.build_estimator`: ``auto`` is ``fused`` on noisy sensors);
    the model-based baselines (``controller.kind`` ≠ ``model-free``) need ``model``, a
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
    core = _core(limits, dt, controller, estimator, model, sensors, common)
    if controller.objective != "min-norm":  # QP2 with another objective (dmfftc.objective)
        if isinstance(core, PseudoinverseController):
            raise ConfigError(
                f"controller.objective = {controller.objective!r} needs a QP controller; "
                'the pseudoinverse has no objective: use objective = "min-norm"'
            )
        core.objective = make_objective(
            controller.objective,
            lower=limits.lower,
            upper=limits.upper,
            velocity_limit=limits.velocity,
            dt=dt,
        )
    return core


def _core(
    limits: JointLimits,
    dt: float,
    controller: ControllerConfig,
    estimator: EstimatorConfig,
    model: Any,
    sensors: SensorConfig | None,
    common: dict[str, Any],
) -> DMFFTCController:
    if controller.kind == "model-free":
        est = build_estimator(estimator, sensors or SensorConfig(), dt, common["task_dim"])
        return DMFFTCController(
            solver=make_solver(controller.solver, **controller.solver_options()),
            estimator=est,
            **common,
        )
    if model is None:
        raise ConfigError(
            f"controller.kind = {controller.kind!r} needs a kinematic model (model=DHRobot); "
            f"use kind = 'model-free' for the model-free scheme"
        )
    check_model_task(controller.kind, common["task_dim"])
    jac = ModelJacobian(model)
    if controller.feedback == "model":
        common["position_model"] = jac.position_at
    if controller.kind == "pseudoinverse":
        return PseudoinverseController(damping=controller.damping, estimator=jac, **common)
    return DMFFTCController(
        solver=make_solver(controller.solver, **controller.solver_options()),
        estimator=jac,
        **common,
    )


def config_warnings(estimator: EstimatorConfig, dt: float, sensors: SensorConfig) -> list[str]:
    """Warnings about settings that are known to go badly (issue 9, point 4)."""
    kind = resolve_estimator(estimator.kind, sensors)
    return estimator_choice_warnings(estimator, kind, sensors, dt)

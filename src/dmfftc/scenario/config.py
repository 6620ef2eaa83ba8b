"""Scenario configuration: frozen dataclasses, validated on construction."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from dmfftc.errors import ConfigError
from dmfftc.estimator.model import check_model_task
from dmfftc.faults import Fault, FaultSchedule
from dmfftc.robot import DHRobot
from dmfftc.scenario.parts import (
    CONTROLLER_KINDS,
    PLANT_KINDS,
    ControllerConfig,
    EstimatorConfig,
    HealthConfig,
    ObserverConfig,
    PlantConfig,
    SafetyConfig,
)
from dmfftc.sensors import SensorConfig
from dmfftc.task import PoseTrajectory, task_dim
from dmfftc.trajectory import Trajectory
from dmfftc.validation import one_line, positive

__all__ = [
    "CONTROLLER_KINDS",
    "PLANT_KINDS",
    "ControllerConfig",
    "EstimatorConfig",
    "HealthConfig",
    "ObserverConfig",
    "PlantConfig",
    "SafetyConfig",
    "ScenarioConfig",
]


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything that defines one run.

    Args:
        name: scenario name.
        robot: the simulated robot (the plant's truth; never given to the controller).
        theta0: start joint angles [rad].
        trajectory: desired path; its ``origin`` (initPos) is replaced by the
            measured start position when ``anchor_at_start`` is true.
        faults: joint faults over time (1-based joints).
        controller: QP and solver settings.
        estimator: estimator settings.
        dt: sampling gap φ [s].
        duration: task duration [s].
        integrator: kinematic plant integrator (``euler``, ``taylor-zhang``).
        anchor_at_start: take initPos from the measured start pose.
        description: one line for listings.
        paper_rmse_mm: the RMSE the paper reports [mm], if any.
        model: the kinematic model given to model-based controllers (default: the
            robot's own table, a perfect model); never used by the model-free one.
        plant: the simulated robot (kinematic or MuJoCo).
        sensors: encoder and camera models (default: ideal sensors).
        seed: seed of the sensor noise.
        detect: the controller is not told about faults: the joint-state observer's
            verdict builds ``A`` and the speed bounds (Sec. V); the plant still fails
            as ``faults`` say.
        observer: observer and detector settings for ``detect`` runs.
        task: ``position`` (m = 3, the paper's) or ``pose`` (m = 6: position and
            orientation, see :mod:`dmfftc.task`; needs a ``pose`` trajectory).
        safety: the runtime's measurement gate (docs/runtime.md).
        health: the runtime's loss threshold and policy on loss (docs/runtime.md).
    """

    name: str
    robot: DHRobot
    theta0: tuple[float, ...]
    trajectory: Trajectory
    faults: tuple[Fault, ...] = ()
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    dt: float = 1e-3
    duration: float = 20.0
    integrator: str = "euler"
    anchor_at_start: bool = True
    description: str = ""
    paper_rmse_mm: float | None = None
    model: DHRobot | None = None
    plant: PlantConfig = field(default_factory=PlantConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    seed: int = 0
    detect: bool = False
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    task: str = "position"
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    health: HealthConfig = field(default_factory=HealthConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not one_line(self.name) == self.name:
            raise ConfigError(
                f"name must be one line of text (no line breaks), got {one_line(repr(self.name))}"
            )
        if not isinstance(self.detect, bool):
            raise ConfigError(f"detect must be true or false, got {self.detect!r}")
        if self.detect:  # validate the observer settings now, not mid-run
            self.observer.build(self.robot.n, float(self.dt), self.sensors.joint_noise)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be an integer >= 0, got {self.seed!r}")
        if self.paper_rmse_mm is not None and (
            isinstance(self.paper_rmse_mm, bool)
            or not isinstance(self.paper_rmse_mm, int | float)
            or not (math.isfinite(self.paper_rmse_mm) and self.paper_rmse_mm > 0)
        ):
            raise ConfigError(
                f"paper_rmse_mm must be a number > 0 [mm] or absent, got {self.paper_rmse_mm!r}"
            )
        if self.model is not None and self.model.n != self.robot.n:
            raise ConfigError(
                f"model must have as many joints as the robot ({self.robot.n}), got {self.model.n}"
            )
        object.__setattr__(self, "dt", positive(self.dt, "dt", "s"))
        object.__setattr__(self, "duration", positive(self.duration, "duration", "s"))
        if self.duration < self.dt:
            raise ConfigError(f"duration ({self.duration} s) must be >= dt ({self.dt} s)")
        if isinstance(self.theta0, str | bytes) or any(
            isinstance(v, bool | str | bytes) for v in self.theta0
        ):
            raise ConfigError(f"theta0 must be a list of numbers [rad], got {self.theta0!r}")
        try:
            theta0 = tuple(float(v) for v in self.theta0)
        except (TypeError, ValueError):
            raise ConfigError(
                f"theta0 must be a list of numbers [rad], got {self.theta0!r}"
            ) from None
        if len(theta0) != self.robot.n:
            raise ConfigError(
                f"theta0 must have {self.robot.n} entries (one per joint), got {len(theta0)}"
            )
        if not all(math.isfinite(v) for v in theta0):
            raise ConfigError(f"theta0 must be finite [rad], got {list(theta0)}")
        object.__setattr__(self, "theta0", theta0)
        object.__setattr__(self, "faults", tuple(self.faults))
        m = task_dim(self.task)
        if self.robot.n < m:
            raise ConfigError(
                f"robot: a {self.robot.n}-joint robot cannot track the {m}-dimensional "
                f"{self.task} task; it needs at least {m} joints (more to tolerate a fault)"
            )
        if (m == 6) != isinstance(self.trajectory, PoseTrajectory):
            raise ConfigError(
                'task = "pose" needs a trajectory of kind "pose" (and a pose '
                'trajectory needs task = "pose")'
            )
        if self.controller.kind != "model-free":  # refused here, before any run or sweep
            check_model_task(self.controller.kind, m)
        self.schedule().check_task(m, self.duration)
        if self.controller.mu1 * self.dt >= 2.0:
            raise ConfigError(
                f"controller.mu1 * dt = {self.controller.mu1 * self.dt:g} must be "
                f"< 2 for the discrete loop to be stable"
            )
        if self.estimator.mu2 * self.dt >= 2.0:
            raise ConfigError(
                f"estimator.mu2 * dt = {self.estimator.mu2 * self.dt:g} must be "
                f"< 2 for the discrete estimator to be stable"
            )
        from dmfftc.plant.kinematic import INTEGRATORS

        if self.integrator not in INTEGRATORS:
            raise ConfigError(
                f"integrator must be one of {', '.join(INTEGRATORS)}, got {self.integrator!r}"
            )
        from dmfftc.limits import check_resources

        check_resources(self)

    @property
    def steps(self) -> int:
        """Number of control steps ``round(duration / dt)``."""
        return round(self.duration / self.dt)

    def schedule(self) -> FaultSchedule:
        """The fault schedule, checked against the robot."""
        return FaultSchedule(self.faults, self.robot.n)

    def with_overrides(
        self,
        *,
        controller: str | None = None,
        solver: str | None = None,
        iterations: int | None = None,
        estimator: str | None = None,
        duration: float | None = None,
        name: str | None = None,
        plant: str | None = None,
        joint_noise: float | None = None,
        position_noise: float | None = None,
        seed: int | None = None,
        detect: bool | None = None,
        objective: str | None = None,
    ) -> ScenarioConfig:
        """A copy with command-line style overrides applied (``None`` keeps the value)."""
        ctrl = self.controller
        changes: dict[str, Any] = {
            k: v
            for k, v in (
                ("kind", controller),
                ("solver", solver),
                ("iterations", iterations),
                ("objective", objective),
            )
            if v is not None
        }
        if changes:
            ctrl = replace(ctrl, **changes)
        est = self.estimator
        if estimator is not None and estimator != est.kind:  # another estimator: its defaults
            est = replace(est, kind=estimator, params={})
        sensors = self.sensors
        noise: dict[str, Any] = {
            k: v
            for k, v in (("joint_noise", joint_noise), ("position_noise", position_noise))
            if v is not None
        }
        if noise:
            sensors = replace(sensors, **noise)
        return replace(
            self,
            controller=ctrl,
            estimator=est,
            plant=self.plant if plant is None else replace(self.plant, kind=plant),
            sensors=sensors,
            seed=self.seed if seed is None else seed,
            detect=self.detect if detect is None else detect,
            duration=self.duration if duration is None else duration,
            name=self.name if name is None else name,
        )
